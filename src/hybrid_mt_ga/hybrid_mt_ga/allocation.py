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
per-request coefficients (A, B, C, L) are computed once; a candidate then costs a handful of
flops per leg. The formula is written once, compiled, in ``hybrid_mt_ga.objective``.

Strategies (``allocate``)
-------------------------
* ``"ga"``: the paper's GA, Table 8 (genome.ALLOCATION_SETTINGS / ALLOCATION_LAYOUT: 2 x 10 bits
  in 0..1, population 20, 10 generations, roulette, uniform crossover Pc 0.85, bit-flip Pm 0.006,
  linear scaling, no elitism): the engine's one loop around the compiled objective
  (engine.evolve_compiled, objective.population_objective; the same random stream and results
  as ``run_ga``); the best individual ever seen is
  returned, a point of the 10-bit lattice (multiples of 1/1023). The random stream of a request
  is ``np.random.default_rng([seed, step_index])`` (``ga_rng``): the answer depends only on
  (seed, step_index, request), never on call order or on other requests.
* ``"exact"``: the true minimiser of f on the box. f is nearly quadratic in mu (to first order
  Dl = J Dp_PS). Newton's method with a box-constrained model step, started at mu = (1, 1): each
  step minimises the exact second-order model of f (whose Gauss-Newton part is the Jacobian
  model) over the whole box in closed form (interior stationary point, the four edges, the
  corners), with step halving if f did not decrease, until the step is below 1e-12; the best of
  the last iterate and the four corners is returned, except that differences of f at round-off
  level (32 eps f(1, 1)) are resolved towards mu = 1. Pure-Python scalar arithmetic: a single
  request takes a few tens of microseconds.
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
from typing import Callable, NamedTuple, Optional

import numpy as np

from hybrid_mt_control.kinematics import PlatformGeometry, flat_batch
from hybrid_mt_ga import engine
from hybrid_mt_ga.engine import run_ga
from hybrid_mt_ga.genome import ALLOCATION_LAYOUT, ALLOCATION_SETTINGS, GASettings
from hybrid_mt_ga.objective import (
    PARAMS_SIZE,
    batch_coefficients,
    batch_objective,
    leg_coefficients,
    objective_at,
    population_objective,
    set_change_penalty,
)

__all__ = [
    "GAOptions",
    "PAPER_GA_OPTIONS",
    "PROFILES",
    "RECOMMENDED_GA_OPTIONS",
    "STRATEGIES",
    "XY_STEP_THRESHOLD_MM",
    "AllocationResult",
    "allocate",
    "allocation_objective",
    "base_step",
    "compile_kernels",
    "exact_mu",
    "ga_options_for_profile",
    "ga_rng",
    "make_allocator",
    "platform_step",
]

STRATEGIES = ("ga", "exact", "fixed")

#: |Dx| or |Dy| at or below this (mm) counts as no step on that axis.
XY_STEP_THRESHOLD_MM = 1e-12

#: The exact solver stops when a Newton step would move t = 1 - mu by less than this, or right
#: after an accepted full step shorter than _CONVERGED_STEP (Newton converges quadratically and
#: f is nearly quadratic: the next step would be ~1e-14 or smaller).
_STEP_TOL = 1e-12
_CONVERGED_STEP = 1e-7
#: A step this short that does not decrease f only meets round-off: stop instead of halving.
_ROUND_OFF_STEP = 1e-6
_MAX_NEWTON = 12
#: Differences of f below _TIE_ULPS * eps * f(1, 1) count as ties (round-off of f is a few eps).
_TIE_ULPS = 32.0
_EPS = float(np.finfo(float).eps)
_MAX_HALVINGS = 6

_DEFAULT_GEOMETRY = PlatformGeometry()


