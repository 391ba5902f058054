"""Online motion allocation between the XY base and the parallel platform (Chin & Chen 2007,
Sec. 3.3 and 4.3, Eq. 8-14 and 24-26), ROS-free.

The request
-----------
``delta`` [6] is the step to allocate, Dp = P_f(n+1) - P_f(n) (x, y, z mm; alpha, beta,
gamma rad; Eq. 8), ``platform_pose`` [6] the current actual platform pose P_PS (from forward
kinematics, mm and rad). For mu = (mu_x, mu_y) in [0, 1]^2

    platform step (Eq. 9/24)  Dp_PS(mu) = ((1 - mu_x) Dx, (1 - mu_y) Dy, Dz, Da, Db, Dg)
    base step     (Eq. 10/25) Dp_XY(mu) = (mu_x Dx, mu_y Dy)

and the objective (Eq. 14), in mm^2, with the exact inverse kinematics (Eq. 1-4, not linearised):

    f(mu) = sum_i (IK(P_PS + Dp_PS(mu))_i - IK(P_PS)_i)^2.

mu = (1, 1) is the paper's "without allocation" (Sec. 4.4): the base takes all x-y motion.

How f is evaluated
------------------
Only the x-y translation of the platform depends on mu; the rotation and z of the new pose do
not. With v_i the leg vector at P_PS (L_i = |v_i|), r_i the change of leg vector i caused by
(Dz, Da, Db, Dg) alone and s = (u, w, 0) = ((1 - mu_x) Dx, (1 - mu_y) Dy, 0):

    |v_i + r_i + s|^2 - L_i^2 = A_i + B_i u + C_i w + u^2 + w^2
    A_i = 2 v_i.r_i + |r_i|^2,  B_i = 2 (v_i + r_i)_x,  C_i = 2 (v_i + r_i)_y
    Dl_i = num_i / (sqrt(L_i^2 + num_i) + L_i),  num_i = A_i + B_i u + C_i w + u^2 + w^2.

This is an algebraic identity (the exact IK difference), written without the cancellation of
subtracting two ~280 mm lengths, so f keeps full relative precision even for tiny steps. The
per-request coefficients (A, B, C, L) are computed once (``prepare``); a candidate then costs a
handful of flops per leg.

Strategies (``allocate``)
-------------------------
* ``"ga"``: the paper's GA, Table 8 (engine.ALLOCATION_SETTINGS / ALLOCATION_LAYOUT: 2 x 10 bits
  in 0..1, population 20, 10 generations, roulette, uniform crossover Pc 0.85, bit-flip Pm 0.006,
  linear scaling, no elitism), run by ``engine.run_ga`` itself; the best individual ever seen is
  returned, a point of the 10-bit lattice (multiples of 1/1023). The random stream of a request
  is ``np.random.default_rng([seed, step_index])`` (``ga_rng``): the answer depends only on
  (seed, step_index, request), never on call order or on other requests.
* ``"exact"``: the true minimiser of f on the box. f is nearly quadratic in mu (to first order
  Dl = J Dp_PS). Newton's method with a box-constrained model step, started at mu = (1, 1): each
  step minimises the exact second-order model of f (whose Gauss-Newton part is the Jacobian
  model) over the whole box in closed form (interior stationary point, the four edges, the
  corners), with step halving if f did not decrease, until the step is below 1e-12; the best of
  all iterates and the four corners is returned. Pure-Python scalar arithmetic: a single request
  takes a few tens of microseconds.
* ``"fixed"``: a constant mu (default (1, 1)).

An axis whose step is negligible (|Dx| or |Dy| <= ``XY_STEP_THRESHOLD_MM``) cannot change f;
``ga`` and ``exact`` report mu = 1 on it (the base takes it, as without allocation). When both are
negligible (trajectory two, and the final sample of any trajectory) the allocation is irrelevant:
``ga`` and ``exact`` return mu = (1, 1) at once, ``relevant=False``, ``evaluations=0``, without
running a search. ``fixed`` always returns its constant (it is a constant allocation), with
``relevant`` reported truthfully.

Validation: a wrong shape or a non-finite value raises ``ValueError`` naming the field
(``delta``, ``platform_pose``, ``mu``, ``fixed_mu``, ``seed``, ``step_index``, ``strategy``).
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple, Optional

import numpy as np

from hybrid_mt_control.kinematics import PlatformGeometry, rotation_matrix
from hybrid_mt_ga.engine import ALLOCATION_LAYOUT, ALLOCATION_SETTINGS, GASettings, run_ga

__all__ = [
    "STRATEGIES",
    "XY_STEP_THRESHOLD_MM",
    "AllocationProblem",
    "AllocationResult",
    "allocate",
    "allocation_objective",
    "base_step",
    "exact_mu",
    "ga_rng",
    "make_allocator",
    "platform_step",
    "prepare",
]

STRATEGIES = ("ga", "exact", "fixed")

#: |Dx| or |Dy| at or below this (mm) counts as no step on that axis.
XY_STEP_THRESHOLD_MM = 1e-12

#: The exact solver stops when a Newton step moves (1 - mu) by less than this.
_STEP_TOL = 1e-12
_MAX_NEWTON = 12
_MAX_HALVINGS = 4


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------


def _as_array(name: str, value, trailing: int) -> np.ndarray:
    """float array [..., trailing], all finite, else ValueError naming ``name``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array [..., {trailing}]: {exc}") from None
    if arr.ndim == 0 or arr.shape[-1] != trailing:
        raise ValueError(f"{name} must have shape [..., {trailing}], got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _as_vector(name: str, value, size: int) -> np.ndarray:
    arr = _as_array(name, value, size)
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {arr.shape}")
    return arr


def _as_mu(name: str, value) -> tuple[float, float]:
    arr = _as_vector(name, value, 2)
    if not ((0.0 <= arr) & (arr <= 1.0)).all():
        raise ValueError(f"{name} must lie in [0, 1]^2, got {arr.tolist()}")
    return float(arr[0]), float(arr[1])


def _as_index(name: str, value) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
    if value < 0:
        raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
    return int(value)


def _check_strategy(strategy) -> str:
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
    return strategy


# --------------------------------------------------------------------------------------------
# Eq. 9-10 and the objective (Eq. 14)
# --------------------------------------------------------------------------------------------


def platform_step(delta, mu) -> np.ndarray:
    """Dp_PS [..., 6] = ((1 - mu_x) Dx, (1 - mu_y) Dy, Dz, Da, Db, Dg) (Eq. 9/24)."""
    delta = _as_array("delta", delta, 6)
    mu = _as_array("mu", mu, 2)
    shape = np.broadcast_shapes(delta.shape, mu.shape[:-1] + (6,))
    out = np.array(np.broadcast_to(delta, shape), dtype=float)
    out[..., :2] = (1.0 - mu) * delta[..., :2]
    return out


def base_step(delta, mu) -> np.ndarray:
    """Dp_XY [..., 2] = (mu_x Dx, mu_y Dy) (Eq. 10/25)."""
    delta = _as_array("delta", delta, 6)
    mu = _as_array("mu", mu, 2)
    return mu * delta[..., :2]


class AllocationProblem(NamedTuple):
    """Per-request coefficients of the objective (see module docstring), batch shape [...].

    dx, dy [...]: the x-y step (mm). lsq [..., 6]: L_i^2 at P_PS (mm^2); length [..., 6]: L_i
    (mm); a, b, c [..., 6]: A_i (mm^2), B_i, C_i (mm).
    """

    dx: np.ndarray
    dy: np.ndarray
    lsq: np.ndarray
    length: np.ndarray
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray


def _prepare(delta: np.ndarray, pose: np.ndarray, geometry: PlatformGeometry) -> AllocationProblem:
    """Unchecked core of ``prepare`` (float arrays [..., 6], broadcastable)."""
    shape = np.broadcast_shapes(delta.shape, pose.shape)
    delta = np.broadcast_to(delta, shape)
    pose = np.broadcast_to(pose, shape)
    angles = np.stack((pose[..., 3:], pose[..., 3:] + delta[..., 3:]), axis=-2)  # [..., 2, 3]
    rot = rotation_matrix(angles[..., 0], angles[..., 1], angles[..., 2])  # [..., 2, 3, 3]
    joints = geometry.platform_joints  # eE_i, z = 0 (Eq. 1)
    ex, ey = joints[:, 0, None], joints[:, 1, None]  # [6, 1]
    placed = ex * rot[..., None, :, 0] + ey * rot[..., None, :, 1]  # R eE_i, [..., 2, 6, 3]
    v = placed[..., 0, :, :] + pose[..., None, :3] - geometry.base_joints  # leg vectors at P_PS
    r = placed[..., 1, :, :] - placed[..., 0, :, :]  # rotation part of the change
    r[..., 2] += delta[..., None, 2]  # + Dz
    lsq = v[..., 0] ** 2 + v[..., 1] ** 2 + v[..., 2] ** 2
    a = 2.0 * (v[..., 0] * r[..., 0] + v[..., 1] * r[..., 1] + v[..., 2] * r[..., 2]) + (
        r[..., 0] ** 2 + r[..., 1] ** 2 + r[..., 2] ** 2)
    vr = v + r
    return AllocationProblem(np.array(delta[..., 0]), np.array(delta[..., 1]), lsq, np.sqrt(lsq),
                             a, 2.0 * vr[..., 0], 2.0 * vr[..., 1])


def prepare(delta, platform_pose, geometry: Optional[PlatformGeometry] = None) -> AllocationProblem:
    """Objective coefficients of request(s) ``delta``, ``platform_pose`` [..., 6] (broadcast)."""
    delta = _as_array("delta", delta, 6)
    pose = _as_array("platform_pose", platform_pose, 6)
    try:
        np.broadcast_shapes(delta.shape, pose.shape)
    except ValueError:
        raise ValueError(f"delta {delta.shape} and platform_pose {pose.shape} do not broadcast") from None
    return _prepare(delta, pose, geometry or PlatformGeometry())


def _problem_objective(problem: AllocationProblem, mu: np.ndarray) -> np.ndarray:
    """f [..., K] for candidates mu [..., K, 2] of problem(s) [...] (unchecked)."""
    u = (1.0 - mu[..., 0]) * problem.dx[..., None]  # [..., K]
    w = (1.0 - mu[..., 1]) * problem.dy[..., None]
    quad = (u * u + w * w)[..., None]
    num = problem.a[..., None, :] + problem.b[..., None, :] * u[..., None]
    num += problem.c[..., None, :] * w[..., None]
    num += quad
    dl = num / (np.sqrt(problem.lsq[..., None, :] + num) + problem.length[..., None, :])
    dl *= dl
    return dl.sum(axis=-1)


def allocation_objective(delta, platform_pose, mu,
                         geometry: Optional[PlatformGeometry] = None) -> np.ndarray:
    """f(mu) of Eq. 14 in mm^2 (exact IK), vectorised.

    ``delta``, ``platform_pose`` [..., 6] (broadcast against each other: the request batch);
    ``mu`` [..., K, 2] candidates per request (its leading axes broadcast against the request
    batch) -> [..., K]; or ``mu`` [2] -> [...]. mu is not restricted to [0, 1] here.
    """
    problem = prepare(delta, platform_pose, geometry)
    mu_arr = _as_array("mu", mu, 2)
    if mu_arr.ndim == 1:
        return _problem_objective(problem, mu_arr[None])[..., 0]
    return _problem_objective(problem, mu_arr)


# --------------------------------------------------------------------------------------------
# The exact minimiser (scalar, pure Python: a request is 6 legs and 2 unknowns)
# --------------------------------------------------------------------------------------------


def _box_qp(hxx: float, hxy: float, hyy: float, kx: float, ky: float,
            ux: float, uy: float) -> tuple[float, float]:
    """Global minimiser of m(t) = 1/2 t^T H t + k^T t over [0, ux] x [0, uy].

    Any quadratic (also indefinite or singular) attains its minimum over a box at the interior
    stationary point (if H is positive definite and it lies inside), or on an edge (1-D
    minimiser, clipped) or at a corner; all are enumerated and compared by m.
    """
    cands = []
    det = hxx * hyy - hxy * hxy
    if hxx > 0.0 and det > 0.0:
        tx = (hxy * ky - hyy * kx) / det
        ty = (hxy * kx - hxx * ky) / det
        if 0.0 <= tx <= ux and 0.0 <= ty <= uy:
            cands.append((tx, ty))
    for tx in (0.0, ux):  # edges t_x fixed: minimise 1/2 hyy ty^2 + (ky + hxy tx) ty
        lin = ky + hxy * tx
        if hyy > 0.0:
            ty = min(max(-lin / hyy, 0.0), uy)
            cands.append((tx, ty))
        else:
            cands.append((tx, 0.0))
            cands.append((tx, uy))
    for ty in (0.0, uy):  # edges t_y fixed
        lin = kx + hxy * ty
        if hxx > 0.0:
            tx = min(max(-lin / hxx, 0.0), ux)
            cands.append((tx, ty))
        else:
            cands.append((0.0, ty))
            cands.append((ux, ty))
    best, best_m = cands[0], math.inf
    for tx, ty in cands:
        m = 0.5 * (hxx * tx * tx + 2.0 * hxy * tx * ty + hyy * ty * ty) + kx * tx + ky * ty
        if m < best_m:
            best, best_m = (tx, ty), m
    return best


def _solve_scalar(dx: float, dy: float, lsq, length, a, b, c,
                  ux: float, uy: float) -> tuple[float, float, float, float, int]:
    """Minimise f over t = 1 - mu in [0, ux] x [0, uy] (ux, uy in {0, 1}).

    Returns (t_x, t_y, f(t), f(0, 0), evaluations). In t: num_i = a_i + bx_i t_x + cy_i t_y +
    qx t_x^2 + qy t_y^2 with bx = b dx, cy = c dy, qx = dx^2, qy = dy^2.
    """
    qx, qy = dx * dx, dy * dy
    legs = [(lsq[i], length[i], a[i], b[i] * dx, c[i] * dy) for i in range(6)]
    sqrt = math.sqrt

    def value(tx: float, ty: float) -> float:
        f = 0.0
        base = qx * tx * tx + qy * ty * ty
        for l2, l0, ai, bi, ci in legs:
            n = ai + bi * tx + ci * ty + base
            g = n / (sqrt(l2 + n) + l0)
            f += g * g
        return f

    def model(tx: float, ty: float):
        """f, gradient and Hessian of f at t (exact, analytic)."""
        f = gx = gy = hxx = hxy = hyy = 0.0
        base = qx * tx * tx + qy * ty * ty
        for l2, l0, ai, bi, ci in legs:
            n = ai + bi * tx + ci * ty + base
            ln = sqrt(l2 + n)
            g = n / (ln + l0)
            inv = 1.0 / ln
            p = 0.5 * (bi + 2.0 * qx * tx) * inv  # d Dl_i / d t_x
            q = 0.5 * (ci + 2.0 * qy * ty) * inv  # d Dl_i / d t_y
            s = g * inv
            f += g * g
            gx += g * p
            gy += g * q
            pp, pq, qq = p * p, p * q, q * q
            hxx += pp + s * (qx - pp)
            hxy += pq - s * pq
            hyy += qq + s * (qy - qq)
        return f, 2.0 * gx, 2.0 * gy, 2.0 * hxx, 2.0 * hxy, 2.0 * hyy

    tx = ty = 0.0
    f, gx, gy, hxx, hxy, hyy = model(0.0, 0.0)
    f_start = f
    best = (f, 0.0, 0.0)
    evaluations = 1
    for _ in range(_MAX_NEWTON):
        # model step over the whole box; m(t') in absolute t': k = grad - H t
        kx = gx - hxx * tx - hxy * ty
        ky = gy - hxy * tx - hyy * ty
        nx, ny = _box_qp(hxx, hxy, hyy, kx, ky, ux, uy)
        step = max(abs(nx - tx), abs(ny - ty))
        if step <= _STEP_TOL:
            break
        fn = value(nx, ny)
        evaluations += 1
        halvings = 0
        while not fn <= f and halvings < _MAX_HALVINGS:  # projected fallback: halve the step
            nx, ny = 0.5 * (tx + nx), 0.5 * (ty + ny)
            fn = value(nx, ny)
            evaluations += 1
            halvings += 1
        if not fn <= f:
            break
        tx, ty = nx, ny
        f, gx, gy, hxx, hxy, hyy = model(tx, ty)
        evaluations += 1
        if f < best[0]:
            best = (f, tx, ty)
        if step <= _STEP_TOL * 1e3 and halvings == 0:
            break  # quadratic convergence: the next step would be far below tolerance
    for cx, cy in ((ux, 0.0), (0.0, uy), (ux, uy)):
        if cx == 0.0 and cy == 0.0:
            continue
        fc = value(cx, cy)
        evaluations += 1
        if fc < best[0]:
            best = (fc, cx, cy)
    return best[1], best[2], best[0], f_start, evaluations


def _active(dx: float, dy: float) -> tuple[float, float]:
    return (1.0 if abs(dx) > XY_STEP_THRESHOLD_MM else 0.0,
            1.0 if abs(dy) > XY_STEP_THRESHOLD_MM else 0.0)


def _exact_member(problem: AllocationProblem, k: Optional[int]):
    """(mu_x, mu_y, f, f(1,1), evaluations) of member k of a batched problem (None: unbatched)."""
    if k is None:
        dx, dy = float(problem.dx), float(problem.dy)
        rows = (problem.lsq, problem.length, problem.a, problem.b, problem.c)
    else:
        dx, dy = float(problem.dx[k]), float(problem.dy[k])
        rows = (problem.lsq[k], problem.length[k], problem.a[k], problem.b[k], problem.c[k])
    ux, uy = _active(dx, dy)
    tx, ty, f, f0, ev = _solve_scalar(dx, dy, *(r.tolist() for r in rows), ux, uy)
    return 1.0 - tx, 1.0 - ty, f, f0, ev


def exact_mu(delta, platform_pose, geometry: Optional[PlatformGeometry] = None) -> np.ndarray:
    """The exact minimiser mu [..., 2] for request(s) [..., 6] (loop over members).

    Irrelevant requests (no x-y step) give (1, 1).
    """
    problem = prepare(delta, platform_pose, geometry)
    shape = problem.dx.shape
    if shape == ():
        mx, my, *_ = _exact_member(problem, None)
        return np.array([mx, my])
    flat = AllocationProblem(*(np.reshape(x, (-1,) + x.shape[len(shape):]) for x in problem))
    out = np.empty((flat.dx.shape[0], 2))
    for k in range(out.shape[0]):
        out[k, 0], out[k, 1], *_ = _exact_member(flat, k)
    return out.reshape(shape + (2,))


# --------------------------------------------------------------------------------------------
# The GA (engine.run_ga, Table 8)
# --------------------------------------------------------------------------------------------


def ga_rng(seed: int, step_index: int) -> np.random.Generator:
    """The random stream of the GA allocation of request ``step_index`` under ``seed``."""
    return np.random.default_rng([_as_index("seed", seed), _as_index("step_index", step_index)])


def _ga_member(problem: AllocationProblem, seed: int, step_index: int,
               settings: GASettings) -> tuple[float, float, float, int, int]:
    """(mu_x, mu_y, best cost, evaluations, best generation) for an unbatched problem."""

    def cost(values: np.ndarray) -> np.ndarray:
        return _problem_objective(problem, values)

    result = run_ga(cost, ALLOCATION_LAYOUT, settings,
                    rng=np.random.default_rng([seed, step_index]))
    mx, my = float(result.best_values[0]), float(result.best_values[1])
    return mx, my, float(result.best_cost), int(result.evaluations), int(result.best_generation)


# --------------------------------------------------------------------------------------------
# The interface
# --------------------------------------------------------------------------------------------


class AllocationResult(NamedTuple):
    """Outcome of one allocation request.

    mu_x, mu_y: the allocation (base share of Dx, Dy). objective_mm2: f(mu);
    objective_without_allocation_mm2: f(1, 1). relevant: False when the step has no x-y part
    (then mu does not change f). evaluations: objective evaluations made by the search (0 when
    nothing was searched; the two reported objective values are not counted). solve_time_s: wall
    time of the call. message: what was done, in words.
    """

    mu_x: float
    mu_y: float
    objective_mm2: float
    objective_without_allocation_mm2: float
    relevant: bool
    strategy: str
    evaluations: int
    solve_time_s: float
    message: str

    @property
    def mu(self) -> np.ndarray:
        return np.array([self.mu_x, self.mu_y])


def allocate(strategy: str, delta, platform_pose, geometry: Optional[PlatformGeometry] = None, *,
             seed: int = 0, step_index: int = 0, fixed_mu=(1.0, 1.0),
             ga_settings: GASettings = ALLOCATION_SETTINGS) -> AllocationResult:
    """Allocate one step ``delta`` [6] (mm, rad) at platform pose ``platform_pose`` [6].

    ``strategy``: "ga", "exact" or "fixed" (module docstring). ``seed``, ``step_index``: the GA
    random stream (``ga_rng``); ignored by the others. ``fixed_mu``: the constant of "fixed".
    ``ga_settings``: GA parameters (default Table 8; only for experiments).
    """
    t_start = time.perf_counter()
    _check_strategy(strategy)
    delta = _as_vector("delta", delta, 6)
    pose = _as_vector("platform_pose", platform_pose, 6)
    seed = _as_index("seed", seed)
    step_index = _as_index("step_index", step_index)
    if strategy == "fixed":
        fixed = _as_mu("fixed_mu", fixed_mu)
    if not isinstance(ga_settings, GASettings):
        raise ValueError("ga_settings must be a GASettings")
    problem = _prepare(delta, pose, geometry or PlatformGeometry())
    dx, dy = float(delta[0]), float(delta[1])
    ux, uy = _active(dx, dy)
    relevant = bool(ux or uy)
    not_relevant_msg = (f"no x-y part in the step (|dx|, |dy| <= {XY_STEP_THRESHOLD_MM:g} mm): "
                        "the allocation is irrelevant")

    if strategy == "fixed":
        f_mu, f_11 = _problem_objective(problem, np.array([fixed, (1.0, 1.0)])).tolist()
        msg = f"fixed mu = ({fixed[0]:g}, {fixed[1]:g})"
        if not relevant:
            msg += f"; {not_relevant_msg}"
        return AllocationResult(fixed[0], fixed[1], f_mu, f_11, relevant, strategy, 0,
                                time.perf_counter() - t_start, msg)

    if not relevant:
        f_11 = float(_problem_objective(problem, np.ones((1, 2)))[0])
        return AllocationResult(1.0, 1.0, f_11, f_11, False, strategy, 0,
                                time.perf_counter() - t_start, f"{not_relevant_msg}; mu = (1, 1)")

    dead = [name for name, on in (("mu_x", ux), ("mu_y", uy)) if not on]
    if strategy == "exact":
        mx, my, f_mu, f_11, evaluations = _exact_member(problem, None)
        msg = "exact minimiser of f on [0, 1]^2"
    else:
        mx, my, f_mu, evaluations, best_gen = _ga_member(problem, seed, step_index, ga_settings)
        if dead:  # the GA searched a variable that cannot change f: report the base default
            mx, my = (mx if ux else 1.0), (my if uy else 1.0)
        f_mu, f_11 = _problem_objective(problem, np.array([(mx, my), (1.0, 1.0)])).tolist()
        msg = (f"GA (Table 8) seed {seed}, step {step_index}: best of {evaluations} evaluations, "
               f"found in generation {best_gen}")
    if dead:
        msg += f"; {' and '.join(dead)} set to 1 (no step on that axis)"
    return AllocationResult(mx, my, f_mu, f_11, True, strategy, evaluations,
                            time.perf_counter() - t_start, msg)


def make_allocator(strategy: str, geometry: Optional[PlatformGeometry] = None, seed: int = 0,
                   fixed_mu=(1.0, 1.0), ga_settings: GASettings = ALLOCATION_SETTINGS):
    """An ``closed_loop.Allocator``: allocator(step_index, reference_increment [6],
    platform_pose [P, 6]) -> mu [P, 2].

    Each member is allocated as ``allocate`` would for (reference_increment, its pose); the GA
    stream of every member is ``ga_rng(seed, step_index)``, so a member's answer does not
    depend on its position in the population, and a one-machine node graph calling with the same
    (seed, step_index) gets the same numbers. The allocator keeps no state between calls.
    """
    _check_strategy(strategy)
    geometry = geometry or PlatformGeometry()
    seed = _as_index("seed", seed)
    fixed = _as_mu("fixed_mu", fixed_mu)
    if not isinstance(ga_settings, GASettings):
        raise ValueError("ga_settings must be a GASettings")

    def allocator(step_index: int, reference_increment, platform_pose) -> np.ndarray:
        step_index = _as_index("step_index", step_index)
        delta = _as_vector("reference_increment", reference_increment, 6)
        poses = _as_array("platform_pose", platform_pose, 6)
        if poses.ndim != 2:
            raise ValueError(f"platform_pose must have shape [P, 6], got {poses.shape}")
        n = poses.shape[0]
        mu = np.empty((n, 2))
        if strategy == "fixed":
            mu[:] = fixed
            return mu
        ux, uy = _active(float(delta[0]), float(delta[1]))
        if not (ux or uy):
            mu[:] = 1.0
            return mu
        problem = _prepare(delta, poses, geometry)  # batched over the members
        for k in range(n):
            if strategy == "exact":
                mu[k, 0], mu[k, 1], *_ = _exact_member(problem, k)
            else:
                member = AllocationProblem(*(x[k] for x in problem))
                mu[k, 0], mu[k, 1], *_ = _ga_member(member, seed, step_index, ga_settings)
        if not ux:
            mu[:, 0] = 1.0
        if not uy:
            mu[:, 1] = 1.0
        return mu

    return allocator
