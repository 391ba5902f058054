"""Tests of hybrid_mt_control.trajectories (Chin & Chen 2007, Sec. 4.4). No ROS needed.

Every expected value is computed here from the printed formulas, independently of the module.
Finite-difference tolerances follow from the step h = 0.02 s and bounds on the higher
derivatives of the trajectories (stated next to each test).
"""

import csv
import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybrid_mt_control.kinematics import LEG_NAMES, PlatformGeometry, inverse_kinematics
from hybrid_mt_control.trajectories import (
    AXIS_NAMES,
    CSV_COLUMNS,
    PAPER_TRAJECTORIES,
    Z_DATUM_MM,
    Trajectory,
    TrajectoryError,
    UnknownTrajectoryError,
    check_feasibility,
    paper_trajectory,
    parametric_trajectory,
    trajectory_from_csv,
)
from hybrid_mt_control.trajectory_loading import load_trajectory

GEOMETRY = PlatformGeometry()
H = 0.02  # the paper's sampling time, s
N_SAMPLES = 501  # t = 0, 0.02, ..., 10 s
DEG = math.pi / 180.0
EPS = np.finfo(float).eps

# No example database on disk, no deadline (shared CI), reproducible examples.
PROPERTY = settings(database=None, deadline=None, derandomize=True, max_examples=60)


# ------------------------------------------------------------------------------------------
# The printed formulas (Sec. 4.4), written out independently of the module
# ------------------------------------------------------------------------------------------


def printed_pose(name, t, z_datum_mm):
    """[N, 6] pose of the paper's trajectory ``name`` with z = printed z + z_datum_mm."""
    zero = np.zeros_like(t)
    if name == "one":
        cols = [t * np.cos(t), t * np.sin(t), 3.0 * t + 260.0 + z_datum_mm, zero, zero, zero]
    elif name == "two":
        cols = [
            zero,
            zero,
            zero + 130.0 + z_datum_mm,
            7.0 * np.cos(t) * math.pi / 180.0,
            7.0 * np.sin(t) * math.pi / 180.0,
            zero,
        ]
    else:
        cols = [
            t * np.cos(t),
            t * np.sin(t),
            t + 130.0 + z_datum_mm,
            t * np.cos(t) * math.pi / 180.0,
            t * np.sin(t) * math.pi / 180.0,
            zero,
        ]
    return np.stack(cols, axis=-1)


def trajectory_three_of_time(t):
    """The paper's trajectory three (with its documented datum) as a plain function of t."""
    return printed_pose("three", np.asarray(t, dtype=float), 127.5)


# Bounds on |d^3 pose / dt^3| and |d^4 pose / dt^4| over 0..10 s, per axis.
# Spiral: x''' = -3 cos t + t sin t, x'''' = 4 sin t + t cos t (y alike): <= 3 + 10 and 4 + 10.
# Trajectory two: alpha''' = 7 deg sin t, alpha'''' = 7 deg cos t.
_SPIRAL3, _SPIRAL4 = 13.0, 14.0
THIRD_DERIVATIVE_BOUND = {
    "one": np.array([_SPIRAL3, _SPIRAL3, 0, 0, 0, 0]),
    "two": np.array([0, 0, 0, 7 * DEG, 7 * DEG, 0]),
    "three": np.array([_SPIRAL3, _SPIRAL3, 0, _SPIRAL3 * DEG, _SPIRAL3 * DEG, 0]),
}
FOURTH_DERIVATIVE_BOUND = {
    "one": np.array([_SPIRAL4, _SPIRAL4, 0, 0, 0, 0]),
    "two": np.array([0, 0, 0, 7 * DEG, 7 * DEG, 0]),
    "three": np.array([_SPIRAL4, _SPIRAL4, 0, _SPIRAL4 * DEG, _SPIRAL4 * DEG, 0]),
}


# ------------------------------------------------------------------------------------------
# The three paper trajectories: sampling, formulas, derivatives
# ------------------------------------------------------------------------------------------


def test_documented_z_datum():
    assert Z_DATUM_MM == {"one": -10.0, "two": 127.5, "three": 127.5}
    assert PAPER_TRAJECTORIES == ("one", "two", "three")