class GAOptions(NamedTuple):
    """Departures of the online GA from the paper's (Table 8), each off by default.

    warm_start: the previous period's mu and (1, 1) replace the first two strings of the random
        generation 0, so the GA can keep its last answer or return "without allocation" (it
        returns the best string ever seen: never worse than either of them on its cost).
    change_weight: w >= 0 of the penalty w ((mu_x - mu_x(n-1)) Dx)^2 + w ((mu_y - mu_y(n-1))
        Dy)^2 (mm^2, the jump of the base's share of the step) added to f (Eq. 14).
    """

    warm_start: bool = False
    change_weight: float = 0.0

    def check(self) -> "GAOptions":
        if not isinstance(self.warm_start, (bool, np.bool_)):
            raise ValueError(f"warm_start must be true or false, got {self.warm_start!r}")
        w = self.change_weight
        if (
            isinstance(w, bool)
            or not isinstance(w, (int, float))
            or not (math.isfinite(w) and w >= 0.0)
        ):
            raise ValueError(f"change_weight must be a finite number >= 0, got {w!r}")
        return self

    @property
    def stateful(self) -> bool:
        """True when an answer depends on the previous period's mu."""
        return bool(self.warm_start) or self.change_weight > 0.0

    def describe(self) -> str:
        """The departures in words ('' for the paper's GA)."""
        parts = ["warm start"] if self.warm_start else []
        if self.change_weight > 0.0:
            parts.append(f"mu-change penalty w = {self.change_weight:g}")
        return ", ".join(parts)


PAPER_GA_OPTIONS = GAOptions()
#: The graph's default (mu_allocator profile recommended) and what docs/allocation.md
#: recommends: of the weights tried (0, 30, 100, 300, 1000, 3000) the one least harmful over the
#: paper's three trajectories and two of our own.
RECOMMENDED_GA_OPTIONS = GAOptions(warm_start=True, change_weight=1000.0)

#: mu_allocator's ``profile`` (launch argument allocation_profile), the default first.
PROFILES = ("recommended", "paper", "custom")


def ga_options_for_profile(
    profile: str, warm_start: bool = False, change_weight: float = 0.0
) -> GAOptions:
    """The GA options of ``profile``: recommended -> RECOMMENDED_GA_OPTIONS, paper ->
    PAPER_GA_OPTIONS, custom -> GAOptions(warm_start, change_weight).

    ``warm_start`` and ``change_weight`` are custom's alone: another profile with either of them
    set off its default is refused rather than run as a GA nobody asked for. ValueError names
    the field and the rule."""
    if profile not in PROFILES:
        choices = ", ".join(repr(p) for p in PROFILES)
        raise ValueError(f"profile = {profile!r}: must be one of {choices}")
    options = GAOptions(warm_start, change_weight).check()
    if profile == "custom":
        return options
    if options.warm_start:
        raise ValueError(f"warm_start = true: used only with profile 'custom', not {profile!r}")
    if options.change_weight != 0.0:
        raise ValueError(
            f"change_weight = {change_weight!r}: used only with profile 'custom', not {profile!r}"
        )
    return RECOMMENDED_GA_OPTIONS if profile == "recommended" else PAPER_GA_OPTIONS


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
    finite = np.isfinite(arr)
    if not finite.all():
        where = tuple(int(i) for i in np.argwhere(~finite)[0])
        raise ValueError(f"{name} must be finite, got {arr[where]} at index {where}")
    return arr


