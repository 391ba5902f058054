"""Tests of hybrid_mt_ga.allocation: online motion allocation (Chin & Chen 2007, Sec. 3.3, 4.3,
Eq. 8-14 and 24-26). No ROS needed; fixed seeds; no timing asserts."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from hybrid_mt_control.control_law import Gains
from hybrid_mt_control.kinematics import PlatformGeometry, check_pose, inverse_kinematics
from hybrid_mt_control.trajectories import paper_trajectory
from hybrid_mt_ga import allocation
from hybrid_mt_ga.allocation import (
    PAPER_GA_OPTIONS,
    RECOMMENDED_GA_OPTIONS,
    XY_STEP_THRESHOLD_MM,
    AllocationResult,
    GAOptions,
    allocate,
    allocation_objective,
    base_step,
    exact_mu,
    ga_options_for_profile,
    ga_rng,
    make_allocator,
    platform_step,
)
from hybrid_mt_ga.closed_loop import simulate
from hybrid_mt_ga.engine import run_ga
from hybrid_mt_ga.genome import ALLOCATION_LAYOUT, ALLOCATION_SETTINGS

GEOMETRY = PlatformGeometry()
HOME = GEOMETRY.home_pose()
PROPERTY = settings(database=None, deadline=None, max_examples=150, derandomize=True)

# Trajectory-three-sized step (per 20 ms period: up to ~0.2 mm in x-y, 0.02 mm in z,
# ~0.0035 rad in alpha/beta) and a pose off-centre and tilted.
STEP = np.array([0.2, -0.25, 0.02, 0.004, -0.003, 0.001])
POSE = HOME + np.array([3.0, -2.0, 5.0, 0.02, -0.03, 0.01])

GRID = np.linspace(0.0, 1.0, 201)
GRID_MU = np.stack(np.meshgrid(GRID, GRID, indexing="ij"), axis=-1).reshape(-1, 2)


def independent_objective(delta, pose, mu):
    """Eq. 14 straight from the definition: platform step of Eq. 9, two IK calls (Eq. 1-4)."""
    mu = np.atleast_2d(mu)
    out = []
    for m in mu:
        step = np.array(delta, dtype=float)
        step[0] *= 1.0 - m[0]
        step[1] *= 1.0 - m[1]
        dl = inverse_kinematics(pose + step, GEOMETRY) - inverse_kinematics(pose, GEOMETRY)
        out.append(float(np.sum(dl**2)))
    return np.array(out)


def random_reachable_poses(rng, n):
    """Poses in the stroke and well conditioned (kinematics.check_pose), by rejection."""
    spread = np.array([15.0, 15.0, 12.0, math.radians(6), math.radians(6), math.radians(6)])
    poses = []
    while len(poses) < n:
        pose = HOME + rng.uniform(-1.0, 1.0, 6) * spread
        try:
            check_pose(pose, GEOMETRY)
        except ValueError:
            continue
        poses.append(pose)
    return np.array(poses)


def random_steps(rng, n, xy_mm, z_mm, angle_rad):
    scale = np.array([xy_mm, xy_mm, z_mm, angle_rad, angle_rad, angle_rad])
    return rng.uniform(-1.0, 1.0, (n, 6)) * scale


def grid_min(delta, pose):
    return float(allocation_objective(delta, pose, GRID_MU, GEOMETRY).min())


def on_lattice(mu):
    code = np.asarray(mu) * 1023.0
    return np.all(np.abs(code - np.rint(code)) < 1e-9)


# ------------------------------------------------------------------------------------------
# Eq. 9-10 and the objective (Eq. 14)
# ------------------------------------------------------------------------------------------

finite = lambda lo, hi: st.floats(lo, hi, allow_nan=False, allow_infinity=False)  # noqa: E731
poses = st.tuples(
    finite(-10, 10),
    finite(-10, 10),
    finite(-8, 8),
    finite(-0.08, 0.08),
    finite(-0.08, 0.08),
    finite(-0.08, 0.08),
).map(lambda v: HOME + np.array(v))
steps = st.tuples(
    finite(-3, 3),
    finite(-3, 3),
    finite(-1, 1),
    finite(-0.02, 0.02),
    finite(-0.02, 0.02),
    finite(-0.02, 0.02),
).map(np.array)
mus = st.lists(st.tuples(finite(0, 1), finite(0, 1)), min_size=1, max_size=6).map(np.array)


@PROPERTY
@given(delta=steps, pose=poses, mu=mus)
def test_objective_is_sum_of_squared_ik_differences(delta, pose, mu):
    expected = independent_objective(delta, pose, mu)
    got = allocation_objective(delta, pose, mu, GEOMETRY)
    assert got.shape == (len(mu),)
    # the reference subtracts two ~280 mm lengths: its own round-off is ~1e-13 mm per leg
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)


def test_objective_batches_and_shapes():
    rng = np.random.default_rng(1)
    deltas = random_steps(rng, 4, 0.3, 0.05, 0.005)
    pose_batch = random_reachable_poses(rng, 4)
    mu = rng.random((4, 5, 2))
    batched = allocation_objective(deltas, pose_batch, mu, GEOMETRY)
    assert batched.shape == (4, 5)
    for k in range(4):
        np.testing.assert_allclose(
            batched[k],
            independent_objective(deltas[k], pose_batch[k], mu[k]),
            rtol=1e-9,
            atol=1e-12,
        )
        # a single mu [2] gives one value per request
        assert allocation_objective(deltas[k], pose_batch[k], mu[k, 0]).shape == ()
    # shared candidates [K, 2] broadcast against a request batch [N]
    shared = allocation_objective(deltas, pose_batch, mu[0], GEOMETRY)
    assert shared.shape == (4, 5)
    np.testing.assert_allclose(shared[2], allocation_objective(deltas[2], pose_batch[2], mu[0]))


def test_objective_keeps_precision_for_tiny_steps():
    # Dl is computed without subtracting two ~280 mm lengths: a 1 nm step still has f ~ 1e-18
    # with full relative precision (linear scaling: f(s delta) ~ s^2 f(delta) for small s).
    f1 = allocation_objective(STEP * 1e-6, POSE, np.array([0.3, 0.6]))
    f2 = allocation_objective(STEP * 1e-7, POSE, np.array([0.3, 0.6]))
    assert f1 > 0.0
    assert f1 / f2 == pytest.approx(100.0, rel=1e-5)


def test_platform_and_base_steps_add_up_to_the_step():
    mu = np.array([0.3, 0.8])
    ps, xy = platform_step(STEP, mu), base_step(STEP, mu)
    np.testing.assert_allclose(ps[2:], STEP[2:])
    np.testing.assert_allclose(ps[:2] + xy, STEP[:2], rtol=1e-15)  # Eq. 13
    np.testing.assert_allclose(xy, mu * STEP[:2])


def test_objective_kernel_against_hand_computed_values():
    # Centred, level platform: every leg has the same horizontal offset h and height z, so a
    # pure dz changes each of the six legs by sqrt(h^2 + (z + dz)^2) - sqrt(h^2 + z^2).
    legs = inverse_kinematics(HOME, GEOMETRY)
    z = HOME[2]
    h2 = legs[0] ** 2 - z**2
    dz = 0.7
    by_hand = 6.0 * (math.sqrt(h2 + (z + dz) ** 2) - math.sqrt(h2 + z**2)) ** 2
    delta = np.array([0.3, -0.2, dz, 0.0, 0.0, 0.0])
    assert allocation_objective(delta, HOME, [1.0, 1.0], GEOMETRY) == pytest.approx(
        by_hand, rel=1e-13
    )
    # ... and with the platform taking all of a 2 mm x step (mu_x = 0), leg i moves from length
    # L to |(h_i,x + 2, h_i,y, z)|, h_i the horizontal leg vector at home
    e, b = GEOMETRY.platform_joints, GEOMETRY.base_joints
    hx, hy = e[:, 0] - b[:, 0], e[:, 1] - b[:, 1]
    moved = np.sqrt((hx + 2.0) ** 2 + hy**2 + z**2) - np.sqrt(hx**2 + hy**2 + z**2)
    got = allocation_objective([2.0, 0.5, 0.0, 0.0, 0.0, 0.0], HOME, [0.0, 1.0], GEOMETRY)
    assert got == pytest.approx(float(np.sum(moved**2)), rel=1e-12)
    assert allocation_objective(delta * 0.0, POSE, [0.4, 0.2], GEOMETRY) == 0.0


def test_objective_derivatives_are_the_finite_differences():
    from hybrid_mt_ga.objective import PARAMS_SIZE, leg_coefficients, objective_at

    params = np.empty(PARAMS_SIZE)
    leg_coefficients(STEP, POSE, GEOMETRY.base_joints, GEOMETRY.platform_joints, params)
    none, d = np.empty(0), np.empty(5)
    u, w, h = 0.05, -0.08, 1e-4
    f = objective_at(params, u, w, d)
    assert f == objective_at(params, u, w, none)

    def fd(du, dw):
        return objective_at(params, u + du, w + dw, none)

    grad = [(fd(h, 0) - fd(-h, 0)) / (2 * h), (fd(0, h) - fd(0, -h)) / (2 * h)]
    hess = [
        (fd(h, 0) - 2 * f + fd(-h, 0)) / h**2,
        (fd(h, h) - fd(h, -h) - fd(-h, h) + fd(-h, -h)) / (4 * h * h),
        (fd(0, h) - 2 * f + fd(0, -h)) / h**2,
    ]
    np.testing.assert_allclose(d[:2], grad, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(d[2:], hess, rtol=1e-4, atol=1e-9)


# ------------------------------------------------------------------------------------------
# The exact minimiser
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("size", ["trajectory_three", "large"])
def test_exact_is_never_worse_than_a_dense_grid(size):
    rng = np.random.default_rng(10 if size == "large" else 11)
    if size == "large":
        n, scale = 100, (5.0, 2.0, 0.05)
    else:
        n, scale = 200, (0.3, 0.05, 0.005)
    pose_batch = random_reachable_poses(rng, n)
    deltas = random_steps(rng, n, *scale)
    off_one = 0
    for delta, pose in zip(deltas, pose_batch):
        result = allocate("exact", delta, pose, GEOMETRY)
        assert 0.0 <= result.mu_x <= 1.0 and 0.0 <= result.mu_y <= 1.0
        f_exact = float(allocation_objective(delta, pose, result.mu, GEOMETRY))
        best_grid = grid_min(delta, pose)
        assert f_exact <= best_grid * (1.0 + 1e-12), (delta, pose, result)
        # the reported objectives are f(mu) and f(1, 1)
        assert result.objective_mm2 == pytest.approx(f_exact, rel=1e-12)
        assert result.objective_without_allocation_mm2 == pytest.approx(
            float(allocation_objective(delta, pose, np.ones(2))), rel=1e-12
        )
        assert result.objective_mm2 <= result.objective_without_allocation_mm2
        off_one += bool(np.any(result.mu < 1.0 - 1e-9))
    assert off_one > n // 4  # the test is not trivial: many optima are away from (1, 1)


def test_exact_handles_steps_on_one_axis_only():
    for delta in (
        np.array([0.0, 0.25, 0.02, 0.004, -0.003, 0.0]),
        np.array([0.3, 0.0, -0.01, -0.002, 0.004, 0.001]),
    ):
        result = allocate("exact", delta, POSE, GEOMETRY)
        frozen = 0 if delta[0] == 0.0 else 1
        assert result.mu[frozen] == 1.0
        assert "no step on that axis" in result.message
        assert result.objective_mm2 <= grid_min(delta, POSE) * (1.0 + 1e-12)


@PROPERTY
@given(dx=finite(-10, 10), dy=finite(-10, 10), dz=finite(-5, 5), z=finite(-10, 10))
@example(dx=0.5, dy=1e-9, dz=3.0, z=0.5)  # dy invisible in f: a round-off tie, resolved to 1
@example(dx=0.0, dy=1e-9, dz=3.0, z=0.5)
def test_exact_is_one_one_for_translation_of_centred_level_platform(dx, dy, dz, z):
    # Why (1, 1): at a centred level pose every leg has the same length L and the same vertical
    # component, so the platform's own step (0, 0, dz) changes every leg by the same g. The
    # gradient of f with respect to a horizontal platform shift s at s = 0 is
    # 2 g sum_i u_i,xy = (2 g / L) sum_i (E_i - B_i)_xy = 0, because the joint sets are 3-fold
    # symmetric (sum of E_i = sum of B_i = 0): the cross terms between the x-y part and the z
    # part vanish exactly. The Hessian is positive definite (the x-y block of sum u_i u_i^T is
    # isotropic, 3 (h/L)^2 I), so s = 0, i.e. mu = (1, 1), is the minimum: the base takes all
    # x-y motion. Trajectory one (no rotation) therefore gains nothing from allocation while the
    # platform stays centred and level.
    pose = HOME + np.array([0.0, 0.0, z, 0.0, 0.0, 0.0])
    delta = np.array([dx, dy, dz, 0.0, 0.0, 0.0])
    result = allocate("exact", delta, pose, GEOMETRY)
    if abs(dx) > XY_STEP_THRESHOLD_MM or abs(dy) > XY_STEP_THRESHOLD_MM:
        assert result.relevant
    np.testing.assert_allclose(result.mu, [1.0, 1.0], atol=1e-9)
    assert result.objective_mm2 <= result.objective_without_allocation_mm2 * (1 + 1e-12) + 1e-300


def test_rotation_moves_the_optimum_away_from_one_one():
    # In contrast, a tilt couples with the platform's own x-y motion: at the home pose the leg
    # motion of a tilt d_alpha is best offset by a platform y shift of about -26.7 mm/rad *
    # d_alpha (J_y.J_alpha / J_y.J_y). mu in [0, 1] only lets the platform move along the step,
    # so the optimum leaves (1, 1) only when dy has that sign.
    helped = allocate("exact", np.array([0.2, -0.2, 0.0, 0.005, 0.0, 0.0]), HOME, GEOMETRY)
    assert helped.mu_y == pytest.approx(1.0 - 26.67 * 0.005 / 0.2, abs=0.01)
    assert helped.objective_mm2 < helped.objective_without_allocation_mm2
    blocked = allocate("exact", np.array([0.2, 0.2, 0.0, 0.005, 0.0, 0.0]), HOME, GEOMETRY)
    assert blocked.mu_y == 1.0


def test_exact_batch_equals_single_requests():
    rng = np.random.default_rng(3)
    pose_batch = random_reachable_poses(rng, 12)
    deltas = random_steps(rng, 12, 0.3, 0.05, 0.005)
    deltas[3, :2] = 0.0  # an irrelevant member gives (1, 1)
    mu = exact_mu(deltas, pose_batch, GEOMETRY)
    assert mu.shape == (12, 2)
    for k in range(12):
        np.testing.assert_array_equal(mu[k], allocate("exact", deltas[k], pose_batch[k]).mu)
    np.testing.assert_array_equal(mu[3], [1.0, 1.0])
    assert exact_mu(deltas[0], pose_batch[0]).shape == (2,)


# ------------------------------------------------------------------------------------------
# The GA (Table 8, engine.run_ga)
# ------------------------------------------------------------------------------------------


def test_allocation_ga_settings_are_table_8():
    s = ALLOCATION_SETTINGS
    assert (s.population, s.generations, s.pc, s.pm, s.elitism) == (20, 10, 0.85, 0.006, 0)
    assert s.scaling_c is not None  # linear scaling on
    assert ALLOCATION_LAYOUT.names == ("mu_x", "mu_y") and ALLOCATION_LAYOUT.bits == (10, 10)
    np.testing.assert_array_equal(ALLOCATION_LAYOUT.lower, [0.0, 0.0])
    np.testing.assert_array_equal(ALLOCATION_LAYOUT.upper, [1.0, 1.0])


def test_ga_results_on_lattice_in_box_and_not_better_than_exact():
    rng = np.random.default_rng(4)
    pose_batch = random_reachable_poses(rng, 40)
    deltas = random_steps(rng, 40, 0.3, 0.05, 0.005)
    for k, (delta, pose) in enumerate(zip(deltas, pose_batch)):
        ga = allocate("ga", delta, pose, GEOMETRY, seed=5, step_index=k)
        ex = allocate("exact", delta, pose, GEOMETRY)
        assert 0.0 <= ga.mu_x <= 1.0 and 0.0 <= ga.mu_y <= 1.0
        assert on_lattice(ga.mu)
        assert ga.evaluations == ALLOCATION_SETTINGS.population * ALLOCATION_SETTINGS.generations
        assert ga.objective_mm2 >= ex.objective_mm2 * (1.0 - 1e-12)
        assert ga.objective_mm2 == pytest.approx(
            float(allocation_objective(delta, pose, ga.mu)), rel=1e-12
        )


def test_ga_is_the_engine_run_with_the_step_stream():
    """The allocation runs engine's loop: the same mu, cost and generation of the best as
    run_ga on the plainly computed objective with the request's stream ga_rng(seed, step_index)."""
    rng = np.random.default_rng(11)
    poses = random_reachable_poses(rng, 60)
    steps = random_steps(rng, 60, 0.3, 0.05, 0.005)
    for k, (delta, pose) in enumerate(zip(steps, poses)):
        result = allocate("ga", delta, pose, GEOMETRY, seed=7, step_index=k)
        direct = run_ga(
            lambda mu: allocation_objective(delta, pose, mu, GEOMETRY),
            ALLOCATION_LAYOUT,
            ALLOCATION_SETTINGS,
            rng=ga_rng(7, k),
        )
        assert (result.mu_x, result.mu_y) == tuple(direct.best_values), k
        assert result.objective_mm2 == direct.best_cost, k
        assert result.evaluations == direct.evaluations
        assert f"first seen in generation {direct.best_generation}" in result.message
    assert ga_rng(7, 42).bit_generator.state == np.random.default_rng([7, 42]).bit_generator.state


