"""Tests of hybrid_mt_control.contour: the Koren-style contour-error estimate, the true distance
to the sampled path, IAE and Er,max. No ROS needed.

Notation: e = P_f - P_a, t the unit tangent at the reference, s the arc length by which the
actual point lags behind the reference, d its offset from the path, kappa the curvature and tau
the torsion of the path.
"""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from hybrid_mt_control.contour import contour_error_estimate, er_max, iae, path_distance
from hybrid_mt_control.trajectories import paper_trajectory, parametric_trajectory

# No example database on disk, no deadline (shared CI), reproducible examples.
PROPERTY = settings(database=None, deadline=None, derandomize=True, max_examples=150)


def _finite(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


vec3 = st.tuples(_finite(-100, 100), _finite(-100, 100), _finite(-100, 100)).map(np.array)
direction = (
    st.tuples(_finite(-1, 1), _finite(-1, 1), _finite(-1, 1))
    .map(np.array)
    .filter(lambda v: np.linalg.norm(v) > 0.1)
    .map(lambda v: v / np.linalg.norm(v))
)


def _norm(v):
    return np.linalg.norm(v, axis=-1)


def _rotation(seed):
    """A fixed random proper rotation [3, 3] (QR of a seeded Gaussian matrix)."""
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


# ------------------------------------------------------------------------------------------
# Straight lines and standing still
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("curvature_term", [False, True])
def test_lag_along_axis_aligned_line_is_exactly_zero(curvature_term):
    t = np.array([0.0, 1.0, 0.0])
    ref = np.array([3.0, 7.0, 260.0])
    actual = ref - np.array([0.0, 2.5, 0.0])
    eps = contour_error_estimate(
        ref, actual, t, normal=np.zeros(3), curvature=0.0, curvature_term=curvature_term
    )
    np.testing.assert_array_equal(eps, 0.0)


@PROPERTY
@given(vec3, direction, _finite(-50, 50))
def test_lag_along_a_straight_line_is_not_counted(ref, t, lag):
    eps = contour_error_estimate(ref, ref - lag * t, t)
    assert _norm(eps) <= 1e-12 * (1.0 + abs(lag) + _norm(ref))


@PROPERTY
@given(vec3, direction, direction, _finite(-50, 50), _finite(-5, 5))
def test_normal_offset_is_fully_counted_and_points_to_the_path(ref, t, m, lag, d):
    m = m - np.dot(m, t) * t  # a direction normal to the line
    assume(_norm(m) > 0.1)
    m = m / _norm(m)
    actual = ref - lag * t - d * m  # lagging by `lag`, displaced by -d m off the line
    eps = contour_error_estimate(ref, actual, t)
    # The whole offset counts, pointing from the actual point back to the line (+d m).
    np.testing.assert_allclose(eps, d * m, atol=1e-11 * (1.0 + abs(lag) + _norm(ref)))


@PROPERTY
@given(vec3, vec3)
def test_standing_still_path_counts_the_whole_error(ref, actual):
    zero = np.zeros(3)
    np.testing.assert_array_equal(contour_error_estimate(ref, actual, zero), ref - actual)
    np.testing.assert_array_equal(
        contour_error_estimate(ref, actual, zero, normal=zero, curvature=0.0, curvature_term=True),
        ref - actual,
    )


def test_trajectory_two_position_part_counts_the_whole_error():
    traj = paper_trajectory("two")
    tangent, normal, curvature = traj.position_frame()
    ref = traj.pose[:, :3]
    actual = ref + np.random.default_rng(7).normal(scale=0.05, size=ref.shape)
    eps = contour_error_estimate(ref, actual, tangent, normal, curvature, curvature_term=True)
    np.testing.assert_array_equal(eps, ref - actual)


def test_start_from_rest_counts_the_whole_error_with_the_curvature_term():
    """A parametric trajectory starting from rest (x = t^2 + t^3, y = t^4): at the resting sample
    the
    whole error counts, also with the curvature term (a frame built from the 1e-8 mm/s derivative
    error had a curvature of 2e8 1/mm and turned a 1 um error into a 100 mm 'contour error')."""

    def from_rest(t):
        z = np.zeros_like(t)
        return np.stack([t**2 + t**3, t**4, z + 265.0, z, z, z], axis=-1)

    traj = parametric_trajectory("rest", from_rest, duration_s=1.0)
    tangent, normal, curvature = traj.position_frame()
    ref = traj.pose[0, :3]
    actual = ref - np.array([1e-3, 1e-3, 0.0])
    eps = contour_error_estimate(
        ref, actual, tangent[0], normal[0], curvature[0], curvature_term=True
    )
    np.testing.assert_array_equal(eps, ref - actual)


def test_batch_broadcasting_and_missing_curvature_inputs():
    ref = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    actual = np.array([[1.0, 2.0, 3.0], [1.0, 1.0, 0.0]])
    tangent = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    eps = contour_error_estimate(ref, actual, tangent)
    np.testing.assert_array_equal(eps, [[0.0, -2.0, -3.0], [0.0, 0.0, 0.0]])
    # One reference, many actual points.
    many = contour_error_estimate(ref[0], actual, tangent[0])
    np.testing.assert_array_equal(many, [[0.0, -2.0, -3.0], [0.0, -1.0, 0.0]])
    with pytest.raises(ValueError, match="curvature_term needs normal and curvature"):
        contour_error_estimate(ref, actual, tangent, curvature_term=True)


# ------------------------------------------------------------------------------------------
# Circle: exact distance |R - |p - c||
# ------------------------------------------------------------------------------------------
#
# Reference at angle theta0 on a circle of radius R (kappa = 1/R); the actual point lags by
# arc s (phi = kappa s) and sits at radius rho = R + d (d > 0 outside). In the circle's plane,
# with N the principal normal at the reference (towards the centre), exactly:
#     eps1 . N = rho cos phi - R                                   (no curvature term)
#     eps2 . N = rho cos phi - R + rho^2 sin^2 phi / (2 R)          (with it)
# and both are parallel to N. The exact signed distance towards the path is d, so
#     delta1 = eps1 . N - d = -2 rho sin^2(phi/2)
#     delta2 = eps2 . N - d = 2 rho sin^2(phi/2) (d - rho sin^2(phi/2)) / R
# giving the bounds (from sin x <= x) on the magnitudes against the exact distance |d|:
#     | |eps1| - |d| | <= (1 + kappa d) kappa s^2 / 2
#     | |eps2| - |d| | <= (1 + kappa d) kappa^2 s^2 (|d| + (1 + kappa d) kappa s^2 / 4) / 2
# i.e. kappa s^2 / 2 without the term, and kappa^2 |d| s^2 / 2 + kappa^3 s^4 / 8 with it (no
# s^3 term on a circle: by symmetry, the s^3 error of the term needs torsion, see the helix).


def _circle_case(radius, theta0, s, d, seed):
    """(reference, actual, tangent, normal, curvature, centre) of a circle in a rotated plane."""
    rot = _rotation(seed)
    centre = np.array([1.0, -2.0, 250.0])

    def on_plane(v):
        return centre + rot @ v

    ref = on_plane(radius * np.array([math.cos(theta0), math.sin(theta0), 0.0]))
    phi = s / radius
    actual = on_plane(
        (radius + d) * np.array([math.cos(theta0 - phi), math.sin(theta0 - phi), 0.0])
    )
    tangent = rot @ np.array([-math.sin(theta0), math.cos(theta0), 0.0])
    normal = rot @ np.array([-math.cos(theta0), -math.sin(theta0), 0.0])
    return ref, actual, tangent, normal, 1.0 / radius, centre


circle_cases = st.tuples(
    _finite(1.0, 50.0),  # R, mm
    _finite(-math.pi, math.pi),  # theta0
    _finite(0.0, 0.5),  # kappa s
    _finite(-0.1, 0.1),  # kappa d
    st.integers(0, 10_000),  # plane orientation
)


@PROPERTY
@given(circle_cases)
def test_circle_estimate_against_exact_radial_distance(case):
    radius, theta0, ks, kd, seed = case
    kappa, s, d = 1.0 / radius, ks * radius, kd * radius
    ref, actual, tangent, normal, curvature, centre = _circle_case(radius, theta0, s, d, seed)
    exact = abs(radius - _norm(actual - centre))
    eps1 = contour_error_estimate(ref, actual, tangent)
    eps2 = contour_error_estimate(ref, actual, tangent, normal, curvature, curvature_term=True)
    round_off = 1e-12 * (radius + 260.0)
    bound1 = (1 + kappa * d) * kappa * s**2 / 2
    bound2 = (1 + kappa * d) * kappa**2 * s**2 * (abs(d) + (1 + kappa * d) * kappa * s**2 / 4) / 2
    assert abs(_norm(eps1) - exact) <= bound1 * (1 + 1e-9) + round_off
    assert abs(_norm(eps2) - exact) <= bound2 * (1 + 1e-9) + round_off
    # Closed forms along the normal (both estimates are parallel to N).
    rho, phi = radius + d, ks
    delta1 = np.dot(eps1, normal) - d
    delta2 = np.dot(eps2, normal) - d
    np.testing.assert_allclose(
        delta1, -2 * rho * math.sin(phi / 2) ** 2, rtol=1e-7, atol=round_off
    )
    np.testing.assert_allclose(
        delta2,
        2 * rho * math.sin(phi / 2) ** 2 * (d - rho * math.sin(phi / 2) ** 2) / radius,
        rtol=1e-6,
        atol=round_off,
    )
    np.testing.assert_allclose(eps1, np.dot(eps1, normal) * normal, atol=round_off)
    np.testing.assert_allclose(eps2, np.dot(eps2, normal) * normal, atol=round_off)
    # The first-order error really is ~ kappa s^2 / 2, and the term removes most of it:
    # |delta2| / |delta1| = |d - rho sin^2(phi/2)| / R <= kappa |d| + (1 + kappa d) kappa^2 s^2 / 4
    # < 0.2.
    assert abs(delta1) >= bound1 * (1 - ks**2 / 12) - round_off
    assert abs(delta2) <= 0.2 * abs(delta1) + round_off


@pytest.mark.parametrize("ks", [0.02, 0.05, 0.1, 0.2, 0.4])
@pytest.mark.parametrize("kd", [-0.05, 0.0, 0.02, 0.08])
@pytest.mark.parametrize("radius", [2.0, 10.0])
def test_circle_error_orders_on_a_grid(radius, ks, kd):
    """Grid version with the orders spelled out: without the term the error is kappa s^2 / 2 to
    within a factor (1 + kappa d)(1 +- kappa^2 s^2 / 12); with it, at d = 0 it is at most
    kappa^3 s^4 / 8, and for d != 0 at most about kappa^2 |d| s^2 / 2 (plus the s^4 part)."""
    kappa, s, d = 1.0 / radius, ks * radius, kd * radius
    ref, actual, tangent, normal, curvature, centre = _circle_case(radius, 0.3, s, d, seed=1)
    exact = abs(radius - _norm(actual - centre))
    err1 = abs(_norm(contour_error_estimate(ref, actual, tangent)) - exact)
    err2 = abs(
        _norm(contour_error_estimate(ref, actual, tangent, normal, curvature, True)) - exact
    )
    tiny = 1e-11
    lead1 = (1 + kappa * d) * kappa * s**2 / 2
    assert err1 <= lead1 + tiny
    if d <= 0.0:  # |eps1| moves away from |d| (for small d > 0, |eps1| may cross zero)
        assert err1 >= lead1 * (1 - ks**2 / 12) - tiny
    if d == 0.0:
        assert err2 <= kappa**3 * s**4 / 8 + tiny
    else:
        assert (
            err2
            <= (1 + kappa * d)
            * kappa**2
            * s**2
            * (abs(d) + (1 + kappa * d) * kappa * s**2 / 4)
            / 2
            + tiny
        )
    assert err2 <= 0.2 * lead1 + tiny


def test_curvature_term_sign_matters():
    """Flip the normal and the with-term estimate gets about twice as bad as without it."""
    ref, actual, tangent, normal, curvature, centre = _circle_case(5.0, 0.0, 1.0, 0.0, seed=3)
    exact = abs(5.0 - _norm(actual - centre))
    good = _norm(contour_error_estimate(ref, actual, tangent, normal, curvature, True))
    first = _norm(contour_error_estimate(ref, actual, tangent))
    flipped = _norm(contour_error_estimate(ref, actual, tangent, -normal, curvature, True))
    assert abs(good - exact) < 0.02 * abs(first - exact)
    assert abs(flipped - exact) > 1.9 * abs(first - exact)


# ------------------------------------------------------------------------------------------
# Helix: exact distance by numeric minimisation over the helix parameter
# ------------------------------------------------------------------------------------------
#
# r(u) = (a cos u, a sin u, b u); speed c = sqrt(a^2 + b^2), kappa = a / c^2, tau = b / c^2,
# T = r'/c, N = -(cos u, sin u, 0), B = T x N. The actual point lags by arc s (parameter s / c)
# and is offset by d in the normal plane of its own foot point (direction psi between N and B),
# so its exact distance is |d| up to the curve's bending; it is computed numerically here.
# Leading-order errors of |eps| against the exact distance (Taylor expansion of r(u0 - s/c)):
#     without the term: (1 + kappa d) kappa s^2 / 2
#     with the term:    kappa |tau| s^3 / 6 + (kappa^2 + tau^2) |d| s^2 / 2 + kappa^3 s^4 / 8
# tested with margins 5 % and 25 % for the higher orders, for kappa s <= 0.5, kappa d <= 0.05
# and |tau| <= kappa.


def _helix(a, b):
    c = math.hypot(a, b)

    def r(u):
        return np.array([a * math.cos(u), a * math.sin(u), b * u])

    def tangent(u):
        return np.array([-a * math.sin(u), a * math.cos(u), b]) / c

    def normal(u):
        return np.array([-math.cos(u), -math.sin(u), 0.0])

    return r, tangent, normal, c, a / c**2, b / c**2


def _exact_distance_to_helix(r, point, u_near, c):
    """min over u of |r(u) - point|, by bounded scalar minimisation near u_near (and a dense scan
    that makes sure the bounded search is around the global minimum of the neighbourhood)."""
    half = 2.0 / c  # 2 mm of arc either side
    res = minimize_scalar(
        lambda u: float(np.sum((r(u) - point) ** 2)),
        bounds=(u_near - half, u_near + half),
        method="bounded",
        options={"xatol": 1e-13, "maxiter": 2000},
    )
    assert res.success
    assert u_near - half < res.x < u_near + half
    dense = np.linspace(u_near - 4 * half, u_near + 4 * half, 4001)
    scan = min(float(np.sum((r(u) - point) ** 2)) for u in dense)
    assert res.fun <= scan + 1e-12
    return math.sqrt(res.fun)


helix_cases = st.tuples(
    _finite(2.0, 20.0),  # a, mm
    _finite(0.2, 1.0),  # |b| / a (so |tau| <= kappa)
    st.booleans(),  # handedness
    _finite(-5.0, 5.0),  # u0
    _finite(0.01, 0.5),  # kappa s
    _finite(0.0, 0.05),  # kappa d
    _finite(0.0, 2 * math.pi),  # psi: offset direction in the normal plane
)


@settings(database=None, deadline=None, derandomize=True, max_examples=60)
@given(helix_cases)
def test_helix_estimate_against_numerically_exact_distance(case):
    a, b_over_a, right, u0, ks, kd, psi = case
    b = a * b_over_a * (1.0 if right else -1.0)
    r, tangent, normal, c, kappa, tau = _helix(a, b)
    s, d = ks / kappa, kd / kappa
    u_lag = u0 - s / c
    n_lag = normal(u_lag)
    b_lag = np.cross(tangent(u_lag), n_lag)
    actual = r(u_lag) + d * (math.cos(psi) * n_lag + math.sin(psi) * b_lag)
    exact = _exact_distance_to_helix(r, actual, u_lag, c)
    assert exact <= d + 1e-9  # the foot point r(u_lag) is at distance d
    ref = r(u0)
    eps1 = contour_error_estimate(ref, actual, tangent(u0))
    eps2 = contour_error_estimate(ref, actual, tangent(u0), normal(u0), kappa, curvature_term=True)
    bound1 = (1 + kappa * d) * kappa * s**2 / 2
    bound2 = kappa * abs(tau) * s**3 / 6 + (kappa**2 + tau**2) * d * s**2 / 2 + kappa**3 * s**4 / 8
    slack = 1e-9
    assert abs(_norm(eps1) - exact) <= 1.05 * bound1 + slack
    assert abs(_norm(eps2) - exact) <= 1.25 * bound2 + slack


@pytest.mark.parametrize("ks", [0.05, 0.1, 0.2, 0.4])
@pytest.mark.parametrize("a,b", [(5.0, 2.0), (10.0, -10.0), (3.0, 1.0)])
def test_helix_point_on_path_curvature_term_leaves_torsion_order_s3(a, b, ks):
    """A point exactly on the helix (d = 0, exact distance 0): without the term |eps| ~ kappa s^2
    / 2,
    with it |eps| ~ kappa |tau| s^3 / 6 (the binormal drift), much smaller."""
    r, tangent, normal, c, kappa, tau = _helix(a, b)
    u0 = 1.1
    s = ks / kappa
    actual = r(u0 - s / c)
    assert _exact_distance_to_helix(r, actual, u0 - s / c, c) <= 1e-9
    e1 = _norm(contour_error_estimate(r(u0), actual, tangent(u0)))
    e2 = _norm(contour_error_estimate(r(u0), actual, tangent(u0), normal(u0), kappa, True))
    lead1 = kappa * s**2 / 2
    lead2 = kappa * abs(tau) * s**3 / 6
    assert 0.9 * lead1 <= e1 <= 1.05 * lead1
    assert 0.7 * lead2 <= e2 <= 1.25 * (lead2 + kappa**3 * s**4 / 8)
    assert e2 < 0.2 * e1


def test_module_frame_with_estimate_on_trajectory_one_lag():
    """Frames from the trajectory module: a machine exactly on the spiral of trajectory one,
    lagging
    by m samples, has a true distance ~ 0; the curvature term removes most of the estimate."""
    traj = paper_trajectory("one")
    tangent, normal, curvature = traj.position_frame()
    path = traj.pose[:, :3]
    for n in (100, 250, 480):
        for m in (1, 3, 5):
            e1 = _norm(contour_error_estimate(path[n], path[n - m], tangent[n]))
            e2 = _norm(
                contour_error_estimate(
                    path[n], path[n - m], tangent[n], normal[n], curvature[n], True
                )
            )
            s = np.sum(_norm(np.diff(path[n - m : n + 1], axis=0)))
            assert e1 <= 1.1 * curvature[n] * s**2 / 2 + 1e-12
            assert e2 <= 0.2 * e1


# ------------------------------------------------------------------------------------------
# path_distance
# ------------------------------------------------------------------------------------------


def _segment_distance(p, a, b):
    """Distance from p to segment ab, scalar Python arithmetic."""
    ab = [b[i] - a[i] for i in range(3)]
    ap = [p[i] - a[i] for i in range(3)]
    len2 = sum(x * x for x in ab)
    lam = 0.0 if len2 == 0.0 else max(0.0, min(1.0, sum(ap[i] * ab[i] for i in range(3)) / len2))
    return math.sqrt(sum((ap[i] - lam * ab[i]) ** 2 for i in range(3)))


def _brute_force(points, path):
    if len(path) == 1:
        return np.array([math.dist(p, path[0]) for p in points])
    return np.array(
        [
            min(_segment_distance(p, path[i], path[i + 1]) for i in range(len(path) - 1))
            for p in points
        ]
    )


point3 = st.tuples(_finite(-10, 10), _finite(-10, 10), _finite(-10, 10))
polylines = st.lists(point3, min_size=1, max_size=8).flatmap(
    # repeat some vertices: zero-length segments must work
    lambda pts: st.lists(st.sampled_from(pts), min_size=len(pts), max_size=len(pts) + 3).map(
        lambda extra: pts + extra if len(pts) > 1 else pts
    )
)


@PROPERTY
@given(polylines, st.lists(point3, min_size=1, max_size=6))
def test_path_distance_equals_brute_force(path, points):
    path_arr, points_arr = np.array(path), np.array(points)
    got = path_distance(points_arr, path_arr)
    assert got.shape == (len(points),)
    np.testing.assert_allclose(got, _brute_force(points, path), rtol=1e-9, atol=1e-9)


@PROPERTY
@given(polylines, st.lists(point3, min_size=1, max_size=4))
def test_path_distance_against_dense_sampling(path, points):
    """Independent of any projection formula: the minimum over 2001 samples per segment is >= the
    exact distance and exceeds it by at most half the sample spacing."""
    path_arr, points_arr = np.array(path), np.array(points)
    got = path_distance(points_arr, path_arr)
    if len(path) == 1:
        dense = path_arr
        spacing = 0.0
    else:
        lam = np.linspace(0.0, 1.0, 2001)[:, None, None]
        dense = (path_arr[:-1] + lam * np.diff(path_arr, axis=0)).reshape(-1, 3)
        spacing = float(np.max(_norm(np.diff(path_arr, axis=0)))) / 2000
    sampled = np.min(_norm(points_arr[:, None, :] - dense[None]), axis=1)
    assert np.all(got <= sampled + 1e-9)
    assert np.all(sampled <= got + spacing / 2 + 1e-9)


@PROPERTY
@given(
    polylines.filter(lambda p: len(p) > 1),
    st.lists(_finite(0.0, 1.0), min_size=1, max_size=6),
    st.integers(0, 1000),
)
def test_path_distance_is_zero_on_the_path(path, lams, pick):
    path_arr = np.array(path)
    seg = pick % (len(path) - 1)
    on = np.array([path_arr[seg] + lam * (path_arr[seg + 1] - path_arr[seg]) for lam in lams])
    assert np.all(path_distance(on, path_arr) <= 1e-12 * 20)
    np.testing.assert_array_equal(path_distance(path_arr, path_arr), 0.0)  # the vertices


def test_path_distance_shapes_and_refusals():
    path = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    single = path_distance([0.5, 0.5, 0.0], path)
    assert single.shape == () and float(single) == pytest.approx(0.5)
    grid = path_distance(np.zeros((2, 3, 3)) + [2.0, 0.0, 0.0], path)
    assert grid.shape == (2, 3)
    np.testing.assert_allclose(grid, 1.0)
    assert float(path_distance([3.0, 4.0, 0.0], path[:1])) == pytest.approx(5.0)
    with pytest.raises(ValueError, match=r"path must have shape \[M, 3\]"):
        path_distance([0.0, 0.0, 0.0], np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"path must have shape \[M, 3\]"):
        path_distance([0.0, 0.0, 0.0], np.zeros(3))


def test_sampled_circle_within_documented_chord_error():
    """Points of the true circle are within kappa h^2 / 8 of its polyline (h: arc spacing);
    the arc midpoints come close to it."""
    radius, n = 5.0, 40
    h = 2 * math.pi * radius / n
    theta = np.linspace(0.0, 2 * math.pi, n + 1)
    path = np.stack(
        [radius * np.cos(theta), radius * np.sin(theta), np.zeros_like(theta)], axis=-1
    )
    mids = (theta[:-1] + theta[1:]) / 2
    true_points = np.stack(
        [radius * np.cos(mids), radius * np.sin(mids), np.zeros_like(mids)], axis=-1
    )
    dist = path_distance(true_points, path)
    assert np.all(dist <= h**2 / (8 * radius) + 1e-12)
    assert np.all(dist >= 0.99 * h**2 / (8 * radius))


def test_path_distance_pitfall_machine_barely_moving_looks_accurate():
    """A machine that barely leaves the start of trajectory one's spiral stays near the start of
    the
    path, so its nearest distance to the path is small, while the estimate at the reference point
    (the paper's contour error) is large: the two measures must not be confused."""
    traj = paper_trajectory("one")
    tangent, _, _ = traj.position_frame()
    path = traj.pose[:, :3]
    actual = path[0] + 0.02 * (path - path[0])  # moves 2 % of the way
    eps = _norm(contour_error_estimate(path, actual, tangent))
    near = path_distance(actual, path)
    assert iae(near) < 0.2 and er_max(near) < 0.5
    assert iae(eps) > 10.0 and er_max(eps) > 25.0
    assert iae(eps) > 50 * iae(near)
    # Standing exactly at the start: distance zero everywhere, the estimate is not.
    still = path_distance(np.tile(path[0], (len(path), 1)), path)
    np.testing.assert_array_equal(still, 0.0)


# ------------------------------------------------------------------------------------------
# IAE and Er,max
# ------------------------------------------------------------------------------------------


def test_iae_and_er_max_on_hand_made_arrays():
    e = np.array([0.5, -1.5, 2.0, 0.0])
    assert iae(e) == pytest.approx(1.0)
    assert er_max(e) == pytest.approx(2.0)
    assert er_max(np.array([-3.0, 1.0])) == pytest.approx(3.0)  # |eps|, not the signed max
    assert iae([1.0, 2.0, 3.0]) == pytest.approx(2.0)
    rows = np.array([[1.0, -1.0, 1.0, -1.0], [0.0, 0.0, 0.0, 8.0]])
    np.testing.assert_allclose(iae(rows), [1.0, 2.0])
    np.testing.assert_allclose(er_max(rows), [1.0, 8.0])
    np.testing.assert_allclose(iae(rows, axis=0), [0.5, 0.5, 0.5, 4.5])
    np.testing.assert_allclose(er_max(rows, axis=0), [1.0, 1.0, 1.0, 8.0])


def test_iae_and_er_max_of_vector_estimates():
    eps = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, 0.0]])
    magnitude = _norm(eps)
    assert iae(magnitude) == pytest.approx(2.0)
    assert er_max(magnitude) == pytest.approx(5.0)
