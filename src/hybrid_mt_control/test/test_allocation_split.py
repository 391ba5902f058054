"""The splitter's allocation settings: the split (literal or plant-normalised) and the step the
allocation is asked for (allocation_split)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybrid_mt_control.allocation_split import (
    PAPER_VELOCITY_GAINS,
    command_displacement,
    velocity_gain,
    xy_leg_scale,
)
from hybrid_mt_control.control_law import split_motion
from hybrid_mt_control.kinematics import PlatformGeometry, leg_jacobian

GEOMETRY = PlatformGeometry()
POSE = GEOMETRY.home_pose() + np.array([0.5, -0.3, 2.0, 0.01, -0.02, 0.005])


def test_velocity_gains_are_the_identified_models_mid_band_gains():
    # Eq. 15-17: b0 / a1 of each model, as the plants' docs quote them (0.26, 0.18, 0.17 mm/s).
    np.testing.assert_allclose(
        PAPER_VELOCITY_GAINS, [297.8 / 1142.0] * 6 + [462.2 / 2526.0, 18840.0 / 110900.0]
    )
    with pytest.raises(ValueError, match="s\\^1"):
        velocity_gain(((1.0,), (1.0, 0.0, 2.0)))


def test_the_literal_split_is_eq_24_26_in_card_units():
    np.testing.assert_array_equal(xy_leg_scale("literal"), np.ones((6, 2)))
    command = np.array([3.0, -4.0, 1.0, 0.02, 0.0, 0.0])
    legs, base = split_motion(command, [0.25, 0.5], POSE, GEOMETRY, "literal")
    part = command.copy()
    part[:2] *= [0.75, 0.5]
    np.testing.assert_allclose(legs, leg_jacobian(POSE, GEOMETRY) @ part, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(base, [0.75, -2.0])


@settings(max_examples=100, deadline=None, database=None)
@given(
    mu_x=st.floats(0, 1),
    mu_y=st.floats(0, 1),
    command=st.lists(st.floats(-100, 100), min_size=6, max_size=6),
)
def test_plant_normalised_platform_share_moves_the_tool_as_the_base_would(mu_x, mu_y, command):
    """Legs' velocity gain times their commands is the Jacobian image of the x-y share at the
    base's velocity gain (plus the rest at the legs'): either route moves the tool equally."""
    command = np.array(command)
    legs, base = split_motion(command, [mu_x, mu_y], POSE, GEOMETRY, "plant_normalised")
    v = PAPER_VELOCITY_GAINS
    np.testing.assert_array_equal(base, [mu_x * command[0], mu_y * command[1]])
    velocity = command * v[0]  # mm/s (rad/s) of the task coordinates through the legs
    velocity[:2] = (command[:2] - base) * v[6:]  # the x-y share at the base's gains
    np.testing.assert_allclose(
        legs * v[0], leg_jacobian(POSE, GEOMETRY) @ velocity, rtol=1e-12, atol=1e-9
    )


def test_command_displacement_is_the_period_s_move_through_the_platform():
    command = np.array([10.0, -20.0, 5.0, 1.0, -1.0, 0.5])
    v_leg, v_x, v_y = PAPER_VELOCITY_GAINS[0], *PAPER_VELOCITY_GAINS[6:]
    np.testing.assert_allclose(
        command_displacement(command, "literal", 0.02), command * v_leg * 0.02, rtol=1e-15
    )
    normalised = command_displacement(command[None], "plant_normalised", 0.02)[0]
    np.testing.assert_allclose(normalised[:2], command[:2] * [v_x, v_y] * 0.02, rtol=1e-15)
    np.testing.assert_allclose(normalised[2:], command[2:] * v_leg * 0.02, rtol=1e-15)


@pytest.mark.parametrize("bad", ["", "normalised", "LITERAL"])
def test_an_unknown_split_is_refused_naming_the_choices(bad):
    with pytest.raises(ValueError, match="split must be one of"):
        xy_leg_scale(bad)
    with pytest.raises(ValueError, match="split must be one of"):
        split_motion(np.zeros(6), [1.0, 1.0], POSE, GEOMETRY, bad)
    with pytest.raises(ValueError, match="split must be one of"):
        command_displacement(np.zeros(6), bad, 0.02)


# --------------------------------------------------------------------------------------------
# The platform's workspace band (splitter_policy.band_limited_mu)
# --------------------------------------------------------------------------------------------


def band(mu, share, offset, band_mm=10.0):
    from hybrid_mt_control.splitter_policy import band_limited_mu

    out = np.empty(2)
    code = band_limited_mu(
        np.array(mu, float), np.array(share, float), np.array(offset, float), band_mm, out
    )
    return code, out


def test_inside_the_band_the_allocation_is_left_alone():
    assert band([0.2, 0.7], [0.3, -0.3], [2.0, -9.0]) == (0, pytest.approx([0.2, 0.7]))
    # Inward shares are never limited, even from the edge.
    code, out = band([0.0, 0.0], [-0.5, 0.5], [10.0, -10.0])
    assert code == 0 and out.tolist() == [0.0, 0.0]


def test_an_outward_share_is_cut_where_it_would_leave_the_band():
    code, out = band([0.0, 0.5], [0.4, -0.4], [9.9, -9.85])
    assert code == 2
    # x: room 0.1 of a 0.4 step -> mu 0.75; y: room 0.15 of -0.4 -> (1 - mu) 0.4 = 0.15.
    np.testing.assert_allclose(out, [0.75, 1.0 - 0.15 / 0.4], rtol=1e-12)
    for j, sign in ((0, 1.0), (1, -1.0)):
        end = [9.9, -9.85][j] + (1.0 - out[j]) * [0.4, -0.4][j]
        assert end == pytest.approx(sign * 10.0)


def test_a_platform_already_outside_its_band_is_a_stop_naming_the_axis():
    from hybrid_mt_control.splitter_policy import band_text

    code, out = band([0.3, 1.0], [0.0, 0.0], [1.0, -10.6])
    assert code == -2 and out.tolist() == [0.3, 1.0]
    text = band_text(17, 1, [1.0, -10.6], 10.0)
    assert text == (
        "step 17: platform y offset -10.600 mm is outside its band +/-10 mm "
        "(platform_xy_band_mm, 5% tolerance): no allocation brings it back"
    )


def test_a_platform_a_little_past_the_band_gets_no_outward_share_and_no_stop():
    code, out = band([0.2, 0.4], [0.3, 0.3], [10.3, -10.3])
    assert code == 1 and out.tolist() == [1.0, 0.4]  # x outward: refused; y inward: kept
