"""Binary genetic algorithm of Chin & Chen (2007), section 3.1: numpy around compiled (numba)
operator cores.

This module is ROS-free and has no GA-library dependency: every operator the paper names is
written here so that its exact behaviour is known (and documented in docs/genetic-algorithm.md).

Paper vocabulary (section 3.1, items 1-9) and where it lives here:

(1) Encoding / (3) Decoding  -> :class:`VariableSpec`, :class:`GenomeLayout`
    Each variable is a binary string of ``L`` bits, most significant bit first; the integer
    value ``b`` of the string maps linearly onto the search range:
    ``P = Pmin + (Pmax - Pmin) * b / (2^L - 1)``.
(2) Population size          -> :attr:`GASettings.population`
(4) Fitness                  -> :func:`cost_to_fitness` (the paper's indices IAE and leg motion
    are costs to minimise; roulette selection needs a non-negative fitness to maximise)
(5) Fitness scaling          -> :func:`linear_scaling` (Goldberg's linear scaling)
(6) Reproduction             -> :func:`roulette_wheel_selection`
(7) Crossover                -> :func:`uniform_crossover` (pairwise, rate Pc, random mask)
(8) Mutation                 -> :func:`bit_flip_mutation` (each bit, rate Pm)
(9) Maximum generation       -> :attr:`GASettings.generations`, plus the paper's "other
    criterion", the appearance of a string with the required fitness
    (:attr:`GASettings.target_cost`), and a cancel hook (the callback of :func:`run_ga`).

Defaults are those of Tables 2, 4 and 6 (gain configuration: 20 bits per gain, population 40,
60 generations, Pc 0.85, Pm 0.006); :data:`ALLOCATION_SETTINGS` and :data:`ALLOCATION_LAYOUT`
are Table 8 (mu_x, mu_y: 10 bits each in 0..1, population 20, 10 generations).

Genes are a ``bool`` array shaped ``[population, total_bits]``. The cost function is called
once per generation with the whole decoded population ``[population, n_vars]``. The operator
cores (decoding, scaling, roulette, crossover, mutation, ``_next_generation``) are compiled
functions called by the one compiled generational loop (``_evolve``), which :func:`run_ga`
runs around a Python cost and :func:`evolve_compiled` around the compiled allocation
objective.
"""

from __future__ import annotations

import enum
import functools
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable, Optional, Sequence, Union

import numba
import numpy as np

from hybrid_mt_ga.objective import population_objective

__all__ = [
    "MAX_BITS_PER_VARIABLE",
    "MIN_STEP_IN_ULPS",
    "VariableSpec",
    "GenomeLayout",
    "GASettings",
    "GAIN_TUNING_SETTINGS",
    "ALLOCATION_SETTINGS",
    "ALLOCATION_LAYOUT",
    "PAPER_GAIN_BITS",
    "StopReason",
    "GenerationRecord",
    "GAResult",
    "cost_to_fitness",
    "linear_scaling_coefficients",
    "linear_scaling",
    "roulette_wheel_selection",
    "uniform_crossover",
    "bit_flip_mutation",
    "bookkeeping_step",
    "run_ga",
    "evolve_compiled",
]

#: Largest string length per variable (the paper uses 20 and 10). The integer value ``b`` is
#: accumulated in float64, exact far beyond this; the limit keeps encode() exact (see below).
MAX_BITS_PER_VARIABLE = 40

#: The lattice step must be at least this many float64 spacings of max(|Pmin|, |Pmax|), so that
#: distinct strings decode to distinct values and encode(decode(g)) == g holds exactly.
MIN_STEP_IN_ULPS = 8.0

#: String bits per gain in Tables 2, 4 and 6.
PAPER_GAIN_BITS = 20

#: Two fitness values closer than this (relative to f_max) count as equal in the scaling.
_SCALING_REL_TOL = 8.0 * np.finfo(float).eps

# Bound ufunc reductions: a little less call overhead than the ndarray methods in the loop.
_max_reduce = np.maximum.reduce
_min_reduce = np.minimum.reduce


# --------------------------------------------------------------------------------------------
# Compiled operator cores
#
# The one implementation of decoding, scaling, selection, crossover and mutation, compiled:
# the one generational loop (_evolve, below) calls them, around a Python cost (run_ga: the gain
# tuner) or the compiled allocation objective (evolve_compiled).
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
    r = a[lo:lo + 8].copy()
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
    los = np.empty(128, dtype=np.int64)   # ranges still to do: start, length, expanded?
    ns = np.empty(128, dtype=np.int64)
    expanded = np.empty(128, dtype=np.bool_)
    sums = np.empty(128)                  # sums of finished ranges, left before right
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