def _as_list(name: str, value, size: int) -> list[float]:
    """``size`` finite floats from an array-like of shape (size,), else ValueError."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array of shape ({size},): {exc}") from None
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {arr.shape}")
    values = arr.tolist()
    if not all(map(math.isfinite, values)):
        raise ValueError(f"{name} must be finite, got {values}")
    return values


def _as_mu(name: str, value) -> tuple[float, float]:
    mx, my = _as_list(name, value, 2)
    if not (0.0 <= mx <= 1.0 and 0.0 <= my <= 1.0):
        raise ValueError(f"{name} must lie in [0, 1]^2, got {[mx, my]}")
    return mx, my


def _as_index(name: str, value) -> int:
    if (
        isinstance(value, (bool, np.bool_))
        or not isinstance(value, (int, np.integer))
        or value < 0
    ):
        raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
    return int(value)


def _check_geometry(geometry) -> PlatformGeometry:
    if geometry is None:
        return _DEFAULT_GEOMETRY
    if not isinstance(geometry, PlatformGeometry):
        raise ValueError(f"geometry must be a PlatformGeometry, got {type(geometry).__name__}")
    return geometry


def _check_common(strategy, geometry, ga_settings) -> PlatformGeometry:
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
    if not isinstance(ga_settings, GASettings):
        raise ValueError(f"ga_settings must be a GASettings, got {type(ga_settings).__name__}")
    return _check_geometry(geometry)


# --------------------------------------------------------------------------------------------
# Eq. 9-10 and the objective (Eq. 14), vectorised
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


def _request_params(delta, pose, geometry: PlatformGeometry) -> np.ndarray:
    """objective.leg_coefficients of one request (lists or arrays [6])."""
    params = np.empty(PARAMS_SIZE)
    leg_coefficients(
        np.asarray(delta, dtype=float),
        np.asarray(pose, dtype=float),
        geometry.base_joints,
        geometry.platform_joints,
        params,
    )
    return params


def _broadcast_requests(delta: np.ndarray, pose: np.ndarray) -> tuple[int, ...]:
    try:
        return np.broadcast_shapes(delta.shape, pose.shape)
    except ValueError:
        raise ValueError(
            f"delta {delta.shape} and platform_pose {pose.shape} do not broadcast"
        ) from None


def allocation_objective(
    delta, platform_pose, mu, geometry: Optional[PlatformGeometry] = None
) -> np.ndarray:
    """f(mu) of Eq. 14 in mm^2 (exact IK; objective.population_objective), for any batch.

    ``delta``, ``platform_pose`` [..., 6] (broadcast against each other: the request batch);
    ``mu`` [..., K, 2], K candidates per request (leading axes broadcast against the request
    batch) -> [..., K]; or ``mu`` [2] -> [...]. mu is not restricted to [0, 1] here.
    """
    delta = _as_array("delta", delta, 6)
    pose = _as_array("platform_pose", platform_pose, 6)
    geometry = _check_geometry(geometry)
    requests = _broadcast_requests(delta, pose)[:-1]
    mu_arr = _as_array("mu", mu, 2)
    single = mu_arr.ndim == 1
    if single:
        mu_arr = mu_arr[None]
    batch = np.broadcast_shapes(requests, mu_arr.shape[:-2])
    k = mu_arr.shape[-2]
    params = np.empty((int(np.prod(batch, dtype=int)), PARAMS_SIZE))
    batch_coefficients(
        flat_batch(delta, batch, (6,)),
        flat_batch(pose, batch, (6,)),
        geometry.base_joints,
        geometry.platform_joints,
        params,
    )
    flat_out = np.empty((params.shape[0], k))
    batch_objective(flat_batch(mu_arr, batch, (k, 2)), params, flat_out)
    out = flat_out.reshape(batch + (k,))
    return out[..., 0] if single else out


# --------------------------------------------------------------------------------------------
# The exact solver: scalar Python around the compiled objective (6 legs, 2 unknowns: numpy's
# per-call overhead would dominate)
# --------------------------------------------------------------------------------------------

_NO_DERIVATIVES = np.empty(0)


def _value_at_one(params: np.ndarray) -> float:
    """f(1, 1) (no platform x-y motion)."""
    return objective_at(params, 0.0, 0.0, _NO_DERIVATIVES)


def _box_qp(
    hxx: float, hxy: float, hyy: float, kx: float, ky: float, ux: float, uy: float
) -> tuple[float, float]:
    """Global minimiser of m(t) = 1/2 t^T H t + k^T t over [0, ux] x [0, uy].

    Any quadratic (also an indefinite or singular one) attains its minimum over a box at the
    interior stationary point (H positive definite, point inside: then it is the minimum), or
    else on an edge (the 1-D minimiser, clipped; both ends if the edge is concave) or at a
    corner; those are enumerated and compared by m.
    """
    det = hxx * hyy - hxy * hxy
    if hxx > 0.0 and det > 0.0:  # convex model: an interior stationary point is the minimum
        tx = (hxy * ky - hyy * kx) / det
        ty = (hxy * kx - hxx * ky) / det
        if 0.0 <= tx <= ux and 0.0 <= ty <= uy:
            return tx, ty
    cands = []
    for tx in (0.0, ux):  # edges with t_x fixed: minimise 1/2 hyy ty^2 + (ky + hxy tx) ty
        if hyy > 0.0:
            cands.append((tx, min(max(-(ky + hxy * tx) / hyy, 0.0), uy)))
        else:
            cands += [(tx, 0.0), (tx, uy)]
    for ty in (0.0, uy):  # edges with t_y fixed
        if hxx > 0.0:
            cands.append((min(max(-(kx + hxy * ty) / hxx, 0.0), ux), ty))
        else:
            cands += [(0.0, ty), (ux, ty)]
    best, best_m = cands[0], math.inf
    for tx, ty in cands:
        m = 0.5 * (hxx * tx * tx + 2.0 * hxy * tx * ty + hyy * ty * ty) + kx * tx + ky * ty
        if m < best_m:
            best, best_m = (tx, ty), m
    return best


def _solve_exact(
    params: np.ndarray, ux: float, uy: float
) -> tuple[float, float, float, float, int]:
    """Minimise f over t = 1 - mu in [0, ux] x [0, uy] (ux, uy in {0, 1}: 0 freezes an axis).

    Returns (t_x, t_y, f(t), f(0, 0), evaluations). f and its analytic derivatives come from
    objective.objective_at at the platform shift (u, w) = (t_x dx, t_y dy).
    """
    dx, dy = float(params[0]), float(params[1])
    derivatives = np.empty(5)

    def value(tx: float, ty: float) -> float:
        return objective_at(params, tx * dx, ty * dy, _NO_DERIVATIVES)

    def model(tx: float, ty: float) -> tuple[float, float, float, float, float, float]:
        """f, gradient, Hessian (xx, xy, yy) of f at t (u = t_x dx, w = t_y dy)."""
        f = objective_at(params, tx * dx, ty * dy, derivatives)
        gu, gw, huu, huw, hww = derivatives.tolist()
        return f, gu * dx, gw * dy, huu * dx * dx, huw * dx * dy, hww * dy * dy

    tx = ty = 0.0
    f, gx, gy, hxx, hxy, hyy = model(0.0, 0.0)
    f_start = f
    evaluations = 1
    for _ in range(_MAX_NEWTON):
        # Minimise the model over the box; in absolute t' it is 1/2 t'^T H t' + k^T t'.
        nx, ny = _box_qp(hxx, hxy, hyy, gx - hxx * tx - hxy * ty, gy - hxy * tx - hyy * ty, ux, uy)
        step = max(abs(nx - tx), abs(ny - ty))
        if step <= _STEP_TOL:
            break
        new = model(nx, ny)
        evaluations += 1
        if not new[0] <= f:
            if step <= _ROUND_OFF_STEP:
                break  # f changes at round-off level only: converged
            # fallback: halve the step towards the current point (the box is convex)
            for _h in range(_MAX_HALVINGS):
                nx, ny = 0.5 * (tx + nx), 0.5 * (ty + ny)
                evaluations += 1
                if value(nx, ny) <= f:
                    break
            else:
                break
            new = model(nx, ny)
            evaluations += 1
            step = _CONVERGED_STEP * 2.0  # not a full Newton step: do not stop on it
        tx, ty = nx, ny
        f, gx, gy, hxx, hxy, hyy = new
        if step <= _CONVERGED_STEP:
            break
    best = (f, tx, ty)  # accepted iterates never increase f
    for cx, cy in ((ux, 0.0), (0.0, uy), (ux, uy)):  # keep the best of the corners too
        if (cx, cy) != (0.0, 0.0) and (cx, cy) != (tx, ty):
            fc = value(cx, cy)
            evaluations += 1
            if fc < best[0]:
                best = (fc, cx, cy)
    # Ties at round-off level go to mu = 1 (the base), first on both axes, then on one: when an
    # axis' step is so small that f does not see it (e.g. dy = 1e-9 mm next to a 3 mm dz),
    # the minimiser on that axis is decided by the last bits of f; report the default instead
    # of a corner chosen by noise.
    f_best, tx, ty = best
    tol = _TIE_ULPS * _EPS * f_start
    if f_start <= f_best + tol:
        return 0.0, 0.0, f_start, f_start, evaluations
    for sx, sy in ((0.0, ty), (tx, 0.0)):
        if (sx, sy) != (tx, ty):
            fs = value(sx, sy)
            evaluations += 1
            if fs <= f_best + tol:
                return sx, sy, fs, f_start, evaluations
    return tx, ty, f_best, f_start, evaluations


def _active(dx: float, dy: float) -> tuple[float, float]:
    """Upper bound of t = 1 - mu per axis: 1 if the axis has a step, 0 (mu frozen at 1) if not."""
    return (
        1.0 if abs(dx) > XY_STEP_THRESHOLD_MM else 0.0,
        1.0 if abs(dy) > XY_STEP_THRESHOLD_MM else 0.0,
    )


def _exact_request(
    delta: list[float], pose: list[float], geometry: PlatformGeometry
) -> tuple[float, float, float, float, int]:
    """(mu_x, mu_y, f(mu), f(1, 1), evaluations) of one relevant request."""
    dx, dy = delta[0], delta[1]
    ux, uy = _active(dx, dy)
    tx, ty, f, f_11, evaluations = _solve_exact(_request_params(delta, pose, geometry), ux, uy)
    return 1.0 - tx, 1.0 - ty, f, f_11, evaluations


def exact_mu(delta, platform_pose, geometry: Optional[PlatformGeometry] = None) -> np.ndarray:
    """The exact minimiser mu [..., 2] for request(s) ``delta``, ``platform_pose`` [..., 6].

    A loop over the members; requests without an x-y step give (1, 1).
    """
    delta = _as_array("delta", delta, 6)
    pose = _as_array("platform_pose", platform_pose, 6)
    geometry = _check_geometry(geometry)
    shape = _broadcast_requests(delta, pose)
    deltas = np.broadcast_to(delta, shape).reshape(-1, 6).tolist()
    poses = np.broadcast_to(pose, shape).reshape(-1, 6).tolist()
    out = np.ones((len(deltas), 2))
    for k, (d, p) in enumerate(zip(deltas, poses)):
        if any(_active(d[0], d[1])):
            out[k, 0], out[k, 1], *_ = _exact_request(d, p, geometry)
    return out.reshape(shape[:-1] + (2,))


# --------------------------------------------------------------------------------------------
# The GA (engine.run_ga, Table 8)
# --------------------------------------------------------------------------------------------


def ga_rng(seed: int, step_index: int) -> np.random.Generator:
    """The random stream of the GA allocation of request ``step_index`` under ``seed``."""
    return np.random.default_rng([_as_index("seed", seed), _as_index("step_index", step_index)])


def _cost_function(params: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """f for a population mu [K, 2] of one request, as a Python cost for engine.run_ga."""

    def cost(values: np.ndarray) -> np.ndarray:
        out = np.empty(values.shape[0])
        population_objective(np.ascontiguousarray(values, dtype=float), params, out)
        return out

    return cost


#: The strings of every 10-bit code of one mu (genome.ALLOCATION_LAYOUT's order: most
#: significant bit first), so that a warm start costs two look-ups, not an encode.
_CODE_BITS = ALLOCATION_LAYOUT.encode(
    np.stack([np.arange(1024) / 1023.0, np.arange(1024) / 1023.0], axis=1)
)[:, :10]
_ALL_ONES = np.ones(20, dtype=np.bool_)


def _warm_start_strings(previous_mu) -> np.ndarray:
    """[2, 20]: the lattice string nearest the previous mu, and mu = (1, 1)."""
    out = np.empty((2, 20), dtype=np.bool_)
    out[0, :10] = _CODE_BITS[int(round(previous_mu[0] * 1023.0))]
    out[0, 10:] = _CODE_BITS[int(round(previous_mu[1] * 1023.0))]
    out[1] = _ALL_ONES
    return out


def _ga_request(
    delta: list[float],
    pose: list[float],
    geometry: PlatformGeometry,
    seed: int,
    step_index: int,
    settings: GASettings,
    options: GAOptions = PAPER_GA_OPTIONS,
    previous_mu: tuple[float, float] = (1.0, 1.0),
):
    """(mu_x, mu_y, f(mu), f(1, 1), evaluations, generation of the best) of one relevant
    request: engine's loop around the compiled objective (engine.evolve_compiled); a
    fitness transform given as a Python callable runs in engine.run_ga (the same loop).
    f(mu) is Eq. 14's, without the change penalty the GA may have minimised with it."""
    dx, dy = delta[0], delta[1]
    params = _request_params(delta, pose, geometry)
    if options.change_weight > 0.0:
        set_change_penalty(params, previous_mu, options.change_weight)
    initial = _warm_start_strings(previous_mu) if options.warm_start else None
    rng = ga_rng(seed, step_index)
    if isinstance(settings.fitness, str):
        values, _cost, best_generation, evaluations = engine.evolve_compiled(
            engine.OBJECTIVE_ALLOCATION, params, ALLOCATION_LAYOUT, settings, rng, initial
        )
    else:
        if initial is not None:
            raise ValueError("a warm start needs the 'inverse' or 'offset' fitness")
        result = run_ga(_cost_function(params), ALLOCATION_LAYOUT, settings, rng=rng)
        values = result.best_values
        evaluations, best_generation = result.evaluations, result.best_generation
    mx, my = float(values[0]), float(values[1])
    ux, uy = _active(dx, dy)
    # An axis without a step cannot change f; the GA's value there is noise: report the
    # default, mu = 1, and f there.
    mx, my = (mx if ux else 1.0), (my if uy else 1.0)
    f_mu = objective_at(params, (1.0 - mx) * dx, (1.0 - my) * dy, _NO_DERIVATIVES)
    return mx, my, f_mu, _value_at_one(params), int(evaluations), int(best_generation)