def test_other_ga_settings_run_the_same_loop(monkeypatch):
    elitist = dataclasses.replace(ALLOCATION_SETTINGS, elitism=2, target_cost=1e-9)
    result = allocate("ga", STEP, POSE, GEOMETRY, seed=7, step_index=42, ga_settings=elitist)
    direct = run_ga(
        lambda mu: allocation_objective(STEP, POSE, mu, GEOMETRY),
        ALLOCATION_LAYOUT,
        elitist,
        rng=ga_rng(7, 42),
    )
    assert (result.mu_x, result.mu_y, result.objective_mm2) == (
        *direct.best_values,
        direct.best_cost,
    )
    assert result.evaluations == direct.evaluations
    # a fitness transform given as a Python callable is evaluated through run_ga
    calls = []

    def spy(cost_fn, layout, settings_, rng=None, callback=None):
        calls.append(settings_)
        return run_ga(cost_fn, layout, settings_, rng=rng, callback=callback)

    monkeypatch.setattr(allocation, "run_ga", spy)
    custom = dataclasses.replace(ALLOCATION_SETTINGS, fitness=lambda c: 1.0 / (1e-12 + c))
    result = allocate("ga", STEP, POSE, GEOMETRY, seed=7, step_index=42, ga_settings=custom)
    assert calls == [custom] and 0.0 <= result.mu_x <= 1.0
    plain = allocate("ga", STEP, POSE, GEOMETRY, seed=7, step_index=42)
    assert len(calls) == 1 and (plain.mu_x, plain.mu_y) == (result.mu_x, result.mu_y)


