"""The splitter's limits on a period's axis commands (splitter_policy), without a graph."""

import numpy as np
import pytest

from hybrid_mt_control.splitter_policy import (
    ACCEPTED,
    AT_STROKE_END,
    BEYOND_LIMIT,
    axis_command_refusal,
    refusal_text,
)

LIMITS = (300.0, 600.0, 258.0, 308.0)  # max leg, max base, stroke min, stroke max
MID = np.full(6, 283.0)


def check(legs, base, lengths=MID):
    legs, base = np.asarray(legs, dtype=float), np.asarray(base, dtype=float)
    code, axis = axis_command_refusal(legs, base, np.asarray(lengths, dtype=float), *LIMITS)
    return code, axis, refusal_text(7, code, axis, legs, base, lengths, *LIMITS)


def test_commands_within_every_limit_go_out():
    assert check([300.0, -300.0, 0, 1, 2, 3], [600.0, -600.0]) == (ACCEPTED, -1, "")


@pytest.mark.parametrize(
    "legs, base, axis, words",
    [
        ([0, 0, 300.001, 0, 0, 0], [0, 0], 2, "step 7: leg_3 command 300.001 beyond limit 300"),
        ([0, 0, 0, 0, 0, 0], [0, -600.5], 7, "step 7: base_y command -600.5 beyond limit 600"),
        ([0, np.nan, 0, 0, 0, 0], [0, 0], 1, "step 7: leg_2 command nan beyond limit 300"),
        ([0, 0, 0, 0, 0, 0], [np.inf, 0], 6, "step 7: base_x command inf beyond limit 600"),
    ],
)
def test_a_command_beyond_its_axis_limit_or_not_finite_is_refused(legs, base, axis, words):
    code, refused_axis, text = check(legs, base)
    assert (code, refused_axis, text) == (BEYOND_LIMIT, axis, words)


def test_a_leg_at_a_stroke_end_may_move_back_but_not_further_out():
    lengths = MID.copy()
    lengths[4] = 308.0
    assert check([0, 0, 0, 0, -5.0, 0], [0, 0], lengths)[0] == ACCEPTED
    code, axis, text = check([0, 0, 0, 0, 5.0, 0], [0, 0], lengths)
    assert (code, axis) == (AT_STROKE_END, 4)
    assert text == (
        "step 7: leg_5 at 308.000 mm is at its stroke end [258, 308] mm and the "
        "command 5 drives it further"
    )
    lengths[0] = 257.9
    assert check([-1.0, 0, 0, 0, 0, 0], [0, 0], lengths)[:2] == (AT_STROKE_END, 0)


def test_the_stroke_end_is_reported_before_a_speed_limit():
    lengths = MID.copy()
    lengths[5] = 308.5
    assert check([999.0, 0, 0, 0, 0, 1.0], [0, 0], lengths)[:2] == (AT_STROKE_END, 5)
