"""The splitter's limits on a period's axis commands, ROS-free and compiled: the one policy the
ik_splitter node and the closed-loop simulator both apply (docs/safety.md).

A period's commands go out only if every value is finite and within the per-period limit of its
axis (a speed limit, card units), and no leg at a stroke end is driven further out. Otherwise
the period's axis command is a stop: every axis zero (the card would go on with its previous
command until its watchdog if nothing were sent).
"""

from __future__ import annotations

import numba
import numpy as np

from hybrid_mt_control.validation import JOINTS as JOINT_NAMES

#: Refusal codes of :func:`axis_command_refusal`.
ACCEPTED, AT_STROKE_END, BEYOND_LIMIT = 0, 1, 2


@numba.njit(cache=True)
def axis_command_refusal(
    leg_command, base_command, leg_lengths, max_leg, max_base, stroke_min, stroke_max
):
    """(code, axis): ACCEPTED and -1, or why the commands of the period must not go out and the
    first axis (0..7, JOINT_NAMES order) that says so. Stroke ends are checked first."""
    for i in range(6):
        v = leg_command[i]
        if (leg_lengths[i] >= stroke_max and v > 0.0) or (
            leg_lengths[i] <= stroke_min and v < 0.0
        ):
            return AT_STROKE_END, i
    for i in range(8):
        v = leg_command[i] if i < 6 else base_command[i - 6]
        limit = max_leg if i < 6 else max_base
        if not (np.isfinite(v) and abs(v) <= limit):
            return BEYOND_LIMIT, i
    return ACCEPTED, -1


def refusal_text(
    step: int,
    code: int,
    axis: int,
    leg_command,
    base_command,
    leg_lengths,
    max_leg: float,
    max_base: float,
    stroke_min: float,
    stroke_max: float,
) -> str:
    """The sentence the node logs and puts in /diagnostics for a refusal ('' if accepted)."""
    if code == ACCEPTED:
        return ""
    name = JOINT_NAMES[axis]
    value = float(leg_command[axis] if axis < 6 else base_command[axis - 6])
    if code == AT_STROKE_END:
        return (
            f"step {step}: {name} at {float(leg_lengths[axis]):.3f} mm is at its stroke end "
            f"[{stroke_min:g}, {stroke_max:g}] mm and the command {value:.6g} drives it further"
        )
    limit = max_leg if axis < 6 else max_base
    return f"step {step}: {name} command {value:.6g} beyond limit {limit:g}"