def test_ga_repeats_bit_identically_in_any_order_and_differs_across_steps():
    forward = [allocate("ga", STEP, POSE, GEOMETRY, seed=3, step_index=k) for k in range(8)]
    backward = [
        allocate("ga", STEP, POSE, GEOMETRY, seed=3, step_index=k) for k in reversed(range(8))
    ]
    for a, b in zip(forward, reversed(backward)):
        assert (a.mu_x, a.mu_y, a.objective_mm2) == (b.mu_x, b.mu_y, b.objective_mm2)
    assert len({(r.mu_x, r.mu_y) for r in forward}) > 1  # step index changes the stream
    other_seed = [allocate("ga", STEP, POSE, GEOMETRY, seed=4, step_index=k) for k in range(8)]
    assert [(r.mu_x, r.mu_y) for r in other_seed] != [(r.mu_x, r.mu_y) for r in forward]


def test_ga_reports_mu_one_on_an_axis_without_step():
    delta = np.array([0.0, 0.25, 0.02, 0.004, -0.003, 0.0])
    result = allocate("ga", delta, POSE, GEOMETRY, seed=1, step_index=9)
    assert result.relevant and result.mu_x == 1.0 and on_lattice(result.mu)


# ------------------------------------------------------------------------------------------
# Irrelevant steps, fixed strategy, validation
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("strategy", ["ga", "exact"])
@pytest.mark.parametrize("xy", [(0.0, 0.0), (1e-13, -1e-13)])
def test_irrelevant_step_returns_at_once(monkeypatch, strategy, xy):
    def must_not_run(*args, **kwargs):
        raise AssertionError("run_ga must not be called for an irrelevant step")

    monkeypatch.setattr(allocation, "run_ga", must_not_run)
    monkeypatch.setattr(allocation.engine, "evolve_compiled", must_not_run)
    delta = np.array([xy[0], xy[1], 0.0, 0.002, -0.001, 0.0])  # trajectory two: orientation only
    result = allocate(strategy, delta, POSE, GEOMETRY, seed=1, step_index=3)
    assert isinstance(result, AllocationResult)
    assert (result.mu_x, result.mu_y) == (1.0, 1.0)
    assert not result.relevant and result.evaluations == 0
    assert "irrelevant" in result.message
    assert result.objective_mm2 == result.objective_without_allocation_mm2
    assert result.objective_mm2 == pytest.approx(
        float(allocation_objective(delta, POSE, np.ones(2))), rel=1e-12
    )
    mu = make_allocator(strategy, GEOMETRY, seed=1)(3, delta, np.stack([POSE, HOME]))
    np.testing.assert_array_equal(mu, np.ones((2, 2)))


