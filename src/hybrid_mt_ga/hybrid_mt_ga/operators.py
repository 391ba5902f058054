"""The operators of the paper's GA (Chin & Chen 2007, section 3.1, items 4-8): cost to
fitness, Goldberg's linear scaling, roulette-wheel selection, uniform crossover and bit-flip
mutation, and the bookkeeping of one generation that chains them (:func:`bookkeeping_step`).

The operator cores are compiled (numba) and are the one implementation: the public functions
here check their arguments and call them, and the one generational loop (engine._evolve)
calls them directly.
"""

from __future__ import annotations

import functools
import math
from typing import Optional

import numba
import numpy as np

from hybrid_mt_ga.genome import GAIN_TUNING_SETTINGS, FitnessTransform, GASettings

__all__ = [
    "cost_to_fitness",
    "linear_scaling_coefficients",
    "linear_scaling",
    "roulette_wheel_selection",
    "uniform_crossover",
    "bit_flip_mutation",
    "bookkeeping_step",
]

#: Two fitness values closer than this (relative to f_max) count as equal in the scaling.
_SCALING_REL_TOL = 8.0 * np.finfo(float).eps

# Bound ufunc reductions: a little less call overhead than the ndarray methods in the loop.
_max_reduce = np.maximum.reduce
_min_reduce = np.minimum.reduce


