"""Tests of hybrid_mt_control.kinematics (Chin & Chen 2007, Eq. 1-7 and 13). No ROS needed."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybrid_mt_control.kinematics import (
    LEG_NAMES,
    FKResult,
    KinematicsError,
    PlatformGeometry,
    check_pose,
    condition_number,
    forward_kinematics,
    home_pose,
    inverse_kinematics,
    leg_endpoints,
    leg_jacobian,
    rotation_matrix,
    rotation_matrix_derivatives,
    stroke_violations,
    tool_pose,
)

GEOMETRY = PlatformGeometry()
HOME = GEOMETRY.home_pose()
HOME_Z_MM = 264.46590274964785  # sqrt(283^2 - h^2), h from the 42 deg leg span (test_home_pose)

# No example database on disk (keeps the work tree clean), no per-example deadline (shared CI).
PROPERTY = settings(database=None, deadline=None, max_examples=200)


# ------------------------------------------------------------------------------------------
# Strategies: the reachable workspace used in the project's tests
# ------------------------------------------------------------------------------------------


def _finite(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


ANGLE_10DEG = math.radians(10.0)
workspace_box = st.tuples(
    _finite(-20.0, 20.0),
    _finite(-20.0, 20.0),
    _finite(HOME_Z_MM - 15.0, HOME_Z_MM + 15.0),
    _finite(-ANGLE_10DEG, ANGLE_10DEG),
    _finite(-ANGLE_10DEG, ANGLE_10DEG),
    _finite(-ANGLE_10DEG, ANGLE_10DEG),
).map(np.array)


def in_stroke(pose):
    return not stroke_violations(inverse_kinematics(pose, GEOMETRY), GEOMETRY).any()


reachable_poses = workspace_box.filter(in_stroke)


def sample_workspace(rng, n):
    """n random poses of the box above, keeping only those with all legs inside the stroke."""
    poses = np.column_stack(
        [
            rng.uniform(-20.0, 20.0, n),
            rng.uniform(-20.0, 20.0, n),
            HOME_Z_MM + rng.uniform(-15.0, 15.0, n),
            *rng.uniform(-ANGLE_10DEG, ANGLE_10DEG, (3, n)),
        ]
    )
    return poses[~stroke_violations(inverse_kinematics(poses), GEOMETRY).any(axis=-1)]


def spiral_path(z_datum_mm):
    """The brief's warm-start path: x = t cos t, y = t sin t, z = datum + t,
    alpha = t cos t deg, beta = t sin t deg, gamma = 0, t = 0..10 step 0.02."""
    t = np.round(np.arange(0.0, 10.0 + 1e-9, 0.02), 12)
    zeros = np.zeros_like(t)
    return t, np.column_stack(
        [
            t * np.cos(t),
            t * np.sin(t),
            z_datum_mm + t,
            np.radians(t * np.cos(t)),
            np.radians(t * np.sin(t)),
            zeros,
        ]
    )


# Home minus 7.5 mm: centre of the datum range (-13 .. -2 mm below home) that keeps the spiral in
# stroke.
PATH_Z_DATUM_MM = HOME_Z_MM - 7.5


# ------------------------------------------------------------------------------------------
# Geometry
# ------------------------------------------------------------------------------------------


def test_joint_layout_matches_paper_geometry():
    base, platform = GEOMETRY.base_joints, GEOMETRY.platform_joints
    assert base.shape == platform.shape == (6, 3)
    np.testing.assert_allclose(np.hypot(base[:, 0], base[:, 1]), 150.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.hypot(platform[:, 0], platform[:, 1]), 120.0, rtol=0, atol=1e-12)
    assert np.all(base[:, 2] == 0) and np.all(platform[:, 2] == 0)
    theta = np.degrees(GEOMETRY.base_angles_rad)
    phi = np.degrees(GEOMETRY.platform_angles_rad)
    np.testing.assert_allclose(theta, [-9, 9, 111, 129, 231, 249], atol=1e-12)
    # offset_60: base c-9 -> platform c-51, base c+9 -> platform c+51 (42 deg span per leg)
    np.testing.assert_allclose(phi, [-51, 51, 69, 171, 189, 291], atol=1e-12)
    # platform joints form 18 deg pairs centred at 60/180/300 deg
    p = np.sort(np.mod(phi, 360.0))
    np.testing.assert_allclose(p, [51, 69, 171, 189, 291, 309], atol=1e-12)


def test_joint_tables_are_read_only_and_geometry_is_validated():
    with pytest.raises(ValueError):
        GEOMETRY.base_joints[0, 0] = 1.0
    with pytest.raises(ValueError, match="unknown pairing"):
        PlatformGeometry(pairing="nonsense")
    with pytest.raises(ValueError, match="stroke"):
        PlatformGeometry(stroke_min_mm=300.0, stroke_max_mm=290.0)


def test_home_pose_is_level_centred_mid_stroke():
    h2 = 150.0**2 + 120.0**2 - 2 * 150.0 * 120.0 * math.cos(math.radians(42.0))  # law of cosines
    z_home = math.sqrt(283.0**2 - h2)
    assert z_home == pytest.approx(HOME_Z_MM, abs=1e-12)
    np.testing.assert_allclose(HOME, [0, 0, z_home, 0, 0, 0], atol=1e-12)
    np.testing.assert_array_equal(home_pose(), HOME)
    np.testing.assert_allclose(inverse_kinematics(HOME), 283.0, atol=1e-12)


# ------------------------------------------------------------------------------------------
# Eq. 2
# ------------------------------------------------------------------------------------------


def _rx(a):
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def _ry(b):
    return np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])


def _rz(g):
    return np.array([[math.cos(g), -math.sin(g), 0], [math.sin(g), math.cos(g), 0], [0, 0, 1]])


@PROPERTY
@given(_finite(-10.0, 10.0), _finite(-10.0, 10.0), _finite(-10.0, 10.0))
def test_rotation_matrix_orthonormal_det_plus_one(alpha, beta, gamma):
    r = rotation_matrix(alpha, beta, gamma)
    np.testing.assert_allclose(r @ r.T, np.eye(3), rtol=0, atol=1e-14)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-14)
    # Eq. 2 as printed is the product Rx(alpha) Ry(-beta) Rz(gamma)
    np.testing.assert_allclose(r, _rx(alpha) @ _ry(-beta) @ _rz(gamma), rtol=0, atol=1e-14)


def test_rotation_matrix_printed_elements():
    a, b, g = 0.3, -0.2, 0.7
    ca, sa, cb, sb, cg, sg = (
        math.cos(a),
        math.sin(a),
        math.cos(b),
        math.sin(b),
        math.cos(g),
        math.sin(g),
    )
    expected = [
        [cb * cg, -cb * sg, -sb],
        [-sa * sb * cg + ca * sg, sa * sb * sg + ca * cg, -sa * cb],
        [ca * sb * cg + sa * sg, -ca * sb * sg + sa * cg, ca * cb],
    ]
    np.testing.assert_allclose(rotation_matrix(a, b, g), expected, rtol=0, atol=1e-15)
    assert rotation_matrix(np.zeros((4, 5)), 0.1, 0.2).shape == (4, 5, 3, 3)


@PROPERTY
@given(_finite(-3.2, 3.2), _finite(-1.5, 1.5), _finite(-3.2, 3.2))
def test_rotation_matrix_derivatives_match_finite_differences(alpha, beta, gamma):
    d = rotation_matrix_derivatives(alpha, beta, gamma)
    h = 1e-6
    angles = np.array([alpha, beta, gamma])
    for k in range(3):
        step = np.zeros(3)
        step[k] = h
        fd = (rotation_matrix(*(angles + step)) - rotation_matrix(*(angles - step))) / (2 * h)
        np.testing.assert_allclose(d[k], fd, rtol=0, atol=1e-9)
    r = rotation_matrix(alpha, beta, gamma)
    cross_x = np.array([[0, 0, 0], [0, 0, -1], [0, 1, 0]])
    cross_z = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 0]])
    np.testing.assert_allclose(d[0], cross_x @ r, atol=1e-15)
    np.testing.assert_allclose(d[2], r @ cross_z, atol=1e-15)


# ------------------------------------------------------------------------------------------
# Inverse kinematics, hand-computed
# ------------------------------------------------------------------------------------------


def _base_joint(i):
    t = math.radians([-9, 9, 111, 129, 231, 249][i])
    return 150.0 * math.cos(t), 150.0 * math.sin(t), 0.0


def _platform_joint(i):
    p = math.radians([-51, 51, 69, 171, 189, 291][i])
    return 120.0 * math.cos(p), 120.0 * math.sin(p)


def test_ik_pure_z_offset_all_legs_equal():
    z = 250.0
    h2 = 150.0**2 + 120.0**2 - 2 * 150.0 * 120.0 * math.cos(math.radians(42.0))
    np.testing.assert_allclose(
        inverse_kinematics([0, 0, z, 0, 0, 0]), math.sqrt(h2 + z * z), rtol=0, atol=1e-12
    )


def test_ik_pure_x_offset_leg_1_by_hand():
    dx, z = 12.0, 270.0
    bx, by, _ = _base_joint(0)
    ex, ey = _platform_joint(0)
    expected = math.sqrt((dx + ex - bx) ** 2 + (ey - by) ** 2 + z**2)
    assert inverse_kinematics([dx, 0, z, 0, 0, 0])[0] == pytest.approx(expected, abs=1e-12)


def test_ik_pure_gamma_rotates_platform_joints_positively():
    gamma, z = math.radians(5.0), 265.0
    for i in range(6):
        bx, by, _ = _base_joint(i)
        p = math.radians([-51, 51, 69, 171, 189, 291][i] + 5.0)
        expected = math.sqrt((120 * math.cos(p) - bx) ** 2 + (120 * math.sin(p) - by) ** 2 + z**2)
        assert inverse_kinematics([0, 0, z, 0, 0, gamma])[i] == pytest.approx(expected, abs=1e-12)


def test_ik_pure_beta_tilt_by_hand():
    # Eq. 2 with alpha = gamma = 0: R e = (ex cos b, ey, ex sin b): positive beta raises +x joints.
    beta, z = math.radians(4.0), 265.0
    for i in range(6):
        bx, by, _ = _base_joint(i)
        ex, ey = _platform_joint(i)
        expected = math.sqrt(
            (ex * math.cos(beta) - bx) ** 2 + (ey - by) ** 2 + (z + ex * math.sin(beta)) ** 2
        )
        assert inverse_kinematics([0, 0, z, 0, beta, 0])[i] == pytest.approx(expected, abs=1e-12)


def test_ik_pose_shape_is_checked():
    with pytest.raises(ValueError, match=r"\[\.\.\., 6\]"):
        inverse_kinematics(np.zeros(5))


# ------------------------------------------------------------------------------------------
# Jacobian and batch behaviour
# ------------------------------------------------------------------------------------------


@PROPERTY
@given(reachable_poses)
def test_analytic_jacobian_matches_central_differences(pose):
    jac = leg_jacobian(pose)
    steps = np.array([1e-4, 1e-4, 1e-4, 1e-6, 1e-6, 1e-6])  # mm, rad
    fd = np.empty((6, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = steps[j]
        fd[:, j] = (inverse_kinematics(pose + e) - inverse_kinematics(pose - e)) / (2 * steps[j])
    # relative to the column scale (translation ~1, angles ~100 mm/rad)
    scale = np.max(np.abs(jac), axis=0)
    np.testing.assert_array_less(np.abs(jac - fd) / scale, 1e-6)


@PROPERTY
@given(st.lists(reachable_poses, min_size=1, max_size=12))
def test_batch_and_single_results_identical(poses):
    batch = np.array(poses)
    lengths = inverse_kinematics(batch)
    jac = leg_jacobian(batch)
    cond = condition_number(batch)
    start = np.broadcast_to(HOME, batch.shape)
    fk = forward_kinematics(lengths, GEOMETRY, start)
    for k, pose in enumerate(poses):
        np.testing.assert_array_equal(inverse_kinematics(pose), lengths[k])
        np.testing.assert_array_equal(leg_jacobian(pose), jac[k])
        np.testing.assert_array_equal(condition_number(pose), cond[k])
        single = forward_kinematics(lengths[k], GEOMETRY, HOME)
        np.testing.assert_array_equal(single.pose, fk.pose[k])
        assert single.converged == fk.converged[k]
        assert single.iterations == fk.iterations[k]
        assert single.residual_mm == fk.residual_mm[k]


def test_batch_shapes_are_preserved():
    rng = np.random.default_rng(0)
    poses = sample_workspace(rng, 400)[:24].reshape(2, 3, 4, 6)
    assert inverse_kinematics(poses).shape == (2, 3, 4, 6)
    assert leg_jacobian(poses).shape == (2, 3, 4, 6, 6)
    assert condition_number(poses).shape == (2, 3, 4)
    fk = forward_kinematics(inverse_kinematics(poses), GEOMETRY, HOME)  # start broadcast from [6]
    assert fk.pose.shape == (2, 3, 4, 6)
    assert fk.converged.shape == fk.iterations.shape == fk.residual_mm.shape == (2, 3, 4)
    np.testing.assert_allclose(fk.pose, poses, atol=5e-9)


# ------------------------------------------------------------------------------------------
# Forward kinematics
# ------------------------------------------------------------------------------------------


@PROPERTY
@given(reachable_poses)
def test_fk_inverts_ik_cold_start_from_home(pose):
    result = forward_kinematics(inverse_kinematics(pose), GEOMETRY, HOME)
    assert isinstance(result, FKResult)
    assert result.converged and result.residual_mm <= 1e-9
    assert result.iterations <= 5
    # brief: 1e-8 mm / 1e-10 rad; this holds with 2x-4x margin on top of that
    np.testing.assert_array_less(np.abs(result.pose[:3] - pose[:3]), 5e-9)
    np.testing.assert_array_less(np.abs(result.pose[3:] - pose[3:]), 5e-11)


@PROPERTY
@given(reachable_poses)
def test_fk_reaches_1e_12_mm_when_asked(pose):
    result = forward_kinematics(inverse_kinematics(pose), GEOMETRY, HOME, tol_mm=1e-12)
    assert result.converged and result.residual_mm <= 1e-12
    np.testing.assert_array_less(np.abs(result.pose[:3] - pose[:3]), 1e-11)
    np.testing.assert_array_less(np.abs(result.pose[3:] - pose[3:]), 1e-13)


def test_fk_default_start_is_home_and_exact_start_takes_zero_steps():
    lengths = inverse_kinematics(HOME)
    result = forward_kinematics(lengths)
    assert result.converged and result.iterations == 0
    np.testing.assert_array_equal(result.pose, HOME)


def test_fk_impossible_lengths_report_non_convergence_without_raising():
    # Six 1 mm legs would put each platform joint within 1 mm of a base joint: no rigid platform
    # fits.
    result = forward_kinematics(np.full(6, 1.0), GEOMETRY, HOME)
    assert not result.converged
    assert result.residual_mm > 1.0
    assert np.all(np.isfinite(result.pose))


def test_fk_one_iteration_from_far_start_is_not_converged_and_returns_last_iterate():
    target = HOME + np.array([15.0, -10.0, 10.0, 0.1, -0.1, 0.15])
    lengths = inverse_kinematics(target)
    far = HOME - np.array([15.0, -10.0, 10.0, 0.1, -0.1, 0.15])
    one = forward_kinematics(lengths, GEOMETRY, far, max_iterations=1)
    assert not one.converged and one.iterations == 1
    assert one.residual_mm == pytest.approx(
        np.max(np.abs(inverse_kinematics(one.pose) - lengths)), abs=0
    )
    # "last iterate": continuing from it equals iterating from the start without a stop
    rest = forward_kinematics(lengths, GEOMETRY, one.pose)
    full = forward_kinematics(lengths, GEOMETRY, far)
    assert full.converged and rest.converged
    np.testing.assert_array_equal(rest.pose, full.pose)
    assert rest.iterations + 1 == full.iterations


def test_fk_non_finite_inputs_and_mixed_batch():
    rng = np.random.default_rng(1)
    poses = sample_workspace(rng, 100)[:4]
    lengths = inverse_kinematics(poses)
    lengths[1] = np.nan
    lengths[2] = 1.0  # impossible
    result = forward_kinematics(lengths, GEOMETRY, HOME)
    np.testing.assert_array_equal(result.converged, [True, False, False, True])
    assert result.iterations[1] == 0 and np.isinf(result.residual_mm[1])
    np.testing.assert_array_equal(result.pose[1], HOME)
    # the good members are unaffected by the bad ones
    for k in (0, 3):
        np.testing.assert_array_equal(
            result.pose[k], forward_kinematics(lengths[k], GEOMETRY, HOME).pose
        )


def test_fk_singular_jacobian_is_reported_not_raised():
    singular = PlatformGeometry(pairing="same_angle")
    target = singular.home_pose() + np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    result = forward_kinematics(
        inverse_kinematics(target, singular), singular, singular.home_pose()
    )
    assert isinstance(result.converged, np.ndarray) and result.converged.shape == ()
    assert not result.converged  # Newton wanders off along the null space; it says so
    assert np.all(np.isfinite(result.pose))  # last finite iterate, no exception, no NaN


def test_the_6x6_solver_is_flagged_on_exactly_singular_systems():
    from hybrid_mt_control.kinematics import solve_linear_6

    x = np.empty(6)
    assert solve_linear_6(np.eye(6) * 2.0, np.ones(6), x)
    np.testing.assert_array_equal(x, [0.5] * 6)
    assert not solve_linear_6(np.zeros((6, 6)), np.ones(6), x)
    rank_5 = np.eye(6)
    rank_5[4] = rank_5[3]
    assert not solve_linear_6(rank_5, np.ones(6), x)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_the_6x6_solver_matches_lapack(seed):
    from hybrid_mt_control.kinematics import solve_linear_6

    rng = np.random.default_rng(seed)
    a = rng.normal(size=(6, 6)) * rng.uniform(0.1, 10.0, size=6)  # columns of unequal scale
    b = rng.normal(size=6)
    expected = np.linalg.solve(a, b)
    x = np.empty(6)
    assert solve_linear_6(a.copy(), b.copy(), x)
    scale = np.linalg.cond(a) * np.abs(expected).max()
    np.testing.assert_allclose(x, expected, rtol=0, atol=1e-14 * scale)


def test_warm_start_along_spiral_path():
    t, path = spiral_path(PATH_Z_DATUM_MM)
    lengths = inverse_kinematics(path)
    assert not stroke_violations(lengths).any()
    assert lengths.min() == pytest.approx(263.551, abs=1e-3)
    assert lengths.max() == pytest.approx(302.401, abs=1e-3)
    iterations, previous = [], HOME
    for k in range(len(t)):
        result = forward_kinematics(lengths[k], GEOMETRY, previous)
        assert result.converged, f"sample {k} (t = {t[k]:.2f} s) did not converge"
        np.testing.assert_allclose(result.pose, path[k], rtol=0, atol=5e-9)
        iterations.append(int(result.iterations))
        previous = result.pose
    assert np.median(iterations) <= 2
    assert max(iterations) <= 3


def test_spiral_path_at_home_datum_leaves_the_stroke():
    """As written in the brief (z = z_home + t) the path exceeds the stroke near its end."""
    t, path = spiral_path(HOME_Z_MM)
    bad = stroke_violations(inverse_kinematics(path)).any(axis=-1)
    assert bad.sum() == 41 and t[np.argmax(bad)] == pytest.approx(8.66)
    with pytest.raises(KinematicsError, match="exceeds stroke max 308.0 mm"):
        check_pose(path)


# ------------------------------------------------------------------------------------------
# Limits and singularities
# ------------------------------------------------------------------------------------------


def test_stroke_violations_mask():
    lengths = np.array([[258.0, 308.0, 257.999, 308.001, np.nan, 283.0]])
    np.testing.assert_array_equal(
        stroke_violations(lengths), [[False, False, True, True, True, False]]
    )


def test_check_pose_accepts_reachable_and_returns_lengths():
    np.testing.assert_array_equal(check_pose(HOME), inverse_kinematics(HOME))


def test_check_pose_refuses_leg_too_long_with_clear_message():
    pose = np.array([0.0, 0.0, 295.0, 0.0, 0.0, 0.0])
    lengths = inverse_kinematics(pose)
    assert np.all(lengths > 308.0)
    with pytest.raises(KinematicsError) as info:
        check_pose(pose)
    assert str(info.value) == f"leg_1 length {lengths[0]:.3f} mm exceeds stroke max 308.0 mm"
    assert isinstance(info.value, ValueError)


def test_check_pose_names_the_offending_leg():
    pose = HOME + np.array([0.0, 0.0, 0.0, 0.0, math.radians(14.0), 0.0])  # tilt: some legs short
    lengths = inverse_kinematics(pose)
    first_bad = int(np.argmax(stroke_violations(lengths)))
    assert lengths[first_bad] < 258.0
    with pytest.raises(
        KinematicsError,
        match=(
            rf"^{LEG_NAMES[first_bad]} length {lengths[first_bad]:.3f} mm is below stroke min "
            r"258\.0 mm$"
        ),
    ):
        check_pose(pose)


def test_check_pose_batch_reports_index_and_non_finite():
    poses = np.stack([HOME, HOME, HOME + np.array([0, 0, 40.0, 0, 0, 0])])
    with pytest.raises(KinematicsError, match=r"batch index \(2,\).*exceeds stroke max"):
        check_pose(poses)
    with pytest.raises(KinematicsError, match="not finite"):
        check_pose(np.array([np.nan, 0, 270, 0, 0, 0]))


def test_default_layout_is_well_conditioned_over_workspace():
    rng = np.random.default_rng(2)
    poses = sample_workspace(rng, 20000)
    assert len(poses) > 8000
    cond = condition_number(poses)
    assert cond.max() < 4.1 < GEOMETRY.max_condition_number
    assert condition_number(HOME) == pytest.approx(3.7286, abs=1e-4)
    check_pose(poses)  # every reachable sample passes


def test_same_angle_pairing_is_singular_everywhere():
    """Platform joint i at base joint i's angle: legs in radial planes, gamma unobservable at
    level poses; the base and platform hexagons are similar, which is singular at every pose."""
    same = PlatformGeometry(pairing="same_angle")
    jac = leg_jacobian(same.home_pose(), same)
    np.testing.assert_allclose(jac[:, 5], 0.0, atol=1e-12)  # d(L_i)/d(gamma) = 0 for all legs
    rng = np.random.default_rng(3)
    poses = sample_workspace(rng, 500)
    scale = np.array([1, 1, 1, 1 / 120, 1 / 120, 1 / 120])
    sv = np.linalg.svd(leg_jacobian(poses, same) * scale, compute_uv=False)
    assert np.all(sv[:, -1] < 1e-12 * sv[:, 0])
    assert np.all(condition_number(poses, same) > 1e12)
    with pytest.raises(KinematicsError, match=r"condition number .* exceeds limit 20"):
        check_pose(same.home_pose(), same)


def test_swapped_pairing_is_regular_but_worse_conditioned():
    swapped = PlatformGeometry(pairing="swapped")
    assert condition_number(swapped.home_pose(), swapped) == pytest.approx(8.5185, abs=1e-4)
    assert condition_number(swapped.home_pose(), swapped) > 2 * condition_number(HOME)


def test_rotational_singularity_outside_stroke_is_refused():
    # The default layout's singularity is at gamma = +/-90 deg, far outside the stroke; with the
    # stroke check widened it is caught by the condition-number check.
    wide = PlatformGeometry(stroke_max_mm=400.0)
    pose = wide.home_pose() + np.array([0, 0, 0, 0, 0, math.radians(90.0)])
    assert condition_number(pose, wide) > 1e12
    with pytest.raises(KinematicsError, match="singular"):
        check_pose(pose, wide)
    with pytest.raises(KinematicsError, match="exceeds stroke max 308.0 mm"):
        check_pose(pose)


# ------------------------------------------------------------------------------------------
# Eq. 13
# ------------------------------------------------------------------------------------------


def test_tool_pose_adds_base_xy():
    platform = np.array([1.0, 2.0, 270.0, 0.1, 0.2, 0.3])
    np.testing.assert_array_equal(
        tool_pose([10.0, -5.0], platform), [11.0, -3.0, 270.0, 0.1, 0.2, 0.3]
    )
    batch = tool_pose(np.zeros((7, 2)) + [1.0, 2.0], np.broadcast_to(platform, (7, 6)))
    assert batch.shape == (7, 6)
    np.testing.assert_array_equal(batch[:, :2], [[2.0, 4.0]] * 7)
    with pytest.raises(ValueError):
        tool_pose([1.0, 2.0, 3.0], platform)


@settings(max_examples=300, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(-1.5, 1.5), st.floats(-math.pi, math.pi))
def test_orientation_quaternion_is_the_rotation_of_eq_2(alpha, beta, gamma):
    from scipy.spatial.transform import Rotation

    from hybrid_mt_control.kinematics import orientation_quaternion, rotation_matrix

    q = np.array(orientation_quaternion(alpha, beta, gamma))
    assert abs(np.linalg.norm(q) - 1.0) < 1e-15 * 4 and q[3] >= 0.0
    np.testing.assert_allclose(
        Rotation.from_quat(q).as_matrix(),
        rotation_matrix(alpha, beta, gamma),
        rtol=0,
        atol=1e-15 * 8,
    )
    expected = Rotation.from_matrix(rotation_matrix(alpha, beta, gamma)).as_quat()
    expected = expected if expected[3] >= 0 else -expected
    np.testing.assert_allclose(q, expected, rtol=0, atol=1e-14)


@given(reachable_poses)
@settings(max_examples=60, deadline=None)
def test_leg_endpoints_span_the_inverse_kinematics_lengths(pose):
    """The drawn legs (the live view) are the legs the IK measures: base joints fixed, platform
    joints moved by the pose, each pair |bE_i - bB_i| apart."""
    base, platform = leg_endpoints(pose, GEOMETRY)
    np.testing.assert_array_equal(base, GEOMETRY.base_joints)
    np.testing.assert_allclose(
        np.linalg.norm(platform - base, axis=1), inverse_kinematics(pose, GEOMETRY), atol=1e-9
    )
    centre = platform.mean(axis=0)  # the joints are symmetric about the platform's centre
    np.testing.assert_allclose(centre, pose[:3], atol=1e-9)