def test_trajectory_two_is_irrelevant_at_every_step():
    traj = paper_trajectory("two")
    platform = traj.pose.copy()
    for n in range(0, traj.n_samples, 25):
        assert not allocate("exact", traj.increments[n], platform[n], GEOMETRY).relevant


def test_fixed_strategy_returns_its_constant():
    result = allocate("fixed", STEP, POSE, GEOMETRY)
    assert (result.mu_x, result.mu_y) == (1.0, 1.0)
    assert result.objective_mm2 == result.objective_without_allocation_mm2
    half = allocate("fixed", STEP, POSE, GEOMETRY, fixed_mu=(0.5, 0.25))
    assert (half.mu_x, half.mu_y, half.evaluations) == (0.5, 0.25, 0)
    assert half.objective_mm2 == pytest.approx(
        float(allocation_objective(STEP, POSE, [0.5, 0.25])), rel=1e-12
    )
    still = allocate("fixed", np.array([0, 0, 0.02, 0.001, 0, 0]), POSE, fixed_mu=(0.5, 0.25))
    assert (still.mu_x, still.mu_y, still.relevant) == (0.5, 0.25, False)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(delta=[0.1, np.nan, 0, 0, 0, 0]), "delta"),
        (dict(delta=[0.1, 0.2, 0.0]), "delta"),
        (dict(delta="abc"), "delta"),
        (dict(platform_pose=[0, 0, np.inf, 0, 0, 0]), "platform_pose"),
        (dict(platform_pose=np.zeros((2, 6))), "platform_pose"),
        (dict(strategy="random"), "strategy"),
        (dict(strategy="fixed", fixed_mu=(1.5, 0.0)), "fixed_mu"),
        (dict(strategy="fixed", fixed_mu=(np.nan, 0.0)), "fixed_mu"),
        (dict(seed=-1), "seed"),
        (dict(step_index=1.5), "step_index"),
        (dict(step_index=True), "step_index"),
        (dict(geometry="default"), "geometry"),
    ],
)
def test_invalid_requests_raise_value_error_naming_the_field(kwargs, field):
    args = dict(strategy="ga", delta=STEP, platform_pose=POSE, geometry=GEOMETRY)
    args.update(kwargs)
    with pytest.raises(ValueError, match=field):
        allocate(
            args.pop("strategy"),
            args.pop("delta"),
            args.pop("platform_pose"),
            args.pop("geometry"),
            **args,
        )