@pytest.mark.parametrize("name", PAPER_TRAJECTORIES)
def test_paper_trajectory_sampling(name):
    traj = paper_trajectory(name)
    assert traj.n_samples == N_SAMPLES
    assert traj.period_s == H
    assert traj.pose.shape == traj.rate.shape == traj.accel.shape == (N_SAMPLES, 6)
    np.testing.assert_allclose(traj.time_s, np.linspace(0.0, 10.0, N_SAMPLES), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.diff(traj.time_s), H, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", PAPER_TRAJECTORIES)
def test_paper_trajectory_matches_printed_formulas_with_datum(name):
    traj = paper_trajectory(name)
    t = np.arange(N_SAMPLES) * H
    np.testing.assert_allclose(
        traj.pose, printed_pose(name, t, Z_DATUM_MM[name]), rtol=0, atol=1e-12
    )


@pytest.mark.parametrize("name", PAPER_TRAJECTORIES)
@pytest.mark.parametrize("datum", [0.0, 12.25, -3.0])
def test_explicit_datum_shifts_only_z(name, datum):
    traj = paper_trajectory(name, z_datum_mm=datum)
    t = np.arange(N_SAMPLES) * H
    np.testing.assert_allclose(traj.pose, printed_pose(name, t, datum), rtol=0, atol=1e-12)
    default = paper_trajectory(name)
    np.testing.assert_allclose(
        traj.pose[:, 2] - default.pose[:, 2], datum - Z_DATUM_MM[name], atol=1e-12
    )
    np.testing.assert_array_equal(
        np.delete(traj.pose, 2, axis=1), np.delete(default.pose, 2, axis=1)
    )
    np.testing.assert_array_equal(traj.rate, default.rate)
    np.testing.assert_array_equal(traj.accel, default.accel)


def test_active_axes_of_paper_trajectories():
    assert paper_trajectory("one").active_axes == ("x", "y", "z")
    assert paper_trajectory("two").active_axes == ("alpha", "beta")
    assert paper_trajectory("three").active_axes == ("x", "y", "z", "alpha", "beta")


def test_unknown_paper_trajectory_and_bad_duration_refused():
    with pytest.raises(TrajectoryError, match="unknown paper trajectory 'four'"):
        paper_trajectory("four")
    with pytest.raises(TrajectoryError, match="not a whole number of periods"):
        paper_trajectory("one", duration_s=10.005)


@pytest.mark.parametrize("name", PAPER_TRAJECTORIES)
def test_analytic_rate_and_accel_agree_with_finite_differences(name):
    """np.gradient (2nd order, also at the ends) errs by <= h^2/6 |f'''| inside and <= h^2/3 |f'''|
    at the ends, so |gradient(pose) - rate| <= h^2/3 * max|f'''| and likewise for accel with f''''.
    With h = 0.02 s that is <= 1.7e-3 mm/s, far below any plausible formula mistake."""
    traj = paper_trajectory(name)
    tol_rate = H**2 / 3.0 * THIRD_DERIVATIVE_BOUND[name] + 1e-9
    tol_accel = H**2 / 3.0 * FOURTH_DERIVATIVE_BOUND[name] + 1e-9
    fd_rate = np.gradient(traj.pose, H, axis=0, edge_order=2)
    fd_accel = np.gradient(traj.rate, H, axis=0, edge_order=2)
    assert np.all(np.abs(fd_rate - traj.rate) <= tol_rate), np.abs(fd_rate - traj.rate).max(axis=0)
    assert np.all(np.abs(fd_accel - traj.accel) <= tol_accel), np.abs(fd_accel - traj.accel).max(
        axis=0
    )
    # The tolerance is meaningful: a rate off by 1 % would fail somewhere.
    assert np.any(np.abs(0.01 * traj.rate) > tol_rate)


def _speed(v):
    return np.linalg.norm(v, axis=-1)


@pytest.mark.parametrize("name", PAPER_TRAJECTORIES)
@pytest.mark.parametrize("part", ["position", "orientation"])
def test_frenet_frame_is_orthonormal_where_moving(name, part):
    traj = paper_trajectory(name)
    tangent, normal, curvature = getattr(traj, f"{part}_frame")()
    cols = slice(0, 3) if part == "position" else slice(3, 6)
    moving = _speed(traj.rate[:, cols]) > 0.0
    expected_moving = {
        ("one", "position"): True,
        ("one", "orientation"): False,
        ("two", "position"): False,
        ("two", "orientation"): True,
        ("three", "position"): True,
        ("three", "orientation"): True,
    }[(name, part)]
    assert moving.all() if expected_moving else not moving.any()
    np.testing.assert_allclose(_speed(tangent[moving]), 1.0, atol=1e-12)
    # The tangent points along the rate.
    np.testing.assert_allclose(
        tangent[moving] * _speed(traj.rate[moving, cols])[:, None],
        traj.rate[moving, cols],
        atol=1e-12,
    )
    bends = _speed(normal) > 0.0
    assert bends[moving].all() if expected_moving else not bends.any()
    np.testing.assert_allclose(_speed(normal[bends]), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.sum(normal[bends] * tangent[bends], axis=-1), 0.0, atol=1e-12)
    # The normal is on the side the path bends to: accel . n = kappa |v|^2 > 0.
    a_dot_n = np.sum(traj.accel[bends, cols] * normal[bends], axis=-1)
    np.testing.assert_allclose(
        a_dot_n, curvature[bends] * _speed(traj.rate[bends, cols]) ** 2, rtol=1e-10
    )
    # Standing still: no tangent, normal or curvature.
    assert (
        not tangent[~moving].any() and not normal[~moving].any() and not curvature[~moving].any()
    )


def test_trajectory_one_curvature_matches_analytic_spiral():
    """kappa = |r' x r''| / |r'|^3 of r(t) = (t cos t, t sin t, 3t), derivatives written out
    here."""
    traj = paper_trajectory("one")
    t = np.arange(N_SAMPLES) * H
    c, s = np.cos(t), np.sin(t)
    r1 = np.stack([c - t * s, s + t * c, np.full_like(t, 3.0)], axis=-1)
    r2 = np.stack([-2.0 * s - t * c, 2.0 * c - t * s, np.zeros_like(t)], axis=-1)
    kappa = _speed(np.cross(r1, r2)) / _speed(r1) ** 3
    tangent, normal, curvature = traj.position_frame()
    np.testing.assert_allclose(curvature, kappa, rtol=1e-12)
    np.testing.assert_allclose(tangent, r1 / _speed(r1)[:, None], atol=1e-12)
    # The principal normal is parallel to (r' x r'') x r'.
    n_expected = np.cross(np.cross(r1, r2), r1)
    np.testing.assert_allclose(normal, n_expected / _speed(n_expected)[:, None], atol=1e-12)
    # Spot check: at t = 0 the spiral has |r'| = sqrt(10), |r' x r''| = |(1,0,3) x (0,2,0)| =
    # sqrt(40).
    assert curvature[0] == pytest.approx(math.sqrt(40.0) / 10.0**1.5, rel=1e-12)


def _from_rest(t):
    """x = t^2 + t^3, y = t^4 (a smooth curve, y ~ x^2 near the origin), alpha = 0.01 t^2: at rest
    at t = 0 with a non-zero acceleration."""
    z = np.zeros_like(t)
    return np.stack([t**2 + t**3, t**4, z + 265.0, 0.01 * t**2, z, z], axis=-1)


def _from_rest_curvature(t):
    """|x' y'' - y' x''| / |r'|^3 of (t^2 + t^3, t^4), written out."""
    x1, y1, x2, y2 = 2 * t + 3 * t**2, 4 * t**3, 2 + 6 * t, 12 * t**2
    return np.abs(x1 * y2 - y1 * x2) / (x1**2 + y1**2) ** 1.5


def test_start_from_rest_has_no_frame_at_the_resting_sample():
    """At t = 0 the central-difference rate is derivative error (1e-8 mm/s), not zero; it must not
    become a tangent, nor |v x a| / |v|^3 a curvature (it was 2e8 1/mm; the true one is 2)."""
    traj = parametric_trajectory("rest", _from_rest, duration_s=1.0)
    assert 0.0 < _speed(traj.rate[0, :3]) < 1e-6 and traj.accel[0, 0] == pytest.approx(2.0)
    for tangent, normal, curvature in (traj.position_frame(), traj.orientation_frame()):
        assert not tangent[0].any() and not normal[0].any() and curvature[0] == 0.0
        np.testing.assert_allclose(_speed(tangent[1:]), 1.0, atol=1e-12)
    t = traj.time_s[1:]
    np.testing.assert_allclose(traj.position_frame()[2][1:], _from_rest_curvature(t), rtol=1e-4)
    # Orientation: a straight line in alpha: unit tangent, no normal, no curvature.
    tangent_o, normal_o, curvature_o = traj.orientation_frame()
    np.testing.assert_allclose(tangent_o[1:], [[1.0, 0.0, 0.0]] * t.size, atol=1e-12)
    assert not normal_o.any() and not curvature_o.any()
    # Without the period the bare frame function keeps the absolute threshold only.
    from hybrid_mt_control.trajectories import frenet_frame

    assert frenet_frame(traj.rate[:, :3], traj.accel[:, :3])[2][0] > 1e6


def test_start_from_rest_in_a_csv_has_no_frame_at_the_resting_sample(tmp_path):
    """The one-sided edge difference gives |v| ~ 2 h^2 = 8e-4 mm/s at the resting first sample:
    still derivative error (< 0.1 |a| T), so no frame there; inside, the curvature is close to
    the true one."""
    t = np.arange(51) * H
    path = _write_csv(tmp_path / "rest.csv", [[ti, *pi] for ti, pi in zip(t, _from_rest(t))])
    traj = trajectory_from_csv(path)
    tangent, normal, curvature = traj.position_frame()
    assert _speed(traj.rate[0, :3]) > 1e-4  # not tiny: an absolute threshold cannot catch it
    assert not tangent[0].any() and not normal[0].any() and curvature[0] == 0.0
    np.testing.assert_allclose(curvature[5:-5], _from_rest_curvature(t[5:-5]), rtol=0.03)


def test_trajectory_two_position_still_orientation_is_a_7_degree_circle():
    traj = paper_trajectory("two")
    tangent, normal, curvature = traj.position_frame()
    assert not tangent.any() and not normal.any() and not curvature.any()
    tangent_o, normal_o, curvature_o = traj.orientation_frame()
    np.testing.assert_allclose(curvature_o, 1.0 / math.radians(7.0), rtol=1e-12)
    np.testing.assert_allclose(_speed(tangent_o), 1.0, atol=1e-12)
    # The normal points from (alpha, beta) to the circle's centre (0, 0).
    ab = traj.pose[:, 3:5]
    np.testing.assert_allclose(normal_o[:, :2], -ab / _speed(ab)[:, None], atol=1e-12)
    np.testing.assert_allclose(normal_o[:, 2], 0.0, atol=1e-15)
    np.testing.assert_allclose(tangent_o[:, 2], 0.0, atol=1e-15)


@pytest.mark.parametrize("name", PAPER_TRAJECTORIES)
def test_increments_are_next_minus_current_and_zero_at_end(name):
    traj = paper_trajectory(name)
    inc = traj.increments
    assert inc.shape == (N_SAMPLES, 6)
    for n in (0, 1, 137, N_SAMPLES - 2):
        np.testing.assert_array_equal(inc[n], traj.pose[n + 1] - traj.pose[n])
    np.testing.assert_array_equal(inc[-1], 0.0)
    # Eq. 18-19 read forward: P_f(n) = P_f(0) + sum of the increments before n.
    rebuilt = traj.pose[0] + np.concatenate([np.zeros((1, 6)), np.cumsum(inc[:-1], axis=0)])
    np.testing.assert_allclose(rebuilt, traj.pose, atol=1e-10)
    # Taylor: increment = T V + T^2/2 A + O(T^3 |f'''| / 6).
    taylor = H * traj.rate[:-1] + 0.5 * H**2 * traj.accel[:-1]
    assert np.all(np.abs(inc[:-1] - taylor) <= H**3 / 6.0 * THIRD_DERIVATIVE_BOUND[name] + 1e-12)


def test_increments_of_a_custom_trajectory_by_hand():
    pose = np.zeros((3, 6))
    pose[:, 0] = [1.0, 4.0, 9.0]
    pose[:, 4] = [0.5, 0.25, 0.0]
    traj = Trajectory(
        name="hand",
        period_s=0.1,
        time_s=np.array([0.0, 0.1, 0.2]),
        pose=pose,
        rate=np.zeros((3, 6)),
        accel=np.zeros((3, 6)),
    )
    expected = np.zeros((3, 6))
    expected[:, 0] = [3.0, 5.0, 0.0]
    expected[:, 4] = [-0.25, -0.25, 0.0]
    np.testing.assert_array_equal(traj.increments, expected)


# ------------------------------------------------------------------------------------------
# Feasibility
# ------------------------------------------------------------------------------------------


def _platform_legs(traj, platform_xy=(0.0, 0.0)):
    """Leg lengths with the base taking all x-y motion, computed here with the kinematics."""
    platform = np.array(traj.pose)
    platform[:, 0:2] = platform_xy
    return inverse_kinematics(platform, GEOMETRY)


def _first_bad(legs):
    """(first sample index, first leg index) outside the stroke, or None."""
    bad = (legs < GEOMETRY.stroke_min_mm) | (legs > GEOMETRY.stroke_max_mm)
    rows = np.flatnonzero(bad.any(axis=1))
    if rows.size == 0:
        return None
    k = int(rows[0])
    return k, int(np.flatnonzero(bad[k])[0])


# Documented leg ranges (module docstring), mm, to the printed 0.1 mm.
DOCUMENTED_LEG_RANGE = {"one": (269.5, 297.6), "two": (262.7, 290.2), "three": (266.1, 303.1)}


@pytest.mark.parametrize("name", PAPER_TRAJECTORIES)
def test_paper_trajectories_are_feasible_with_documented_datum(name):
    traj = paper_trajectory(name)
    legs = check_feasibility(traj)
    assert legs.shape == (N_SAMPLES, 6)
    assert np.all(legs >= GEOMETRY.stroke_min_mm) and np.all(legs <= GEOMETRY.stroke_max_mm)
    np.testing.assert_allclose(legs, _platform_legs(traj), atol=1e-12)
    lo, hi = DOCUMENTED_LEG_RANGE[name]
    assert round(float(legs.min()), 1) == lo and round(float(legs.max()), 1) == hi


def test_trajectory_one_printed_z_is_feasible_but_within_about_1mm_of_stroke_end():
    legs = check_feasibility(paper_trajectory("one", z_datum_mm=0.0))
    assert 306.9 < legs.max() <= GEOMETRY.stroke_max_mm


@pytest.mark.parametrize("name", ["two", "three"])
def test_printed_z_without_datum_refused_naming_first_sample_leg_and_limit(name):
    traj = paper_trajectory(name, z_datum_mm=0.0)
    k, leg = _first_bad(_platform_legs(traj))
    with pytest.raises(TrajectoryError) as info:
        check_feasibility(traj)
    msg = str(info.value)
    assert f"trajectory {name!r} sample {k} (t = {traj.time_s[k]:.3f} s)" in msg
    assert f"{LEG_NAMES[leg]} length" in msg
    assert "is below stroke min 258.0 mm" in msg


def _rising_tilting(sign, phase):
    """From the home pose z rises 3 mm/s while the platform wobbles: legs exceed the stroke max
    somewhere after t ~ 6.8 s, at a sample and leg that depend on the wobble's phase."""
    z0 = GEOMETRY.home_pose()[2]

    def pose_of_time(t):
        return np.stack(
            [
                3.0 * np.sin(t),
                2.0 * np.cos(t),
                z0 + 3.0 * t,
                sign * 3.0 * DEG * np.sin(t + phase),
                2.0 * DEG * np.cos(t + phase),
                DEG * np.sin(2.0 * t),
            ],
            axis=-1,
        )

    return pose_of_time


@pytest.mark.parametrize(
    "sign,phase", [(1, 0.0), (1, 2.0), (1, 4.0), (-1, 0.0), (-1, 2.0), (-1, 4.0)]
)
def test_too_high_parametric_trajectory_refused_at_first_bad_sample(sign, phase):
    traj = parametric_trajectory("rising", _rising_tilting(sign, phase), duration_s=10.0)
    legs = _platform_legs(traj)
    k, leg = _first_bad(legs)
    assert 0 < k < N_SAMPLES - 1
    assert legs[k, leg] > GEOMETRY.stroke_max_mm
    # Later samples are worse: a check that reported the worst sample would name a later one.
    assert legs[k:].max() > legs[k].max() + 1.0
    with pytest.raises(TrajectoryError) as info:
        check_feasibility(traj)
    msg = str(info.value)
    assert re.search(rf"sample {k} \(t = {traj.time_s[k]:.3f} s\)", msg), msg
    assert f"{LEG_NAMES[leg]} length {legs[k, leg]:.3f} mm exceeds stroke max 308.0 mm" in msg
    # It IS the first: the same trajectory cut just before sample k passes.
    head = parametric_trajectory("rising", _rising_tilting(sign, phase), duration_s=(k - 1) * H)
    assert check_feasibility(head).shape == (k, 6)


@pytest.mark.parametrize(
    "axis,speed,travel,platform_xy",
    [
        (0, 30.0, 100.0, (0.0, 0.0)),
        (1, -40.0, 50.0, (0.0, 0.0)),
        (0, 30.0, 100.0, (6.0, 0.0)),
        (1, 25.0, 80.0, (0.0, -4.0)),
    ],
)
def test_base_travel_violation_names_axis_and_limit(axis, speed, travel, platform_xy):
    home = GEOMETRY.home_pose()

    def pose_of_time(t):
        pose = np.tile(home, (t.size, 1))
        pose[:, axis] = speed * t
        return pose

    traj = parametric_trajectory("sweep", pose_of_time, duration_s=10.0)
    base = traj.pose[:, axis] - platform_xy[axis]
    k = int(np.flatnonzero(np.abs(base) > travel)[0])
    with pytest.raises(TrajectoryError) as info:
        check_feasibility(traj, base_travel_mm=travel, platform_xy_mm=platform_xy)
    msg = str(info.value)
    assert f"sample {k} (t = {traj.time_s[k]:.3f} s)" in msg
    assert f"base_{'xy'[axis]} position {base[k]:.3f} mm" in msg
    assert f"exceeds travel limit +/-{travel:.1f} mm" in msg
    # Just inside the travel: fine.
    ok = check_feasibility(
        traj, base_travel_mm=float(np.abs(base).max()) + 1e-6, platform_xy_mm=platform_xy
    )
    assert ok.shape == (N_SAMPLES, 6)


def test_platform_offset_moves_legs_not_base():
    traj = paper_trajectory("one")
    legs = check_feasibility(traj, platform_xy_mm=(10.0, 0.0))
    np.testing.assert_allclose(legs, _platform_legs(traj, (10.0, 0.0)), atol=1e-12)
    assert not np.allclose(legs, _platform_legs(traj))


def test_condition_number_limit_refused():
    strict = PlatformGeometry(max_condition_number=2.0)  # the default layout has about 3.4..4.1
    with pytest.raises(
        TrajectoryError, match=r"sample 0 \(t = 0.000 s\).*condition number .* exceeds limit 2\b"
    ):
        check_feasibility(paper_trajectory("one"), geometry=strict)


# ------------------------------------------------------------------------------------------
# Parametric trajectories
# ------------------------------------------------------------------------------------------


def test_parametric_derivatives_match_analytic_ones():
    """Central differences with step 1e-4 s: rate error ~ step^2 |f'''| / 6 ~ 2e-8 (tolerance
    1e-6);
    accel error is dominated by round-off ~ 4 eps |f| / step^2 (~ 4e-5 mm/s^2 for z ~ 267 mm), so
    its tolerance is 1e-6 + 8 eps max|f| / step^2 per axis."""
    step = 1e-4
    param = parametric_trajectory(
        "three-lambda", trajectory_three_of_time, duration_s=10.0, step_s=step
    )
    exact = paper_trajectory("three")
    np.testing.assert_allclose(param.time_s, exact.time_s, atol=1e-12)
    np.testing.assert_allclose(param.pose, exact.pose, rtol=0, atol=1e-12)
    np.testing.assert_allclose(param.rate, exact.rate, rtol=0, atol=1e-6)
    accel_tol = 1e-6 + 8 * EPS * np.abs(exact.pose).max(axis=0) / step**2
    assert np.all(np.abs(param.accel - exact.accel) <= accel_tol), np.abs(
        param.accel - exact.accel
    ).max(axis=0)
    # x, y and the angles are small numbers: there the accel is good to 1e-6 as well.
    np.testing.assert_allclose(
        param.accel[:, [0, 1, 3, 4, 5]], exact.accel[:, [0, 1, 3, 4, 5]], rtol=0, atol=1e-6
    )
    assert param.active_axes == ("x", "y", "z", "alpha", "beta")
    assert param.period_s == H and param.n_samples == N_SAMPLES


def test_parametric_helix_frame_matches_analytic_frenet_frame():
    """r(t) = (a cos t, a sin t, b t): kappa = a / (a^2 + b^2), T = r'/|r'|, N = -(cos t, sin t,
    0)."""
    a, b = 6.0, 2.5

    def helix(t):
        z = np.zeros_like(t)
        return np.stack([a * np.cos(t), a * np.sin(t), 260.0 + b * t, z, z, z], axis=-1)

    traj = parametric_trajectory("helix", helix, duration_s=4.0, period_s=0.05)
    tangent, normal, curvature = traj.position_frame()
    t = traj.time_s
    r1 = np.stack([-a * np.sin(t), a * np.cos(t), np.full_like(t, b)], axis=-1)
    np.testing.assert_allclose(tangent, r1 / math.hypot(a, b), atol=1e-7)
    np.testing.assert_allclose(
        normal, np.stack([-np.cos(t), -np.sin(t), 0 * t], axis=-1), atol=1e-5
    )
    np.testing.assert_allclose(curvature, a / (a * a + b * b), rtol=1e-5)
    assert traj.active_axes == ("x", "y", "z")


def test_parametric_wrong_shape_refused():
    with pytest.raises(
        TrajectoryError, match=r"pose_of_time must return shape \[51, 6\], got \(6, 51\)"
    ):
        parametric_trajectory("bad", lambda t: np.zeros((6, t.size)), duration_s=1.0)


def test_parametric_non_finite_sample_refused_with_index():
    def with_hole(t):
        pose = trajectory_three_of_time(t)
        pose[np.isclose(t, 0.5, atol=1e-9), 4] = np.nan
        return pose

    with pytest.raises(TrajectoryError, match=r"^pose of sample 25 is not finite$"):
        parametric_trajectory("hole", with_hole, duration_s=1.0)


# ------------------------------------------------------------------------------------------
# CSV trajectories
# ------------------------------------------------------------------------------------------


def _write_csv(path, rows, header=CSV_COLUMNS):
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        for row in rows:
            writer.writerow([v if isinstance(v, str) else repr(float(v)) for v in row])
    return path


def _three_rows(n=None, t0=0.0):
    traj = paper_trajectory("three")
    sl = slice(None) if n is None else slice(0, n)
    return [[t0 + t, *p] for t, p in zip(traj.time_s[sl], traj.pose[sl])]


def test_csv_round_trip_of_trajectory_three(tmp_path):
    """np.gradient errs by <= h^2/6 |f'''| inside, <= h^2/3 |f'''| at the two end samples; the
    accel (gradient of the gradient) by <= h^2/3 |f''''| inside, and much more at the ends."""
    exact = paper_trajectory("three")
    path = _write_csv(tmp_path / "three.csv", _three_rows())
    traj = trajectory_from_csv(path)
    assert traj.name == "three"
    assert traj.period_s == pytest.approx(H, abs=1e-12)
    assert traj.n_samples == N_SAMPLES
    np.testing.assert_array_equal(traj.pose, exact.pose)
    np.testing.assert_allclose(traj.time_s, exact.time_s, atol=1e-12)
    m3, m4 = THIRD_DERIVATIVE_BOUND["three"], FOURTH_DERIVATIVE_BOUND["three"]
    rate_err = np.abs(traj.rate - exact.rate)
    accel_err = np.abs(traj.accel - exact.accel)
    assert np.all(rate_err[1:-1] <= H**2 / 6 * m3 + 1e-9), rate_err[1:-1].max(axis=0)
    assert np.all(rate_err[[0, -1]] <= H**2 / 3 * m3 + 1e-9), rate_err[[0, -1]].max(axis=0)
    assert np.all(accel_err[2:-2] <= H**2 / 3 * m4 + 1e-9), accel_err[2:-2].max(axis=0)
    assert np.all(accel_err <= 0.2 * np.abs(exact.accel).max(axis=0) + 1e-9)
    assert traj.active_axes == ("x", "y", "z", "alpha", "beta")
    # The Frenet frame follows: curvature inside agrees with the analytic one to ~1e-3 relative.
    k_csv = traj.position_frame()[2][5:-5]
    k_exact = exact.position_frame()[2][5:-5]
    np.testing.assert_allclose(k_csv, k_exact, rtol=2e-3)


def test_load_trajectory_takes_a_paper_name_or_a_csv_path(tmp_path):
    short = load_trajectory("two", period_s=0.01, duration_s=2.0)
    expected = paper_trajectory("two", period_s=0.01, duration_s=2.0)
    assert short.n_samples == 201 and short.period_s == 0.01
    np.testing.assert_array_equal(short.pose, expected.pose)
    np.testing.assert_array_equal(load_trajectory("one").pose, paper_trajectory("one").pose)
    path = _write_csv(tmp_path / "first.csv", _three_rows(20))
    for spec in (path, str(path)):
        traj = load_trajectory(spec, duration_s=99.0)  # a CSV keeps its own length and period
        assert traj.name == "first" and traj.n_samples == 20
        np.testing.assert_array_equal(traj.pose, trajectory_from_csv(path).pose)


@pytest.mark.parametrize("spec", ["four", "", "  ", "/no/such/path.csv"])
def test_load_trajectory_names_an_unknown_spec_and_the_choices(spec):
    with pytest.raises(UnknownTrajectoryError) as info:
        load_trajectory(spec)
    assert str(info.value) == (
        f"unknown trajectory {spec!r}: not one of one, two, three and no such CSV file or "
        "part program"
    )
    assert isinstance(info.value, TrajectoryError)  # callers that catch TrajectoryError still do


def test_load_trajectory_passes_on_the_error_of_a_malformed_csv(tmp_path):
    header = ("t", "x", "y", "z", "a", "b", "g")
    path = _write_csv(tmp_path / "bad.csv", _three_rows(5), header=header)
    with pytest.raises(TrajectoryError, match="header must be") as info:
        load_trajectory(path)
    assert not isinstance(info.value, UnknownTrajectoryError)


def test_csv_period_detected_time_shifted_to_zero_and_blank_lines_ignored(tmp_path):
    rows = [[1.5 + 0.01 * i, 0.1 * i, 0, 265.0, 0, 0, 0] for i in range(7)]
    path = tmp_path / "ramp.csv"
    with path.open("w", newline="") as f:
        f.write(" t_s , x_mm,y_mm,z_mm,alpha_rad,beta_rad,gamma_rad\n")
        for i, row in enumerate(rows):
            f.write(",".join(repr(float(v)) for v in row) + "\n")
            if i == 2:
                f.write("\n")
    traj = trajectory_from_csv(path, name="ramp")
    assert traj.name == "ramp"
    assert traj.period_s == pytest.approx(0.01, rel=1e-12)
    np.testing.assert_allclose(traj.time_s, 0.01 * np.arange(7), atol=1e-12)
    np.testing.assert_allclose(traj.rate[:, 0], 10.0, rtol=1e-9)
    np.testing.assert_allclose(traj.accel[:, 0], 0.0, atol=1e-6)
    assert traj.active_axes == ("x",)


def _bad_header(path):
    _write_csv(path, _three_rows(5), header=("t", "x", "y", "z", "a", "b", "g"))
    return r"header must be t_s,x_mm,y_mm,z_mm,alpha_rad,beta_rad,gamma_rad, got t,x,y,z,a,b,g"


def _missing_column(path):
    rows = _three_rows(6)
    rows[2] = rows[2][:-1]  # line 4 (header is line 1)
    _write_csv(path, rows)
    return r":4: expected 7 values, got 6$"


def _extra_column(path):
    rows = _three_rows(6)
    rows[4] = rows[4] + [0.0]  # line 6
    _write_csv(path, rows)
    return r":6: expected 7 values, got 8$"


def _non_numeric(path):
    rows = _three_rows(6)
    rows[1][3] = "abc"  # line 3
    _write_csv(path, rows)
    return r":3: could not convert string to float: 'abc'"


def _non_uniform(path):
    rows = _three_rows(8)
    rows[5][0] += 0.004
    _write_csv(path, rows)
    return r": samples must be uniformly spaced in t_s"


def _decreasing_time(path):
    rows = _three_rows(8)[::-1]
    _write_csv(path, rows)
    return r": samples must be uniformly spaced in t_s"


def _too_few(path):
    _write_csv(path, _three_rows(2))
    return r": need at least 3 samples, got 2"


def _empty(path):
    path.write_text("")
    return r": header must be t_s,x_mm"


@pytest.mark.parametrize(
    "make",
    [
        _bad_header,
        _missing_column,
        _extra_column,
        _non_numeric,
        _non_uniform,
        _decreasing_time,
        _too_few,
        _empty,
    ],
    ids=lambda f: f.__name__.strip("_"),
)
def test_malformed_csv_refused_naming_file_line_and_problem(tmp_path, make):
    path = tmp_path / "bad.csv"
    pattern = make(path)
    with pytest.raises(TrajectoryError) as info:
        trajectory_from_csv(path)
    msg = str(info.value)
    assert msg.startswith(str(path)), msg
    assert re.search(pattern, msg), msg


def test_csv_non_finite_value_refused_with_sample_index(tmp_path):
    rows = _three_rows(10)
    rows[5][2] = "nan"  # line 7, sample 5
    path = _write_csv(tmp_path / "nan.csv", rows)
    with pytest.raises(TrajectoryError, match=r"^pose of sample 5 is not finite$"):
        trajectory_from_csv(path)


# ------------------------------------------------------------------------------------------
# The Trajectory container
# ------------------------------------------------------------------------------------------


def _arrays(n=10):
    t = np.arange(n) * H
    return t, np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6))