@numba.njit(cache=True)
def _decode_kernel(genes, weights, step, lower, add_lower, end_fix, upper, max_code):
    """Physical values [n, n_vars] of a bool gene matrix, unchecked (GenomeLayout._decode)."""
    n, n_bits = genes.shape
    n_vars = weights.shape[1]
    values = np.empty((n, n_vars))
    for k in range(n):
        for j in range(n_vars):
            b = 0.0  # integer value of the string: a sum of powers of 2, exact in any order
            for i in range(n_bits):
                b += weights[i, j] * genes[k, i]  # no branch on the random bit
            v = b * step[j]
            if add_lower:
                v += lower[j]
            if end_fix[j]:
                v = upper[j] if b == max_code[j] else min(v, upper[j])
            values[k, j] = v
    return values


# --------------------------------------------------------------------------------------------
# (1) Encoding and (3) decoding
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class VariableSpec:
    """One searched parameter: its name, string length ``bits`` and range ``[lower, upper]``."""

    name: str
    bits: int
    lower: float
    upper: float

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError("VariableSpec.name must be a non-empty string")
        if isinstance(self.bits, bool) or int(self.bits) != self.bits:
            raise ValueError(f"{self.name}: bits must be an integer, got {self.bits!r}")
        if not 1 <= int(self.bits) <= MAX_BITS_PER_VARIABLE:
            raise ValueError(
                f"{self.name}: bits must be in 1..{MAX_BITS_PER_VARIABLE}, got {self.bits}")
        lower, upper = float(self.lower), float(self.upper)
        if not (math.isfinite(lower) and math.isfinite(upper)):
            raise ValueError(f"{self.name}: range must be finite, got [{lower}, {upper}]")
        if not lower < upper:
            raise ValueError(f"{self.name}: need lower < upper, got [{lower}, {upper}]")
        if not math.isfinite(upper - lower):
            raise ValueError(f"{self.name}: upper - lower overflows, got [{lower}, {upper}]")
        ulp = float(np.spacing(max(abs(lower), abs(upper))))
        if (upper - lower) / ((1 << int(self.bits)) - 1) < MIN_STEP_IN_ULPS * ulp:
            raise ValueError(
                f"{self.name}: {self.bits} bits over [{lower}, {upper}] is finer than float64 "
                f"can represent (step below {MIN_STEP_IN_ULPS:g} ulp); use fewer bits")
        object.__setattr__(self, "bits", int(self.bits))
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)

    @property
    def max_code(self) -> int:
        """Largest integer value of the string, ``2^L - 1``."""
        return (1 << self.bits) - 1

    @property
    def resolution(self) -> float:
        """Lattice step ``(Pmax - Pmin) / (2^L - 1)``."""
        return (self.upper - self.lower) / self.max_code


def _exact_end_step(lower: float, upper: float, max_code: float) -> Optional[float]:
    """A step within a few ulps of (upper - lower) / max_code with
    fl(lower + fl(step * max_code)) == upper, or None."""
    base = (upper - lower) / max_code
    candidates = [base]
    up = down = base
    for _ in range(8):
        up = float(np.nextafter(up, np.inf))
        down = float(np.nextafter(down, -np.inf))
        candidates += [up, down]
    for step in candidates:
        if step > 0.0 and lower + step * max_code == upper:
            return step
    return None