def test_invalid_inputs_of_the_other_entry_points():
    with pytest.raises(ValueError, match="mu"):
        allocation_objective(STEP, POSE, [np.nan, 0.5])
    with pytest.raises(ValueError, match="platform_pose"):
        allocation_objective(STEP, POSE[:5], [0.5, 0.5])
    with pytest.raises(ValueError, match="delta"):
        exact_mu([np.inf] * 6, POSE)
    with pytest.raises(ValueError, match="strategy"):
        make_allocator("best")
    with pytest.raises(ValueError, match="fixed_mu"):
        make_allocator("fixed", fixed_mu=(0.5,))
    allocator = make_allocator("exact")
    with pytest.raises(ValueError, match="platform_pose"):
        allocator(0, STEP, POSE)  # [6], not [P, 6]
    with pytest.raises(ValueError, match="increment"):
        allocator(0, STEP[:3], POSE[None])
    with pytest.raises(ValueError, match="step_index"):
        allocator(-2, STEP, POSE[None])


# ------------------------------------------------------------------------------------------
# make_allocator in the closed loop
# ------------------------------------------------------------------------------------------

#: Stable gains in this model (kc, ke, kv on x, y, z; alpha, beta; gamma unused), and a second,
#: slightly different member, so the population axis P = 2 is exercised.
GAINS = Gains(
    kc=np.array([[1.0, 1.0, 1.0, 1.0, 1.0, 0.0]] * 2),
    ke=np.array([[20.0, 20.0, 20.0, 20.0, 20.0, 0.0]] * 2),
    kv=np.array(
        [[250.0, 250.0, 250.0, 180.0, 180.0, 0.0], [240.0, 240.0, 240.0, 170.0, 170.0, 0.0]]
    ),
)