@pytest.mark.parametrize(
    "field,sample,axis,value",
    [
        ("pose", 7, 2, np.nan),
        ("rate", 3, 5, np.inf),
        ("accel", 0, 0, -np.inf),
        ("pose", 9, 4, np.inf),
    ],
)
def test_non_finite_samples_refused_with_index(field, sample, axis, value):
    t, pose, rate, accel = _arrays()
    arrays = {"pose": pose, "rate": rate, "accel": accel}
    arrays[field][sample, axis] = value
    with pytest.raises(TrajectoryError, match=rf"^{field} of sample {sample} is not finite$"):
        Trajectory(name="x", period_s=H, time_s=t, **arrays)


@PROPERTY
@given(st.integers(0, 19), st.integers(0, 5), st.sampled_from([np.nan, np.inf, -np.inf]))
def test_first_non_finite_sample_is_named(first, axis, value):
    t, pose, rate, accel = _arrays(20)
    pose[first, axis] = value
    pose[first:, (axis + 1) % 6] = np.nan  # more bad samples later
    with pytest.raises(TrajectoryError, match=rf"^pose of sample {first} is not finite$"):
        Trajectory(name="x", period_s=H, time_s=t, pose=pose, rate=rate, accel=accel)


def test_non_finite_time_refused_with_index():
    t, pose, rate, accel = _arrays()
    t[4] = np.nan
    with pytest.raises(TrajectoryError, match=r"^time_s of sample 4 is not finite$"):
        Trajectory(name="x", period_s=H, time_s=t, pose=pose, rate=rate, accel=accel)