class GenomeLayout:
    """Concatenation of the variables' binary strings into one chromosome.

    Variable ``j`` occupies columns ``slices[j]`` of the gene array, in the order given.
    Within a variable the bits are most significant first: column ``slices[j].start`` carries
    weight ``2^(L-1)`` and the last column weight 1.
    """

    def __init__(self, variables: Iterable[VariableSpec]):
        self.variables: tuple[VariableSpec, ...] = tuple(variables)
        if not self.variables:
            raise ValueError("GenomeLayout needs at least one variable")
        for v in self.variables:
            if not isinstance(v, VariableSpec):
                raise TypeError(f"expected VariableSpec, got {type(v).__name__}")
        self.names: tuple[str, ...] = tuple(v.name for v in self.variables)
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"variable names must be unique, got {self.names}")
        self.bits: tuple[int, ...] = tuple(v.bits for v in self.variables)
        self.n_vars: int = len(self.variables)
        self.total_bits: int = int(sum(self.bits))

        offsets = np.concatenate(([0], np.cumsum(self.bits)))
        self.slices: tuple[slice, ...] = tuple(
            slice(int(offsets[j]), int(offsets[j + 1])) for j in range(self.n_vars))

        self.lower = np.array([v.lower for v in self.variables], dtype=float)
        self.upper = np.array([v.upper for v in self.variables], dtype=float)
        self.span = self.upper - self.lower
        self.max_code = np.array([float(v.max_code) for v in self.variables])

        # Weights matrix: integer value b = genes @ weights (exact in float64, see MAX_BITS).
        weights = np.zeros((self.total_bits, self.n_vars))
        for j, (sl, nbits) in enumerate(zip(self.slices, self.bits)):
            weights[sl, j] = 2.0 ** np.arange(nbits - 1, -1, -1)
        weights.setflags(write=False)
        self._weights = weights
        self._shifts = tuple(np.arange(nbits - 1, -1, -1, dtype=np.int64) for nbits in self.bits)

        # Decoding computes P = Pmin + step * b with step = (Pmax - Pmin) / (2^L - 1). b = 0
        # gives Pmin exactly. step is nudged by at most a few ulps here so that
        # fl(Pmin + fl(step * M)) == Pmax: then all ones gives Pmax exactly and, rounding being
        # monotone, no b overshoots Pmax. Where no nudge works (e.g. Pmax tiny next to |Pmin|)
        # the variable gets an explicit end fix in _decode instead.
        steps, end_fix = [], []
        for j in range(self.n_vars):
            step = _exact_end_step(self.lower[j], self.upper[j], self.max_code[j])
            if step is None:
                step = self.span[j] / self.max_code[j]
                end_fix.append(j)
            steps.append(step)
        self.step = np.array(steps)
        self._end_fix = tuple(end_fix)
        self._end_fix_mask = np.isin(np.arange(self.n_vars), end_fix)
        self._add_lower = bool(np.any(self.lower != 0.0))
        for arr in (self.lower, self.upper, self.span, self.max_code, self.step, self._end_fix_mask):
            arr.setflags(write=False)

    @classmethod
    def uniform(cls, names: Sequence[str], bits: int,
                lower: Union[float, Sequence[float]],
                upper: Union[float, Sequence[float]]) -> "GenomeLayout":
        """Layout with the same string length for every variable (as in Tables 2-8)."""
        n = len(names)
        lows = np.broadcast_to(np.asarray(lower, dtype=float), (n,))
        ups = np.broadcast_to(np.asarray(upper, dtype=float), (n,))
        return cls(VariableSpec(nm, bits, lo, up) for nm, lo, up in zip(names, lows, ups))

    def __repr__(self) -> str:
        inner = ", ".join(f"{v.name}:{v.bits}b[{v.lower:g},{v.upper:g}]" for v in self.variables)
        return f"GenomeLayout({inner})"

    # -- decoding ------------------------------------------------------------------------
    def _as_gene_matrix(self, genes: np.ndarray) -> tuple[np.ndarray, bool]:
        g = np.asarray(genes)
        if g.ndim not in (1, 2) or g.shape[-1] != self.total_bits:
            raise ValueError(
                f"genes must be shaped [..., {self.total_bits}], got {g.shape}")
        if g.dtype != np.bool_:
            if not np.all((g == 0) | (g == 1)):
                raise ValueError("genes must contain only 0 and 1")
            g = g.astype(bool)
        return np.atleast_2d(g), g.ndim == 1

    def decode_integers(self, genes: np.ndarray) -> np.ndarray:
        """Integer value ``b`` of each variable's string, shape ``[population, n_vars]``."""
        g, single = self._as_gene_matrix(genes)
        b = (g @ self._weights).astype(np.int64)
        return b[0] if single else b

    def decode(self, genes: np.ndarray) -> np.ndarray:
        """Physical values ``P = Pmin + (Pmax - Pmin) * b / (2^L - 1)``.

        ``genes`` is ``[population, total_bits]`` (or one chromosome ``[total_bits]``); the
        result is ``[population, n_vars]`` (or ``[n_vars]``). All zeros decode to ``Pmin`` and
        all ones to ``Pmax``, exactly; every value lies in ``[Pmin, Pmax]``. Evaluated as
        ``Pmin + step * b`` with ``step`` = (Pmax - Pmin) / (2^L - 1) to within a few ulps
        (see :attr:`step`).
        """
        g, single = self._as_gene_matrix(genes)
        values = self._decode(g)
        return values[0] if single else values

    def _decode(self, genes: np.ndarray) -> np.ndarray:
        """Unchecked decode of a ``bool`` matrix (used inside the GA loop)."""
        return _decode_kernel(genes, *self.kernel_arguments())

    def kernel_arguments(self) -> tuple:
        """The layout as _decode_kernel takes it after the genes (for compiled GA loops)."""
        return (self._weights, self.step, self.lower, self._add_lower, self._end_fix_mask,
                self.upper, self.max_code)

    # -- encoding ------------------------------------------------------------------------
    def encode(self, values: np.ndarray) -> np.ndarray:
        """Chromosome(s) of the lattice point nearest to ``values``.

        ``values`` is ``[n_vars]`` or ``[population, n_vars]``; values outside a range are
        clipped to it first. Used for seeding a population and in tests.
        """
        v = np.asarray(values, dtype=float)
        if v.ndim not in (1, 2) or v.shape[-1] != self.n_vars:
            raise ValueError(f"values must be shaped [..., {self.n_vars}], got {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError("values to encode must be finite")
        single = v.ndim == 1
        v2 = np.atleast_2d(v)
        codes = np.rint((v2 - self.lower) / self.span * self.max_code)
        codes = np.clip(codes, 0.0, self.max_code).astype(np.int64)
        genes = np.empty((v2.shape[0], self.total_bits), dtype=bool)
        for j, (sl, shifts) in enumerate(zip(self.slices, self._shifts)):
            genes[:, sl] = (codes[:, j, None] >> shifts) & 1
        return genes[0] if single else genes

    def random_genes(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` chromosomes of independent fair random bits (``rng.random(...) < 0.5``)."""
        return rng.random((int(n), self.total_bits)) < 0.5

    def as_dict(self, values: np.ndarray) -> dict[str, float]:
        """``{name: value}`` of one decoded individual."""
        v = np.asarray(values, dtype=float).reshape(self.n_vars)
        return {name: float(x) for name, x in zip(self.names, v)}


# --------------------------------------------------------------------------------------------
# Settings
# --------------------------------------------------------------------------------------------

FitnessTransform = Union[str, Callable[[np.ndarray], np.ndarray]]


@dataclass(frozen=True)
class GASettings:
    """Parameters of one GA run. Defaults: Tables 2, 4 and 6 of the paper.

    population, generations: population size and maximum generation count. ``generations``
        counts evaluated populations, the random initial population being generation 0, so a
        run evaluates at most ``population * generations`` individuals.
    pc, pm: crossover rate (per pair) and mutation rate (per bit).
    scaling_c: Goldberg's scaling factor C (f'_max = C f_avg), > 1; ``None`` disables scaling
        and the roulette sees the raw fitness.
    elitism: 0 is the paper's GA (no elite). n > 0 copies the n lowest-cost individuals
        unchanged into the next generation (they are also used as parents as usual).
    target_cost: stop as soon as the best cost seen is <= target_cost (paper 3.1(9), "the
        appearance of the string with the required fitness"). ``None``: no target.
    seed: seed of ``np.random.default_rng`` when :func:`run_ga` gets no generator. The default 0
        makes runs reproducible by default; pass ``None`` for fresh OS entropy.
    fitness: cost -> fitness transform, ``"inverse"`` (default), ``"offset"`` or a callable;
        see :func:`cost_to_fitness`.
    fitness_eps: the eps of the ``"inverse"`` transform 1 / (eps + cost).
    """

    population: int = 40
    generations: int = 60
    pc: float = 0.85
    pm: float = 0.006
    scaling_c: Optional[float] = 2.0
    elitism: int = 0
    target_cost: Optional[float] = None
    seed: Optional[int] = 0
    fitness: FitnessTransform = "inverse"
    fitness_eps: float = 1e-12

    def __post_init__(self) -> None:
        def is_int(x: object) -> bool:
            return isinstance(x, (int, np.integer)) and not isinstance(x, bool)

        if not is_int(self.population) or self.population < 2:
            raise ValueError(f"population must be an integer >= 2, got {self.population!r}")
        if not is_int(self.generations) or self.generations < 1:
            raise ValueError(f"generations must be an integer >= 1, got {self.generations!r}")
        for name in ("pc", "pm"):
            p = getattr(self, name)
            if not (isinstance(p, (int, float, np.floating)) and 0.0 <= float(p) <= 1.0):
                raise ValueError(f"{name} must be a probability in [0, 1], got {p!r}")
        if self.scaling_c is not None and not (
                math.isfinite(float(self.scaling_c)) and float(self.scaling_c) > 1.0):
            raise ValueError(f"scaling_c must be > 1 (or None), got {self.scaling_c!r}")
        if not is_int(self.elitism) or not 0 <= self.elitism < self.population:
            raise ValueError(
                f"elitism must be an integer in [0, population), got {self.elitism!r}")
        if self.target_cost is not None and math.isnan(float(self.target_cost)):
            raise ValueError("target_cost must not be NaN")
        if isinstance(self.fitness, str):
            if self.fitness not in ("inverse", "offset"):
                raise ValueError(
                    f"fitness must be 'inverse', 'offset' or a callable, got {self.fitness!r}")
        elif not callable(self.fitness):
            raise ValueError("fitness must be 'inverse', 'offset' or a callable")
        if not (math.isfinite(float(self.fitness_eps)) and float(self.fitness_eps) > 0.0):
            raise ValueError(f"fitness_eps must be finite and > 0, got {self.fitness_eps!r}")


#: Tables 2, 4, 6: gain configuration (use with 20-bit variables, :data:`PAPER_GAIN_BITS`).
GAIN_TUNING_SETTINGS = GASettings()

#: Table 8: online motion allocation.
ALLOCATION_SETTINGS = GASettings(population=20, generations=10, pc=0.85, pm=0.006)

#: Table 8: mu_x, mu_y, 10 bits each, range 0-1.
ALLOCATION_LAYOUT = GenomeLayout.uniform(("mu_x", "mu_y"), 10, 0.0, 1.0)


# --------------------------------------------------------------------------------------------
# (4) Fitness and (5) fitness scaling
# --------------------------------------------------------------------------------------------


def _fitness(costs: np.ndarray, ranked: np.ndarray, finite: Optional[np.ndarray],
             transform: FitnessTransform, eps: float) -> np.ndarray:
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
    f = np.array(transform(np.where(finite, costs, np.nan)), dtype=float)
    if f.shape != costs.shape:
        raise ValueError(f"fitness transform returned shape {f.shape}, expected {costs.shape}")
    f[~finite] = 0.0
    if not np.all(np.isfinite(f)) or np.any(f < 0.0):
        raise ValueError("fitness transform must return finite, non-negative values")
    return f


def cost_to_fitness(costs: np.ndarray, transform: FitnessTransform = "inverse",
                    eps: float = 1e-12) -> np.ndarray:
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


def roulette_wheel_selection(fitness: np.ndarray, n: int,
                             rng: np.random.Generator) -> np.ndarray:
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
def _stepper(n_pop: int, n_bits: int, elitism: int, scaling_c: Optional[float], pc: float,
             pm: float) -> "_Stepper":
    """Cached :class:`_Stepper` (its set-up is a noticeable part of a 10-generation run)."""
    return _Stepper(n_pop, n_bits, elitism, scaling_c, pc, pm)


def _stepper_for(n_pop: int, n_bits: int, settings: GASettings) -> "_Stepper":
    return _stepper(n_pop, n_bits, settings.elitism,
                    None if settings.scaling_c is None else float(settings.scaling_c),
                    float(settings.pc), float(settings.pm))


class _Stepper:
    """:func:`bookkeeping_step` with the shape-dependent constants computed once."""

    __slots__ = ("n_elite", "m", "c", "n_draws", "thresholds", "no_elite")

    def __init__(self, n_pop: int, n_bits: int, elitism: int, scaling_c: Optional[float],
                 pc: float, pm: float):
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

    def __call__(self, genes: np.ndarray, fitness: np.ndarray, rng: np.random.Generator,
                 elite: Optional[np.ndarray]) -> np.ndarray:
        u = rng.random(self.n_draws)
        if not self.n_elite:
            elite = self.no_elite
        elif elite is None:
            elite = np.argsort(-fitness, kind="stable")[:self.n_elite]
        return _next_generation(genes, fitness, u, self.thresholds, self.m, self.c,
                                _SCALING_REL_TOL, np.asarray(elite, dtype=np.intp))


def bookkeeping_step(genes: np.ndarray, fitness: np.ndarray, rng: np.random.Generator,
                     settings: GASettings = GAIN_TUNING_SETTINGS,
                     elite: Optional[np.ndarray] = None) -> np.ndarray:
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
        raise ValueError(f"need genes [n, bits] and fitness [n], got {genes.shape}, "
                         f"{fitness.shape}")
    if genes.shape[0] != settings.population:
        raise ValueError(f"genes has {genes.shape[0]} rows, settings.population is "
                         f"{settings.population}")
    # min >= 0 also rejects NaN; max finite rejects inf (two cheap reductions)
    if not (float(_min_reduce(fitness)) >= 0.0 and math.isfinite(float(_max_reduce(fitness)))):
        raise ValueError("fitness must be finite and >= 0 (see cost_to_fitness)")
    return _stepper_for(genes.shape[0], genes.shape[1], settings)(genes, fitness, rng, elite)


# --------------------------------------------------------------------------------------------
# The GA loop
# --------------------------------------------------------------------------------------------


class StopReason(str, enum.Enum):
    """Why :func:`run_ga` stopped."""

    MAX_GENERATIONS = "max_generations"
    TARGET_REACHED = "target_reached"
    CANCELLED = "cancelled"


@dataclass(slots=True, eq=False)
class GenerationRecord:
    """History entry of one evaluated generation (also passed to the callback).

    best_cost: lowest cost of this generation (inf if no cost was finite).
    mean_cost: mean of the finite costs of this generation (NaN if none was finite).
    n_finite: how many costs were finite.
    best_values, best_genes: the generation's best individual (the first one if no finite cost).
    best_cost_so_far: lowest cost seen in this and all earlier generations.
    evaluations: individuals evaluated so far, this generation included.
    """

    generation: int
    best_cost: float
    mean_cost: float
    n_finite: int
    best_values: np.ndarray
    best_genes: np.ndarray
    best_cost_so_far: float
    evaluations: int


@dataclass(eq=False)
class GAResult:
    """Outcome of :func:`run_ga`. The best ever seen is reported even without elitism.

    best_values [n_vars], best_cost, best_genes [total_bits]: the lowest-cost individual seen
        in any generation (the first one found if several tie); best_generation: where.
        If no finite cost was ever seen, best_cost is inf and best_* is the first individual
        of generation 0.
    stop_reason: max generations, target reached or cancelled (callback returned False).
    evaluations: individuals evaluated (population x generations evaluated).
    generations: generations evaluated (len(history)).
    history: one :class:`GenerationRecord` per evaluated generation.
    final_genes: the last evaluated population.
    wall_time: seconds spent in :func:`run_ga`, cost evaluations included.
    names: the layout's variable names (for :meth:`best_dict`).
    """

    best_values: np.ndarray
    best_cost: float
    best_genes: np.ndarray
    best_generation: int
    stop_reason: StopReason
    evaluations: int
    generations: int
    history: list[GenerationRecord]
    final_genes: np.ndarray
    wall_time: float
    names: tuple[str, ...] = field(default=())

    def best_dict(self) -> dict[str, float]:
        """``{variable name: best value}``."""
        return {n: float(v) for n, v in zip(self.names, self.best_values)}

    @property
    def best_costs(self) -> np.ndarray:
        """Per-generation best cost, ``[generations]``."""
        return np.array([h.best_cost for h in self.history])

    @property
    def mean_costs(self) -> np.ndarray:
        """Per-generation mean of the finite costs, ``[generations]``."""
        return np.array([h.mean_cost for h in self.history])


CostFunction = Callable[[np.ndarray], np.ndarray]
Callback = Callable[[int, GenerationRecord], Optional[bool]]


#: What _evolve evaluates: a Python cost function (through objmode: the tuner's simulator) or
#: the allocation objective (objective.population_objective, without leaving machine code).
#: A code and not a function argument because numba does not cache a kernel that takes a
#: jitted function as an argument (measured: it recompiled the loop, ~7 s, in every process).
OBJECTIVE_PYTHON, OBJECTIVE_ALLOCATION = 0, 1
_FITNESS_CODES = {"inverse": 0, "offset": 1}
_STOP_REASONS = (StopReason.MAX_GENERATIONS, StopReason.TARGET_REACHED, StopReason.CANCELLED)

#: The Python side of the runs in progress (cost function, callback, fitness transform,
#: history), by slot: objmode code reaches Python objects through module globals only.
_PYTHON_RUNS: dict[int, "_PythonRun"] = {}


class _PythonRun:
    __slots__ = ("cost_fn", "callback", "transform", "layout", "history", "n_pop")

    def __init__(self, cost_fn, callback, transform, layout, n_pop):
        self.cost_fn, self.callback, self.transform = cost_fn, callback, transform
        self.layout, self.n_pop, self.history = layout, n_pop, []


def _python_cost(slot: int, values: np.ndarray) -> np.ndarray:
    run = _PYTHON_RUNS[slot]
    costs = np.asarray(run.cost_fn(values), dtype=float)
    if costs.shape != (run.n_pop,):
        costs = costs.reshape(-1)
        if costs.shape != (run.n_pop,):
            raise ValueError(f"cost_fn must return {run.n_pop} costs, got shape {costs.shape}")
    return np.ascontiguousarray(costs)


def _python_record(slot, generation, gen_best, mean_cost, n_finite, values, genes, best_so_far,
                   evaluations) -> bool:
    run = _PYTHON_RUNS[slot]
    record = GenerationRecord(int(generation), float(gen_best), float(mean_cost), int(n_finite),
                              values.copy(), genes.copy(), float(best_so_far), int(evaluations))
    run.history.append(record)
    return True if run.callback is None else run.callback(int(generation), record) is not False


def _python_fitness(slot: int, costs: np.ndarray, finite: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(_fitness(costs, np.where(finite, costs, np.inf), finite,
                                         _PYTHON_RUNS[slot].transform, 0.0))


# Each Python call in its own small function: objmode blocks inside _evolve's loop (with its
# breaks) made numba emit invalid LLVM ("Instruction does not dominate all uses").
@numba.njit(cache=True)
def _objmode_cost(slot, values):
    with numba.objmode(costs="float64[::1]"):
        costs = _python_cost(slot, values)
    return costs


@numba.njit(cache=True)
def _objmode_record(slot, generation, gen_best, mean_cost, n_finite, values, genes, best_so_far,
                    evaluations):
    with numba.objmode(proceed="boolean"):
        proceed = _python_record(slot, generation, gen_best, mean_cost, n_finite, values, genes,
                                 best_so_far, evaluations)
    return proceed


@numba.njit(cache=True)
def _objmode_fitness(slot, costs, finite):
    with numba.objmode(fitness="float64[::1]"):
        fitness = _python_fitness(slot, costs, finite)
    return fitness


@numba.njit(cache=True)
def _evolve(objective, slot, params, rng, generations, n_pop, layout_args, fitness_code, eps,
            has_target, target, n_elite, thresholds, m, c, rel_tol):
    """The paper's generational loop (section 3.1), the one implementation: random generation
    0; per generation decode, evaluate (``objective``), rank (non-finite costs last), keep the
    best ever seen, stop on the target, a cancel or the last generation, else fitness, scale,
    select, cross and mutate (_next_generation). Python runs (OBJECTIVE_PYTHON) record each
    generation and hear the callback through ``_python_record``.

    Returns (best values, best cost, best genes, generation of the best, stop code into
    _STOP_REASONS, generations evaluated, last genes).
    """
    weights = layout_args[0]
    n_bits = weights.shape[0]
    genes = rng.random(n_pop * n_bits).reshape((n_pop, n_bits)) < 0.5
    costs = np.empty(n_pop)
    ranked = np.empty(n_pop)
    finite = np.empty(n_pop, dtype=np.bool_)
    no_elite = np.empty(0, dtype=np.intp)
    best_values = np.zeros(weights.shape[1])
    best_genes = genes[0].copy()
    best_cost = np.inf
    best_generation = 0
    stop = 0
    evaluated = 0
    for generation in range(generations):
        values = _decode_kernel(genes, *layout_args)
        if objective == 1:
            population_objective(values, params, costs)
        else:
            costs = _objmode_cost(slot, values)
        evaluated += 1
        total = _pairwise_sum(costs)
        all_finite = np.isfinite(total)  # every cost finite (the usual case)
        n_finite = n_pop
        for k in range(n_pop):
            finite[k] = all_finite or np.isfinite(costs[k])
            ranked[k] = costs[k] if finite[k] else np.inf
        if all_finite:
            mean_cost = total / n_pop
        else:
            kept = costs[finite]
            n_finite = kept.size
            mean_cost = _pairwise_sum(kept) / n_finite if n_finite else np.nan
        i_best = np.argmin(ranked)
        gen_best = ranked[i_best]
        if fitness_code == 0 and gen_best < 0.0:
            raise ValueError("a cost < 0: the 'inverse' fitness needs costs >= 0; use "
                             "GASettings(fitness='offset')")
        if generation == 0 or gen_best < best_cost:
            best_cost, best_generation = gen_best, generation
            best_values[:] = values[i_best]
            best_genes[:] = genes[i_best]
        proceed = True
        if objective == 0:
            gen_values, gen_genes = values[i_best], genes[i_best]
            proceed = _objmode_record(slot, generation, gen_best, mean_cost, n_finite,
                                      gen_values, gen_genes, best_cost, evaluated * n_pop)
        if has_target and best_cost <= target:
            stop = 1
            break
        if not proceed:
            stop = 2
            break
        if generation == generations - 1:
            break
        if fitness_code == 0:
            fitness = 1.0 / (ranked + eps)  # 1 / inf = 0: non-finite costs get fitness 0
        elif fitness_code == 1:
            c_max = -np.inf
            for k in range(n_pop):
                if finite[k] and costs[k] > c_max:
                    c_max = costs[k]
            fitness = np.maximum(c_max - ranked, 0.0)
        else:
            fitness = _objmode_fitness(slot, costs, finite)
        elite = np.argsort(ranked, kind="mergesort")[:n_elite] if n_elite else no_elite
        genes = _next_generation(genes, fitness, rng.random(thresholds.size + m), thresholds,
                                 m, c, rel_tol, elite)
    return best_values, best_cost, best_genes, best_generation, stop, evaluated, genes


def evolve_compiled(objective: int, params: np.ndarray, layout: GenomeLayout,
                    settings: GASettings, rng: np.random.Generator):
    """_evolve around a compiled objective (no history, no callback): (best values, best cost,
    generation of the best, evaluations). For the online allocation, where a Python loop around
    the generations was most of the 0.3 ms budget."""
    if settings.fitness not in _FITNESS_CODES:
        raise ValueError("a compiled objective needs the 'inverse' or 'offset' fitness")
    step = _stepper_for(settings.population, layout.total_bits, settings)
    has_target = settings.target_cost is not None
    values, cost, _, best_generation, _, evaluated, _ = _evolve(
        objective, -1, params, rng, settings.generations, settings.population,
        layout.kernel_arguments(), _FITNESS_CODES[settings.fitness], float(settings.fitness_eps),
        has_target, float(settings.target_cost) if has_target else 0.0, settings.elitism,
        step.thresholds, step.m, step.c, _SCALING_REL_TOL)
    return values, float(cost), int(best_generation), int(evaluated) * settings.population


def run_ga(cost_fn: CostFunction, layout: GenomeLayout,
           settings: GASettings = GAIN_TUNING_SETTINGS,
           rng: Optional[np.random.Generator] = None,
           callback: Optional[Callback] = None) -> GAResult:
    """Minimise ``cost_fn`` over ``layout`` with the paper's GA (section 3.1; the loop is
    ``_evolve``).

    ``cost_fn(values)`` gets the whole decoded population ``[population, n_vars]`` and returns
    ``[population]`` costs; NaN/inf costs are allowed and get the worst fitness 0.
    ``rng``: generator to use (default ``np.random.default_rng(settings.seed)``).
    ``callback(generation, record)`` is called after each evaluated generation; returning
    ``False`` (exactly; ``None`` continues) cancels the run.

    Generation 0 is a population of fair random bits. Per generation: evaluate, record the
    history entry, call the callback, check the stop criteria (target reached, then cancelled,
    then maximum generation), then scale, select, crossover and mutate (as
    :func:`bookkeeping_step`) to make the next population.
    """
    if not isinstance(layout, GenomeLayout):
        raise TypeError("layout must be a GenomeLayout")
    if not isinstance(settings, GASettings):
        raise TypeError("settings must be a GASettings")
    if rng is None:
        rng = np.random.default_rng(settings.seed)
    t_start = time.perf_counter()
    n_pop = settings.population
    step = _stepper_for(n_pop, layout.total_bits, settings)
    has_target = settings.target_cost is not None
    slot = max(_PYTHON_RUNS, default=-1) + 1
    run = _PythonRun(cost_fn, callback, settings.fitness, layout, n_pop)
    _PYTHON_RUNS[slot] = run
    try:
        values, cost, genes, best_generation, stop, evaluated, final = _evolve(
            OBJECTIVE_PYTHON, slot, np.empty(0), rng, settings.generations, n_pop,
            layout.kernel_arguments(), _FITNESS_CODES.get(settings.fitness, 2)
            if isinstance(settings.fitness, str) else 2, float(settings.fitness_eps),
            has_target, float(settings.target_cost) if has_target else 0.0, settings.elitism,
            step.thresholds, step.m, step.c, _SCALING_REL_TOL)
    finally:
        del _PYTHON_RUNS[slot]
    return GAResult(best_values=values, best_cost=float(cost), best_genes=genes,
                    best_generation=int(best_generation), stop_reason=_STOP_REASONS[stop],
                    evaluations=int(evaluated) * n_pop, generations=len(run.history),
                    history=run.history, final_genes=final,
                    wall_time=time.perf_counter() - t_start, names=layout.names)