@pytest.fixture(scope="module")
def short_three():
    return paper_trajectory("three", duration_s=1.0)


@pytest.mark.parametrize("strategy", ["fixed", "exact", "ga"])
def test_make_allocator_in_closed_loop(short_three, strategy):
    inner = make_allocator(strategy, GEOMETRY, seed=11)
    returned = {}

    def recording(step_index, increment, platform_pose):
        mu = inner(step_index, increment, platform_pose)
        returned[step_index] = (np.array(mu), np.array(increment), np.array(platform_pose))
        return mu

    result = simulate(short_three, GAINS, allocator=recording)
    assert np.all(result.diverged_at == -1), result.reason
    assert sorted(returned) == list(range(short_three.n_samples))
    for n, (mu, increment, platform_pose) in returned.items():
        assert mu.shape == (2, 2)
        np.testing.assert_array_equal(result.mu[:, n], mu)  # the history is what we returned
        # each member got what a single allocate() call (e.g. a ROS node) returns, for its own
        # command's step (machine.yaml: allocation_input command)
        assert increment.shape == (2, 6)
        for k in range(2):
            single = allocate(
                strategy, increment[k], platform_pose[k], GEOMETRY, seed=11, step_index=n
            )
            np.testing.assert_array_equal(mu[k], single.mu)
    if strategy == "fixed":
        np.testing.assert_array_equal(result.mu, 1.0)
    else:
        assert np.any(result.mu < 1.0)  # trajectory three moves the optimum off (1, 1)
    if strategy == "ga":
        assert on_lattice(result.mu)


