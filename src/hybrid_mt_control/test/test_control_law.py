"""The CCPM law (Eq. 20-23 + Kv pre-compensation, + our Kp), the levels of Table 1, the split
(Eq. 24-26)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybrid_mt_control.control_law import (
    LEVEL_CCPM,
    LEVEL_CCS,
    LEVEL_US,
    Gains,
    ReferenceSample,
    ccpm_command,
    controller_step,
    initial_control_state,
    split_motion,
)
from hybrid_mt_control.kinematics import PlatformGeometry, inverse_kinematics, leg_jacobian

GEOMETRY = PlatformGeometry()
HOME = GEOMETRY.home_pose()
RNG = np.random.default_rng(11)


def random_gains(batch=(), kp=False):
    kc, ke, kv = (RNG.uniform(0, hi, batch + (6,)) for hi in (2, 50, 300))
    return Gains(kc, ke, kv, RNG.uniform(0, 30, batch + (6,))) if kp else Gains(kc, ke, kv)


def test_command_is_the_printed_law_element_by_element():
    g = random_gains(kp=True)
    E, e, eps, inc = RNG.normal(size=(4, 6))
    got = ccpm_command(g, E, e, eps, inc)
    for i in range(6):
        paper = g.kc[i] * E[i] + g.ke[i] * eps[i] + g.kv[i] * inc[i]
        assert got[i] == paper + g.kp[i] * e[i]  # the paper's three terms first, then Kp e


def test_with_kp_zero_the_command_is_the_papers_law_bit_for_bit():
    """Kp = 0: the old three-term sum, to the last bit (compared as integers, so a zero's sign
    counts), on random data of every magnitude and both signs, with gains and errors that are
    exactly zero now and then (where -0.0 + 0.0 would differ), scalar and batched."""
    n = 20000
    scale = 10.0 ** RNG.uniform(-150, 150, (4, n, 6))
    E, e, eps, inc = RNG.normal(size=(4, n, 6)) * scale
    kc, ke, kv = RNG.uniform(0, 1e3, (3, n, 6)) * 10.0 ** RNG.uniform(-5, 5, (3, n, 6))
    for arr in (E, eps, inc, kc, ke, kv):
        arr[RNG.random(arr.shape) < 0.3] = 0.0
    E[RNG.random(E.shape) < 0.1] = -0.0
    old = kc * E + ke * eps + kv * inc  # the paper's law as computed before Kp
    assert np.signbit(old[old == 0.0]).any()  # the data does reach a -0.0 command
    for gains in (Gains(kc, ke, kv), Gains(kc, ke, kv, np.zeros((n, 6)))):
        got = ccpm_command(gains, E, e, eps, inc)
        assert np.array_equal(got.view(np.int64), old.view(np.int64))
    one = Gains(kc[0], ke[0], kv[0])
    np.testing.assert_array_equal(ccpm_command(one, E[0], e[0], eps[0], inc[0]), old[0])


def test_kp_changes_the_command_by_exactly_kp_times_the_tracking_error():
    g = random_gains((50,), kp=True)
    # Dyadic values (multiples of 2^-10, small): every product and sum is exact.
    E, e, eps, inc = RNG.integers(-1000, 1000, (4, 50, 6)) / 1024.0
    g = Gains(*(np.round(getattr(g, f) * 16) / 16 for f in ("kc", "ke", "kv", "kp")))
    paper = Gains(g.kc, g.ke, g.kv)
    delta = ccpm_command(g, E, e, eps, inc) - ccpm_command(paper, E, e, eps, inc)
    np.testing.assert_array_equal(delta, g.kp * e)
    # And e is the tracking error of the step: kp moves nothing when the tool is on the path.
    np.testing.assert_array_equal(
        ccpm_command(g, E, np.zeros_like(e), eps, inc),
        ccpm_command(paper, E, np.zeros_like(e), eps, inc),
    )


def test_levels_zero_the_gains_of_table_1():
    g = random_gains(kp=True)
    us, ccs, ccpm = g.at_level(LEVEL_US), g.at_level(LEVEL_CCS), g.at_level(LEVEL_CCPM)
    assert not us.ke.any() and not us.kv.any() and (us.kc == g.kc).all()
    assert not ccs.kv.any() and (ccs.ke == g.ke).all()
    assert (ccpm.kv == g.kv).all()
    # Kp belongs with Kc to US: every level keeps it.
    assert all((lv.kp == g.kp).all() for lv in (us, ccs, ccpm))
    assert (us.level(), ccs.level(), ccpm.level()) == (LEVEL_US, LEVEL_CCS, LEVEL_CCPM)
    with pytest.raises(ValueError, match="unknown control level"):
        g.at_level(7)


def test_gains_refuse_bad_shapes_and_non_finite_values():
    with pytest.raises(ValueError, match="kc must have shape"):
        Gains(np.zeros(5), np.zeros(6), np.zeros(6))
    with pytest.raises(ValueError, match="ke must be finite"):
        Gains(np.zeros(6), np.array([0, 0, np.nan, 0, 0, 0]), np.zeros(6))
    with pytest.raises(ValueError, match="kp must be finite"):
        Gains(np.zeros(6), np.zeros(6), np.zeros(6), np.array([0, np.inf, 0, 0, 0, 0]))
    with pytest.raises(ValueError, match="same shape"):
        Gains(np.zeros((2, 6)), np.zeros((2, 6)), np.zeros((2, 6)), np.zeros(6))


def test_kp_defaults_to_zeros_shaped_as_kc():
    g = Gains(np.ones((3, 6)), np.zeros((3, 6)), np.zeros((3, 6)))
    assert g.kp.shape == (3, 6) and not g.kp.any()
    assert Gains.zeros((2,)).kp.shape == (2, 6)
    assert (g.member(1).kp == 0.0).all() and g.member(1).kp.shape == (6,)


def test_gains_dict_round_trip():
    g = random_gains(kp=True)
    values = g.as_dict()
    assert list(values)[-6:] == [f"kp_{a}" for a in ("x", "y", "z", "alpha", "beta", "gamma")]
    assert len(values) == 24
    back = Gains.from_dict(values)
    for family in ("kc", "ke", "kv", "kp"):
        np.testing.assert_array_equal(getattr(back, family), getattr(g, family))
    # A dict from before Kp (no kp_*): zeros, the paper's law.
    old = {k: v for k, v in values.items() if not k.startswith("kp_")}
    assert not Gains.from_dict(old).kp.any()


def _reference(pose, increment, tangent=(1.0, 0.0, 0.0)):
    zero3 = np.zeros(3)
    return ReferenceSample(
        np.asarray(pose, float),
        np.asarray(increment, float),
        np.asarray(tangent),
        zero3,
        0.0,
        zero3,
        zero3,
        0.0,
    )


def test_controller_step_accumulates_feeding_error_and_projects_contour_error():
    gains = random_gains()
    actual_platform = HOME + np.array([0.01, -0.02, 0.03, 1e-4, -2e-4, 0.0])
    legs = inverse_kinematics(actual_platform, GEOMETRY)
    base = np.array([1.0, 2.0])
    ref_pose = HOME + np.array([1.05, 2.0, 0.0, 0.0, 0.0, 0.0])
    inc = np.array([0.02, 0.0, 0.01, 0.0, 0.0, 0.0])
    state = initial_control_state(HOME)
    state, out = controller_step(gains, state, _reference(ref_pose, inc), legs, base, GEOMETRY)
    assert out.fk_converged
    np.testing.assert_allclose(out.platform_pose, actual_platform, atol=1e-9)
    error = ref_pose - out.tool_pose
    np.testing.assert_array_equal(state.accumulated_error, error)
    # Tangent along x: the x part of the error is lag, not contour error.
    np.testing.assert_allclose(out.position_contour_error, [0.0, error[1], error[2]], atol=1e-15)
    # Orientation path standing still: the whole orientation error is contour error.
    np.testing.assert_array_equal(out.orientation_contour_error, error[3:])
    contour = np.concatenate([out.position_contour_error, out.orientation_contour_error])
    np.testing.assert_allclose(out.command, gains.kc * error + gains.ke * contour + gains.kv * inc)
    # With Kp the command adds Kp e(n), e(n) the tracking error of this step (here E(n) = e(n)).
    with_kp = Gains(gains.kc, gains.ke, gains.kv, RNG.uniform(0, 30, 6))
    _, out_kp = controller_step(
        with_kp, initial_control_state(HOME), _reference(ref_pose, inc), legs, base, GEOMETRY
    )
    np.testing.assert_allclose(out_kp.command - out.command, with_kp.kp * error, atol=1e-12)
    # A second period adds the new feeding error to the first.
    state2, _ = controller_step(gains, state, _reference(ref_pose, inc), legs, base, GEOMETRY)
    np.testing.assert_allclose(state2.accumulated_error, 2 * error, rtol=1e-12, atol=1e-15)


def test_zero_kv_makes_ccpm_exactly_ccs():
    gains = random_gains((5,))
    ccs = Gains(gains.kc, gains.ke, np.zeros((5, 6)))
    E, e, eps, inc = RNG.normal(size=(4, 5, 6))
    np.testing.assert_array_equal(
        ccpm_command(ccs, E, e, eps, inc), ccpm_command(gains.at_level(LEVEL_CCS), E, e, eps, inc)
    )


@settings(max_examples=200, deadline=None, database=None)
@given(
    mu_x=st.floats(0, 1),
    mu_y=st.floats(0, 1),
    command=st.lists(st.floats(-100, 100), min_size=6, max_size=6),
)
def test_split_gives_the_base_mu_of_xy_and_the_legs_the_jacobian_image_of_the_rest(
    mu_x, mu_y, command
):
    command = np.array(command)
    pose = HOME + np.array([0.5, -0.3, 2.0, 0.01, -0.02, 0.005])
    legs, base = split_motion(command, [mu_x, mu_y], pose, GEOMETRY)
    np.testing.assert_array_equal(base, [mu_x * command[0], mu_y * command[1]])
    platform_part = command.copy()
    platform_part[:2] = command[:2] - base
    np.testing.assert_allclose(
        legs, leg_jacobian(pose, GEOMETRY) @ platform_part, rtol=1e-12, atol=1e-9
    )


def test_split_with_mu_one_leaves_platform_xy_to_the_base():
    command = np.array([3.0, -4.0, 0.0, 0.0, 0.0, 0.0])
    legs, base = split_motion(command, [1.0, 1.0], HOME, GEOMETRY)
    np.testing.assert_array_equal(base, [3.0, -4.0])
    np.testing.assert_array_equal(legs, np.zeros(6))


def test_split_is_batched_over_a_population():
    commands = RNG.normal(size=(4, 6))
    mu = RNG.uniform(size=(4, 2))
    poses = HOME + RNG.normal(scale=[1, 1, 1, 0.01, 0.01, 0.01], size=(4, 6))
    legs, base = split_motion(commands, mu, poses, GEOMETRY)
    for k in range(4):
        lk, bk = split_motion(commands[k], mu[k], poses[k], GEOMETRY)
        np.testing.assert_array_equal(legs[k], lk)
        np.testing.assert_array_equal(base[k], bk)