def test_malformed_containers_refused():
    t, pose, rate, accel = _arrays()
    with pytest.raises(TrajectoryError, match=r"rate must have shape \[10, 6\], got \(10, 5\)"):
        Trajectory(name="x", period_s=H, time_s=t, pose=pose, rate=rate[:, :5], accel=accel)
    with pytest.raises(TrajectoryError, match="at least 2 samples, got 1"):
        Trajectory(
            name="x", period_s=H, time_s=t[:1], pose=pose[:1], rate=rate[:1], accel=accel[:1]
        )
    for bad in (0.0, -0.02, np.nan, np.inf):
        with pytest.raises(TrajectoryError, match="period_s must be finite and > 0"):
            Trajectory(name="x", period_s=bad, time_s=t, pose=pose, rate=rate, accel=accel)
    with pytest.raises(TrajectoryError, match=r"time_s must have shape \[N\]"):
        Trajectory(name="x", period_s=H, time_s=t[:, None], pose=pose, rate=rate, accel=accel)


def test_trajectory_is_read_only_and_does_not_freeze_callers_arrays():
    t, pose, rate, accel = _arrays()
    traj = Trajectory(name="x", period_s=H, time_s=t, pose=pose, rate=rate, accel=accel)
    for name in ("time_s", "pose", "rate", "accel"):
        with pytest.raises(ValueError):
            getattr(traj, name)[0, ...] = 1.0
    # The caller keeps writable arrays, and writing to them does not change the trajectory.
    pose[0, 0] = 5.0
    t[1] = 3.0
    assert traj.pose[0, 0] == 0.0 and traj.time_s[1] == H
    assert AXIS_NAMES == ("x", "y", "z", "alpha", "beta", "gamma")