# ------------------------------------------------------------------------------------------
# allocation_bench (smoke: the figures are produced and consistent; no timing asserts)
# ------------------------------------------------------------------------------------------


def test_bench_requests_are_trajectory_three_at_the_reference_following_pose():
    from hybrid_mt_ga.allocation_bench import trajectory_three_requests

    traj = paper_trajectory("three")
    index, deltas, pose_batch = trajectory_three_requests(GEOMETRY)
    assert len(index) == traj.n_samples - 1  # the last sample has no increment
    np.testing.assert_array_equal(deltas, traj.increments[index])
    np.testing.assert_array_equal(pose_batch[:, :2], 0.0)
    np.testing.assert_array_equal(pose_batch[:, 2:], traj.pose[index, 2:])


def test_bench_per_call_figures_and_quality():
    from hybrid_mt_ga import allocation_bench as bench

    for fig in (bench.exact_per_call(20), bench.ga_per_call(5)):
        assert 0.0 < fig["median_s"] <= fig["p99_s"] <= fig["max_s"]
    ratio = bench.objective_ratio_trajectory_three(seed=0)
    assert ratio["n_steps"] == 500
    assert (
        1.0 - 1e-12
        <= ratio["ga_over_exact_median"]
        <= ratio["ga_over_exact_p95"]
        <= ratio["ga_over_exact_worst"]
    )
    assert ratio["exact_over_without_min"] <= 1.0
    drift = bench.platform_drift_trajectory_three("exact")
    assert (
        drift["stroke_mm"][0]
        <= drift["leg_range_mm"][0]
        <= drift["leg_range_mm"][1]
        <= drift["stroke_mm"][1]
    )


def test_pygad_configuration_searches_the_same_lattice():
    pytest.importorskip("pygad")
    from hybrid_mt_ga.allocation_bench import pygad_allocation

    out = pygad_allocation(STEP, POSE, GEOMETRY, seed=2, step_index=5)
    assert out["evaluations"] == ALLOCATION_SETTINGS.population * ALLOCATION_SETTINGS.generations
    assert on_lattice(out["mu"]) and np.all((0.0 <= out["mu"]) & (out["mu"] <= 1.0))
    assert out["objective_mm2"] == pytest.approx(
        float(allocation_objective(STEP, POSE, out["mu"])), rel=1e-12
    )
    assert out["objective_mm2"] >= allocate("exact", STEP, POSE, GEOMETRY).objective_mm2 * (
        1 - 1e-12
    )
    again = pygad_allocation(STEP, POSE, GEOMETRY, seed=2, step_index=5)
    np.testing.assert_array_equal(again["mu"], out["mu"])


# --------------------------------------------------------------------------------------------
# The GA's departures from the paper (GAOptions)
# --------------------------------------------------------------------------------------------

#: A pure x-y step at home: any platform share moves legs, so f is least at mu = (1, 1).
PURE_XY = np.array([0.2, -0.25, 0.0, 0.0, 0.0, 0.0])


def test_the_paper_ga_cannot_return_without_allocation_and_the_warm_start_can():
    home = PlatformGeometry().home_pose()
    paper = [allocate("ga", PURE_XY, home, seed=1, step_index=n).mu for n in range(20)]
    warm = [
        allocate("ga", PURE_XY, home, seed=1, step_index=n, ga_options=GAOptions(True)).mu
        for n in range(20)
    ]
    assert not any(np.array_equal(mu, [1.0, 1.0]) for mu in paper)
    assert all(np.array_equal(mu, [1.0, 1.0]) for mu in warm)


@pytest.mark.parametrize("step_index", range(10))
def test_a_warm_started_answer_is_never_worse_than_the_previous_mu_or_one(step_index):
    previous = (0.3, 0.8)
    result = allocate(
        "ga",
        STEP,
        POSE,
        seed=2,
        step_index=step_index,
        ga_options=GAOptions(True),
        previous_mu=previous,
    )
    lattice_previous = ALLOCATION_LAYOUT.decode(ALLOCATION_LAYOUT.encode(np.array(previous)))
    f_previous = allocation_objective(STEP, POSE, lattice_previous)
    assert result.objective_mm2 <= min(f_previous, result.objective_without_allocation_mm2)
    assert "warm start" in result.message