# --------------------------------------------------------------------------------------------
# The interface
# --------------------------------------------------------------------------------------------


class AllocationResult(NamedTuple):
    """Outcome of one allocation request.

    mu_x, mu_y: the allocation (the base's share of Dx, Dy). objective_mm2: f(mu);
    objective_without_allocation_mm2: f(1, 1). relevant: False when the step has no x-y part
    (then mu cannot change f). evaluations: objective evaluations made by the search (0 when
    nothing was searched; the two reported objective values are not counted). solve_time_s: wall
    time of the call, validation included. message: what was done, in words.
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


_IRRELEVANT = (
    f"no x-y part in the step (|dx|, |dy| <= {XY_STEP_THRESHOLD_MM:g} mm): "
    "the allocation is irrelevant"
)


def allocate(
    strategy: str,
    delta,
    platform_pose,
    geometry: Optional[PlatformGeometry] = None,
    *,
    seed: int = 0,
    step_index: int = 0,
    fixed_mu=(1.0, 1.0),
    ga_settings: GASettings = ALLOCATION_SETTINGS,
    ga_options: GAOptions = PAPER_GA_OPTIONS,
    previous_mu=(1.0, 1.0),
) -> AllocationResult:
    """Allocate one step ``delta`` [6] (mm, rad) at the platform pose ``platform_pose`` [6].

    ``strategy``: "ga", "exact" or "fixed" (module docstring). ``seed``, ``step_index``: the GA
    random stream (``ga_rng``); validated but unused by the others. ``fixed_mu``: the constant
    of "fixed". ``ga_settings``: GA parameters (default Table 8; for experiments).
    ``ga_options``: the GA's departures from the paper (:class:`GAOptions`), which use
    ``previous_mu``, the allocation of the period before.
    """
    t_start = time.perf_counter()
    geometry = _check_common(strategy, geometry, ga_settings)
    d = _as_list("delta", delta, 6)
    p = _as_list("platform_pose", platform_pose, 6)
    seed = _as_index("seed", seed)
    step_index = _as_index("step_index", step_index)
    ga_options = GAOptions(*ga_options).check()
    previous = _as_mu("previous_mu", previous_mu)
    ux, uy = _active(d[0], d[1])
    relevant = bool(ux or uy)

    if strategy == "fixed":
        mx, my = _as_mu("fixed_mu", fixed_mu)
        params = _request_params(d, p, geometry)
        f_mu = objective_at(params, (1.0 - mx) * d[0], (1.0 - my) * d[1], _NO_DERIVATIVES)
        f_11 = _value_at_one(params)
        msg = f"fixed mu = ({mx:g}, {my:g})" + ("" if relevant else f"; {_IRRELEVANT}")
        return AllocationResult(
            mx, my, f_mu, f_11, relevant, strategy, 0, time.perf_counter() - t_start, msg
        )

    if not relevant:
        f_11 = _value_at_one(_request_params(d, p, geometry))
        return AllocationResult(
            1.0,
            1.0,
            f_11,
            f_11,
            False,
            strategy,
            0,
            time.perf_counter() - t_start,
            f"{_IRRELEVANT}; mu = (1, 1)",
        )

    if strategy == "exact":
        mx, my, f_mu, f_11, evaluations = _exact_request(d, p, geometry)
        msg = "exact minimiser of f on [0, 1]^2"
    else:
        mx, my, f_mu, f_11, evaluations, best_generation = _ga_request(
            d, p, geometry, seed, step_index, ga_settings, ga_options, previous
        )
        departures = ga_options.describe()
        msg = (
            f"GA (Table 8{'; ' + departures if departures else ''}), stream [seed {seed}, "
            f"step {step_index}]: best of {evaluations} evaluations, first seen in generation "
            f"{best_generation}"
        )
    dead = [name for name, on in (("mu_x", ux), ("mu_y", uy)) if not on]
    if dead:
        msg += f"; {dead[0]} = 1: no step on that axis"
    return AllocationResult(
        mx, my, f_mu, f_11, True, strategy, evaluations, time.perf_counter() - t_start, msg
    )


def compile_kernels(geometry: Optional[PlatformGeometry] = None) -> None:
    """Answer one request with every strategy, so that the allocation service pays numba's
    compilation (or its cache load) of the objective before its first real request."""
    geometry = _check_geometry(geometry)
    for strategy in STRATEGIES:
        allocate(strategy, [0.1, 0.1, 0.0, 0.0, 0.0, 0.0], geometry.home_pose(), geometry)


def make_allocator(
    strategy: str,
    geometry: Optional[PlatformGeometry] = None,
    seed: int = 0,
    fixed_mu=(1.0, 1.0),
    ga_settings: GASettings = ALLOCATION_SETTINGS,
    ga_options: GAOptions = PAPER_GA_OPTIONS,
):
    """A ``closed_loop.Allocator``: allocator(step_index, increment [6] or [P, 6],
    platform_pose [P, 6]) -> mu [P, 2].

    Member k gets what ``allocate(strategy, increment[k], platform_pose[k], seed=seed,
    step_index=step_index, ga_options=ga_options, previous_mu=...)`` returns (one increment [6]
    is every member's), previous_mu being what it returned member k the call before ((1, 1) at
    the first): the GA stream of every member is ``ga_rng(seed, step_index)``, so a member's
    answer does not depend on its place in the population, and a one-machine node graph calling
    with the same (seed, step_index, previous mu) gets the same numbers. It records nothing.
    """
    geometry = _check_common(strategy, geometry, ga_settings)
    seed = _as_index("seed", seed)
    fixed = _as_mu("fixed_mu", fixed_mu)
    ga_options = GAOptions(*ga_options).check()
    previous: dict[int, tuple[float, float]] = {}

    def allocator(step_index: int, increment, platform_pose) -> np.ndarray:
        step_index = _as_index("step_index", step_index)
        poses = _as_array("platform_pose", platform_pose, 6)
        if poses.ndim != 2:
            raise ValueError(f"platform_pose must have shape [P, 6], got {poses.shape}")
        steps = _as_array("increment", increment, 6)
        if steps.ndim == 1:
            steps = np.broadcast_to(steps, poses.shape)
        if steps.shape != poses.shape:
            raise ValueError(f"increment must have shape [6] or {poses.shape}, got {steps.shape}")
        mu = np.ones((poses.shape[0], 2))
        if strategy == "fixed":
            mu[:] = fixed
            return mu
        for k, (d, p) in enumerate(zip(steps.tolist(), poses.tolist())):
            if not any(_active(d[0], d[1])):
                continue
            if strategy == "exact":
                mu[k, 0], mu[k, 1], *_ = _exact_request(d, p, geometry)
            else:
                mu[k, 0], mu[k, 1], *_ = _ga_request(
                    d,
                    p,
                    geometry,
                    seed,
                    step_index,
                    ga_settings,
                    ga_options,
                    previous.get(k, (1.0, 1.0)),
                )
        if ga_options.stateful:
            previous.update((k, (float(a), float(b))) for k, (a, b) in enumerate(mu))
        return mu

    return allocator
