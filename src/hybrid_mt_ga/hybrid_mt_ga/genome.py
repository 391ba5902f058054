"""The genome of the paper's GA (Chin & Chen 2007, section 3.1, items 1-3 and 9): how the
searched parameters are encoded as bit strings and decoded (:class:`VariableSpec`,
:class:`GenomeLayout`, the compiled ``_decode_kernel``), and the run parameters
(:class:`GASettings`, the settings and layouts of Tables 2-8).

(1) Encoding / (3) decoding: each variable is a binary string of ``L`` bits, most significant
bit first; the integer value ``b`` of the string maps linearly onto the search range,
``P = Pmin + (Pmax - Pmin) * b / (2^L - 1)``. Genes are a ``bool`` array shaped
``[population, total_bits]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterable, Optional, Sequence, Union

import numba
import numpy as np

__all__ = [
    "MAX_BITS_PER_VARIABLE",
    "MIN_STEP_IN_ULPS",
    "PAPER_GAIN_BITS",
    "VariableSpec",
    "GenomeLayout",
    "FitnessTransform",
    "GASettings",
    "GAIN_TUNING_SETTINGS",
    "ALLOCATION_SETTINGS",
    "ALLOCATION_LAYOUT",
]

#: Largest string length per variable (the paper uses 20 and 10). The integer value ``b`` is
#: accumulated in float64, exact far beyond this; the limit keeps encode() exact (see below).
MAX_BITS_PER_VARIABLE = 40

#: The lattice step must be at least this many float64 spacings of max(|Pmin|, |Pmax|), so that
#: distinct strings decode to distinct values and encode(decode(g)) == g holds exactly.
MIN_STEP_IN_ULPS = 8.0

#: String bits per gain in Tables 2, 4 and 6.
PAPER_GAIN_BITS = 20


# --------------------------------------------------------------------------------------------
# Compiled decoding (called by GenomeLayout._decode and by the GA loop, engine._evolve)
# --------------------------------------------------------------------------------------------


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
                f"{self.name}: bits must be in 1..{MAX_BITS_PER_VARIABLE}, got {self.bits}"
            )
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
                f"can represent (step below {MIN_STEP_IN_ULPS:g} ulp); use fewer bits"
            )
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
            slice(int(offsets[j]), int(offsets[j + 1])) for j in range(self.n_vars)
        )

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
        for arr in (
            self.lower,
            self.upper,
            self.span,
            self.max_code,
            self.step,
            self._end_fix_mask,
        ):
            arr.setflags(write=False)

    @classmethod
    def uniform(
        cls,
        names: Sequence[str],
        bits: int,
        lower: Union[float, Sequence[float]],
        upper: Union[float, Sequence[float]],
    ) -> "GenomeLayout":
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
            raise ValueError(f"genes must be shaped [..., {self.total_bits}], got {g.shape}")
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
        return (
            self._weights,
            self.step,
            self.lower,
            self._add_lower,
            self._end_fix_mask,
            self.upper,
            self.max_code,
        )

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
            math.isfinite(float(self.scaling_c)) and float(self.scaling_c) > 1.0
        ):
            raise ValueError(f"scaling_c must be > 1 (or None), got {self.scaling_c!r}")
        if not is_int(self.elitism) or not 0 <= self.elitism < self.population:
            raise ValueError(
                f"elitism must be an integer in [0, population), got {self.elitism!r}"
            )
        if self.target_cost is not None and math.isnan(float(self.target_cost)):
            raise ValueError("target_cost must not be NaN")
        if isinstance(self.fitness, str):
            if self.fitness not in ("inverse", "offset"):
                raise ValueError(
                    f"fitness must be 'inverse', 'offset' or a callable, got {self.fitness!r}"
                )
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