def test_a_heavy_change_penalty_keeps_the_previous_mu():
    previous = (0.5, 0.25)
    options = GAOptions(warm_start=True, change_weight=1e6)
    result = allocate(
        "ga", STEP, POSE, seed=3, step_index=4, ga_options=options, previous_mu=previous
    )
    np.testing.assert_allclose(result.mu, previous, atol=1.0 / 1023)
    assert "mu-change penalty w = 1e+06" in result.message
    free = allocate("ga", STEP, POSE, seed=3, step_index=4, ga_options=GAOptions(True))
    assert np.abs(free.mu - previous).max() > 0.05  # without it, the GA goes elsewhere


def test_the_default_options_are_the_paper_ga_bit_for_bit():
    for n in range(5):
        a = allocate("ga", STEP, POSE, seed=4, step_index=n)
        b = allocate("ga", STEP, POSE, seed=4, step_index=n, ga_options=GAOptions(False, 0.0))
        assert a.mu.tolist() == b.mu.tolist() and a.objective_mm2 == b.objective_mm2


@pytest.mark.parametrize(
    "options, words",
    [
        (GAOptions("yes", 0.0), "warm_start must be true or false"),
        (GAOptions(False, -1.0), "change_weight must be a finite number >= 0"),
        (GAOptions(False, float("nan")), "change_weight"),
    ],
)
def test_bad_ga_options_are_refused(options, words):
    with pytest.raises(ValueError, match=words):
        allocate("ga", STEP, POSE, ga_options=options)
    with pytest.raises(ValueError, match=words):
        make_allocator("ga", ga_options=options)
    with pytest.raises(ValueError, match="previous_mu"):
        allocate("ga", STEP, POSE, previous_mu=(1.5, 1.0))


@pytest.mark.parametrize(
    "profile, warm_start, change_weight, expected",
    [
        ("recommended", False, 0.0, RECOMMENDED_GA_OPTIONS),
        ("paper", False, 0.0, PAPER_GA_OPTIONS),
        ("custom", False, 0.0, PAPER_GA_OPTIONS),
        ("custom", True, 30.0, GAOptions(True, 30.0)),
        ("custom", False, 1000.0, GAOptions(False, 1000.0)),
    ],
)
def test_a_profile_gives_its_ga_options(profile, warm_start, change_weight, expected):
    assert ga_options_for_profile(profile, warm_start, change_weight) == expected


def test_the_first_profile_is_the_recommended_one():
    assert allocation.PROFILES[0] == "recommended"
    assert ga_options_for_profile(allocation.PROFILES[0]) == RECOMMENDED_GA_OPTIONS


@pytest.mark.parametrize(
    "arguments, words",
    [
        (("best",), "profile = 'best': must be one of 'recommended', 'paper', 'custom'"),
        (("Paper",), "profile = 'Paper'"),
        (("recommended", True), "warm_start = true: used only with profile 'custom'"),
        (("paper", False, 30.0), "change_weight = 30.0: used only with profile 'custom', not"),
        (("custom", False, -1.0), "change_weight must be a finite number >= 0"),
        (("custom", "yes"), "warm_start must be true or false"),
    ],
)
def test_a_bad_profile_or_a_custom_option_with_another_profile_is_refused(arguments, words):
    with pytest.raises(ValueError) as refused:
        ga_options_for_profile(*arguments)
    assert words in str(refused.value) and "\n" not in str(refused.value)


def test_a_stateful_allocator_gives_each_member_what_allocate_gives_with_its_previous_mu():
    options = GAOptions(True, 30.0)
    allocator = make_allocator("ga", seed=5, ga_options=options)
    poses = np.stack([POSE, POSE + [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    steps = np.stack([STEP, -STEP])
    previous = [(1.0, 1.0), (1.0, 1.0)]
    for n in range(4):
        mu = allocator(n, steps, poses)
        for k in range(2):
            expected = allocate(
                "ga",
                steps[k],
                poses[k],
                seed=5,
                step_index=n,
                ga_options=options,
                previous_mu=previous[k],
            )
            assert mu[k].tolist() == expected.mu.tolist()
        previous = [tuple(m) for m in mu]


@given(mu=st.tuples(st.floats(0, 1), st.floats(0, 1)))
@PROPERTY
def test_the_warm_start_strings_are_the_layouts_encoding(mu):
    strings = allocation._warm_start_strings(mu)
    np.testing.assert_array_equal(strings, ALLOCATION_LAYOUT.encode(np.array([mu, (1.0, 1.0)])))