# --------------------------------------------------------------------------------------------
# Compiled operator cores
#
# The one implementation of scaling, selection, crossover and mutation (decoding is
# genome._decode_kernel), compiled: the one generational loop (engine._evolve) calls them,
# around a Python cost (run_ga: the gain tuner) or the compiled allocation objective
# (evolve_compiled).
# They reproduce the earlier numpy expressions bit for bit: sums in numpy's pairwise order,
# the same roundings in the same order, the same random stream layout.
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _block_sum(a, lo, n):
    """numpy's pairwise-sum leaf: sum(a[lo:lo + n]) for n <= 128 (8 running sums)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r = a[lo : lo + 8].copy()
    i = 8
    while i < n - (n % 8):
        for j in range(8):
            r[j] += a[lo + i + j]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@numba.njit(cache=True)
def _pairwise_sum(a):
    """sum(a) in the order of numpy's add.reduce on a contiguous float64 array: blocks of up to
    128 summed by _block_sum, longer ranges halved (the left half a multiple of 8) and the
    halves added, so a compiled sum equals numpy's bit for bit. Evaluated with explicit stacks
    (numba's cache does not reload self-recursive functions safely)."""
    if a.size <= 128:
        return _block_sum(a, 0, a.size)
    los = np.empty(128, dtype=np.int64)  # ranges still to do: start, length, expanded?
    ns = np.empty(128, dtype=np.int64)
    expanded = np.empty(128, dtype=np.bool_)
    sums = np.empty(128)  # sums of finished ranges, left before right
    top, n_sums = 0, 0
    los[0], ns[0], expanded[0] = 0, a.size, False
    while top >= 0:
        lo, n, seen = los[top], ns[top], expanded[top]
        top -= 1
        if n <= 128:
            sums[n_sums] = _block_sum(a, lo, n)
            n_sums += 1
        elif seen:  # both halves done: combine them
            sums[n_sums - 2] = sums[n_sums - 2] + sums[n_sums - 1]
            n_sums -= 1
        else:
            half = n // 2
            half -= half % 8
            top += 1
            los[top], ns[top], expanded[top] = lo, n, True
            top += 1
            los[top], ns[top], expanded[top] = lo + half, n - half, False  # right, done second
            top += 1
            los[top], ns[top], expanded[top] = lo, half, False  # left, done first
    return sums[0]


#: Cases of Goldberg's linear scaling (_scaling_kernel), by code.
_SCALING_CASES = ("equal", "normal", "min_to_zero")


@numba.njit(cache=True)
def _scaling_kernel(f, c, rel_tol):
    """(a, b, case code into _SCALING_CASES, f_min) of Goldberg's linear scaling, unchecked."""
    f_max = f.max()
    f_min = f.min()
    f_avg = _pairwise_sum(f) / f.size
    d = f_max - f_avg
    if d <= rel_tol * abs(f_max):
        return 1.0, 0.0, 0, f_min
    if f_min > (c * f_avg - f_max) / (c - 1.0):
        return (c - 1.0) * f_avg / d, f_avg * (f_max - c * f_avg) / d, 1, f_min
    d = f_avg - f_min
    if not d > 0.0:  # only reachable through round-off of nearly equal values
        return 1.0, 0.0, 0, f_min
    return f_avg / d, -f_min * f_avg / d, 2, f_min


@numba.njit(cache=True)
def _scale_kernel(f, c, rel_tol):
    """Scaled fitness a f + b, unchecked; "equal" returns ``f`` itself. "min_to_zero" is
    evaluated as a (f - f_min), exactly 0 at f_min; "normal" as a f + b, clipped at 0 only
    where round-off made a value negative."""
    a, b, case, f_min = _scaling_kernel(f, c, rel_tol)
    if case == 0:
        return f
    if case == 2:
        return (f - f_min) * a
    scaled = f * a + b
    if a * f_min + b < 0.0:  # round-off below 0
        for i in range(scaled.size):
            if scaled[i] < 0.0:
                scaled[i] = 0.0
    return scaled


@numba.njit(cache=True)
def _roulette(f, r):
    """Roulette spins for pre-drawn uniforms ``r`` in [0, 1); ``f`` >= 0, unchecked."""
    n = f.size
    out = np.empty(r.size, dtype=np.intp)
    cum = np.cumsum(f)
    total = cum[-1]
    if not total > 0.0:
        # All fitness 0: the wheel has no area; pick uniformly, i = floor(r n).
        for k in range(r.size):
            out[k] = min(int(r[k] * n), n - 1)
        return out
    q = cum / total  # accumulated probabilities q_i
    # Pick i with q_{i-1} <= r < q_i. Searching only q_0..q_{last-1}, with `last` the last
    # individual of non-zero fitness, returns at most `last`, so a round-off r >= q_last can
    # not land on a trailing zero-fitness individual. A zero-fitness i has q_{i-1} == q_i: an
    # empty interval, never picked.
    last = n - 1 if f[-1] > 0.0 else int(np.argmax(q))
    for k in range(r.size):
        lo, hi = 0, last  # first i < last with q_i > r, else last (searchsorted, side right)
        while lo < hi:
            mid = (lo + hi) // 2
            if q[mid] <= r[k]:
                lo = mid + 1
            else:
                hi = mid
        out[k] = lo
    return out


@numba.njit(cache=True)
def _crossover_inplace(pool, crossing, mask):
    """Uniform crossover of rows (0,1), (2,3), ... of ``pool``, in place.

    ``crossing`` [n_pairs] bool: pair k crosses. ``mask`` [n_pairs, bits] bool: the template
    string of each pair. Where the mask of a crossing pair is 1 the two parents' bits are
    exchanged. With an odd pool the last row is not touched.
    """
    for k in range(crossing.size):
        if crossing[k]:
            for j in range(pool.shape[1]):
                # XOR swap without a branch on the random mask bit (a mispredicted branch per
                # bit cost more than the rest of the operator)
                diff = (pool[2 * k, j] ^ pool[2 * k + 1, j]) & mask[k, j]
                pool[2 * k, j] ^= diff
                pool[2 * k + 1, j] ^= diff


@numba.njit(cache=True)
def _next_generation(genes, fitness, u, thresholds, m, c, rel_tol, elite):
    """The bookkeeping of one generation (see bookkeeping_step), unchecked.

    ``u``: this generation's uniforms, laid out as m roulette spins | m // 2 pair decisions |
    (m // 2) x bits crossover masks | m x bits mutation draws; ``thresholds``: the probability
    each of the non-spin draws is compared with. ``c`` <= 0: no scaling. ``elite``: indices of
    the rows copied unchanged in front (empty: none).
    """
    n_bits = genes.shape[1]
    n_pairs = m // 2
    f = fitness if c <= 0.0 else _scale_kernel(fitness, c, rel_tol)
    picks = _roulette(f, u[:m])
    n_elite = elite.size
    out = np.empty((n_elite + m, n_bits), dtype=np.bool_)
    for k in range(n_elite):
        out[k] = genes[elite[k]]
    pool = out[n_elite:]  # the mating pool, a view
    for k in range(m):
        pool[k] = genes[picks[k]]
    events = u[m:] < thresholds  # pair crosses | mask bit is 1 | bit flips
    s_mask = n_pairs
    s_mut = n_pairs + n_pairs * n_bits
    _crossover_inplace(pool, events[:n_pairs], events[s_mask:s_mut].reshape((n_pairs, n_bits)))
    flips = events[s_mut:].reshape((m, n_bits))
    for k in range(m):  # bit-flip mutation
        for j in range(n_bits):
            pool[k, j] ^= flips[k, j]
    return out


# --------------------------------------------------------------------------------------------
# (4) Fitness and (5) fitness scaling
# --------------------------------------------------------------------------------------------


def _fitness(
    costs: np.ndarray,
    ranked: np.ndarray,
    finite: Optional[np.ndarray],
    transform: FitnessTransform,
    eps: float,
) -> np.ndarray:
    """Unchecked core of :func:`cost_to_fitness`.

    ``ranked`` is costs with non-finite -> +inf; ``finite`` the finiteness mask, or None when
    every cost is finite.
    """
    if transform == "inverse":
        f = ranked + eps
        np.reciprocal(f, out=f)  # 1 / inf = 0: non-finite costs get the worst fitness 0
        return f
    if transform == "offset":
        if finite is None:
            c_max = _max_reduce(costs)
        else:
            c_max = np.max(costs, where=finite, initial=-np.inf)
        f = c_max - ranked  # -inf for non-finite costs
        np.maximum(f, 0.0, out=f)
        return f
    if finite is None:
        finite = np.ones(costs.shape, dtype=bool)
    assert callable(transform), transform  # the named transforms returned above
    f = np.array(transform(np.where(finite, costs, np.nan)), dtype=float)
    if f.shape != costs.shape:
        raise ValueError(f"fitness transform returned shape {f.shape}, expected {costs.shape}")
    f[~finite] = 0.0
    if not np.all(np.isfinite(f)) or np.any(f < 0.0):
        raise ValueError("fitness transform must return finite, non-negative values")
    return f


def cost_to_fitness(
    costs: np.ndarray, transform: FitnessTransform = "inverse", eps: float = 1e-12
) -> np.ndarray:
    """Turn costs to minimise (IAE, leg motion) into a non-negative fitness to maximise.

    ``"inverse"`` (default): f = 1 / (eps + cost); needs cost >= 0 (raises ``ValueError``
        on a negative finite cost). Independent of the rest of the generation.
    ``"offset"``: f = c_max - cost with c_max the largest finite cost of this generation, so
        the worst finite individual gets 0; works for any sign of cost.
    callable: ``transform(costs) -> fitness``, called with non-finite costs replaced by NaN;
        must return finite values >= 0.

    In every case a non-finite cost (NaN or +-inf from a diverged simulation) gets fitness 0,
    the worst possible, and never raises.
    """
    c = np.asarray(costs, dtype=float)
    if c.ndim != 1:
        raise ValueError(f"costs must be 1-D, got shape {c.shape}")
    finite = np.isfinite(c)
    ranked = np.where(finite, c, np.inf)
    if transform == "inverse" and c.size and ranked.min() < 0.0:
        raise ValueError("the 'inverse' fitness needs costs >= 0; use fitness='offset'")
    return _fitness(c, ranked, finite, transform, float(eps))


def _scaling_coefficients(f: np.ndarray, c: float) -> tuple[float, float, str, float]:
    """(a, b, case, f_min) of Goldberg's linear scaling, unchecked."""
    a, b, case, f_min = _scaling_kernel(f, c, _SCALING_REL_TOL)
    return float(a), float(b), _SCALING_CASES[case], float(f_min)


def linear_scaling_coefficients(fitness: np.ndarray, c: float = 2.0) -> tuple[float, float, str]:
    """Goldberg's linear scaling f' = a f + b (paper 3.1(5)); returns ``(a, b, case)``.

    ``case`` is
    ``"normal"`` when f_min > (C f_avg - f_max) / (C - 1): f'_avg = f_avg, f'_max = C f_avg,
        with d = f_max - f_avg, a = (C - 1) f_avg / d, b = f_avg (f_max - C f_avg) / d;
    ``"min_to_zero"`` otherwise (C f_avg would push f'_min below 0): f'_avg = f_avg and
        f'_min = 0, with d = f_avg - f_min, a = f_avg / d, b = -f_min f_avg / d;
    ``"equal"`` when f_max == f_avg (within 8 ulp of f_max): a = 1, b = 0.
    """
    f = np.asarray(fitness, dtype=float)
    if f.ndim != 1 or f.size == 0:
        raise ValueError("fitness must be a non-empty 1-D array")
    if not np.all(np.isfinite(f)) or np.any(f < 0.0):
        raise ValueError("fitness must be finite and >= 0")
    c = float(c)
    if not c > 1.0:
        raise ValueError(f"scaling factor C must be > 1, got {c}")
    return _scaling_coefficients(f, c)[:3]


def _scale(f: np.ndarray, c: float) -> np.ndarray:
    """Scaled fitness, unchecked (_scale_kernel). Same coefficients as
    linear_scaling_coefficients; "equal" returns ``f`` itself."""
    return _scale_kernel(f, c, _SCALING_REL_TOL)


def linear_scaling(fitness: np.ndarray, c: float = 2.0) -> np.ndarray:
    """Scaled fitness f' = a f + b (see :func:`linear_scaling_coefficients`), never < 0.

    This is exactly what the GA loop uses. The "min_to_zero" case is evaluated as
    a (f - f_min), which is exactly 0 at f_min; the "normal" case as a f + b, clipped at 0
    only where round-off made a value negative; "equal" returns the fitness unchanged.
    """
    linear_scaling_coefficients(fitness, c)  # validation
    return np.array(_scale(np.asarray(fitness, dtype=float), float(c)), copy=True)


# --------------------------------------------------------------------------------------------
# (6) Reproduction, (7) crossover, (8) mutation
# --------------------------------------------------------------------------------------------


def roulette_wheel_selection(fitness: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``n`` strings picked by the roulette wheel (paper 3.1(6)).

    p_i = f_i / sum f, q_i = p_1 + ... + p_i; each of ``n`` independent spins draws r in [0, 1)
    (``rng.random(n)``) and picks the i with q_{i-1} <= r < q_i. Needs f >= 0; a string with
    f = 0 is never picked. If every f is 0 the wheel has no area and the pick is uniform,
    i = floor(r n).
    """
    f = np.asarray(fitness, dtype=float)
    if f.ndim != 1 or f.size == 0:
        raise ValueError("fitness must be a non-empty 1-D array")
    if not np.all(np.isfinite(f)) or np.any(f < 0.0):
        raise ValueError("roulette wheel needs finite fitness >= 0")
    return _roulette(f, rng.random(int(n)))


def uniform_crossover(pool: np.ndarray, pc: float, rng: np.random.Generator) -> np.ndarray:
    """Uniform crossover of a mating pool (paper 3.1(7)); returns the children (a copy).

    Rows (0, 1), (2, 3), ... are pairs, in pool order. Each pair crosses with probability
    ``pc``; a crossing pair exchanges the bits where a random mask (each bit 1 with probability
    0.5) is 1. With an odd pool the last row passes through unchanged. Random numbers: one
    block ``u = rng.random(n_pairs * (1 + bits))``, first the pair decisions u < pc, then the
    masks u < 0.5 of every pair, whether it crosses or not (a fixed stream layout).
    """
    children = np.array(pool, dtype=bool, copy=True)
    if children.ndim != 2:
        raise ValueError("pool must be [n, bits]")
    n_pairs, n_bits = children.shape[0] // 2, children.shape[1]
    u = rng.random(n_pairs * (1 + n_bits))
    _crossover_inplace(children, u[:n_pairs] < pc, (u[n_pairs:] < 0.5).reshape(n_pairs, n_bits))
    return children


def bit_flip_mutation(genes: np.ndarray, pm: float, rng: np.random.Generator) -> np.ndarray:
    """Each bit flips independently with probability ``pm`` (paper 3.1(8)); returns a copy.

    Random numbers: ``u = rng.random(genes.shape)``; bit flips where u < pm.
    """
    out = np.array(genes, dtype=bool, copy=True)
    out ^= rng.random(out.shape) < pm
    return out


@functools.lru_cache(maxsize=64)
def _stepper(
    n_pop: int, n_bits: int, elitism: int, scaling_c: Optional[float], pc: float, pm: float
) -> "_Stepper":
    """Cached :class:`_Stepper` (its set-up is a noticeable part of a 10-generation run)."""
    return _Stepper(n_pop, n_bits, elitism, scaling_c, pc, pm)


def _stepper_for(n_pop: int, n_bits: int, settings: GASettings) -> "_Stepper":
    return _stepper(
        n_pop,
        n_bits,
        settings.elitism,
        None if settings.scaling_c is None else float(settings.scaling_c),
        float(settings.pc),
        float(settings.pm),
    )


class _Stepper:
    """:func:`bookkeeping_step` with the shape-dependent constants computed once."""

    __slots__ = ("n_elite", "m", "c", "n_draws", "thresholds", "no_elite")

    def __init__(
        self,
        n_pop: int,
        n_bits: int,
        elitism: int,
        scaling_c: Optional[float],
        pc: float,
        pm: float,
    ):
        self.n_elite = elitism
        self.m = m = n_pop - elitism  # children made by selection
        n_pairs = m // 2
        self.c = 0.0 if scaling_c is None else scaling_c  # 0: no scaling (_next_generation)
        # One block of uniforms per generation: m spins | n_pairs pair decisions |
        # n_pairs x bits crossover masks | m x bits mutation draws. All but the spins are
        # Bernoulli decisions u < p, made by one comparison against a threshold vector.
        n_mask, n_mut = n_pairs * n_bits, m * n_bits
        self.n_draws = m + n_pairs + n_mask + n_mut
        self.thresholds = np.repeat((pc, 0.5, pm), (n_pairs, n_mask, n_mut))
        self.thresholds.setflags(write=False)
        self.no_elite = np.empty(0, dtype=np.intp)

    def __call__(
        self,
        genes: np.ndarray,
        fitness: np.ndarray,
        rng: np.random.Generator,
        elite: Optional[np.ndarray],
    ) -> np.ndarray:
        u = rng.random(self.n_draws)
        if not self.n_elite:
            elite = self.no_elite
        elif elite is None:
            elite = np.argsort(-fitness, kind="stable")[: self.n_elite]
        return _next_generation(
            genes,
            fitness,
            u,
            self.thresholds,
            self.m,
            self.c,
            _SCALING_REL_TOL,
            np.asarray(elite, dtype=np.intp),
        )


def bookkeeping_step(
    genes: np.ndarray,
    fitness: np.ndarray,
    rng: np.random.Generator,
    settings: GASettings = GAIN_TUNING_SETTINGS,
    elite: Optional[np.ndarray] = None,
) -> np.ndarray:
    """Next generation from an evaluated one: scale -> select -> crossover -> mutate.

    ``genes`` ``[population, bits]`` bool, ``fitness`` ``[population]`` raw fitness >= 0 (from
    :func:`cost_to_fitness`). ``elite``: indices of the ``settings.elitism`` individuals copied
    unchanged into rows 0..n-1 of the result (:func:`run_ga` passes the lowest costs); when
    ``None`` and elitism > 0 the highest raw fitness is used. The other ``m = population - n``
    rows are the children of ``m`` roulette spins, paired in selection order (the spins are
    independent, so consecutive pairing is already a random mating), crossed and mutated.
    Elites are not mutated. ``genes`` is not modified.

    The same operator cores as :func:`roulette_wheel_selection`, :func:`uniform_crossover`
    and :func:`bit_flip_mutation` are used, but all random numbers of the step come from one
    ``rng.random`` call (fewer numpy calls), laid out as: m spins, m // 2 pair decisions,
    (m // 2) x bits crossover masks, m x bits mutation draws.
    """
    genes = np.asarray(genes, dtype=bool)
    fitness = np.asarray(fitness, dtype=float)
    if genes.ndim != 2 or fitness.shape != (genes.shape[0],):
        raise ValueError(
            f"need genes [n, bits] and fitness [n], got {genes.shape}, {fitness.shape}"
        )
    if genes.shape[0] != settings.population:
        raise ValueError(
            f"genes has {genes.shape[0]} rows, settings.population is {settings.population}"
        )
    # min >= 0 also rejects NaN; max finite rejects inf (two cheap reductions)
    if not (float(_min_reduce(fitness)) >= 0.0 and math.isfinite(float(_max_reduce(fitness)))):
        raise ValueError("fitness must be finite and >= 0 (see cost_to_fitness)")
    return _stepper_for(genes.shape[0], genes.shape[1], settings)(genes, fitness, rng, elite)
