"""The one generational loop of the paper's GA (Chin & Chen 2007, section 3.1): numpy around
compiled (numba) operator cores.

This package is ROS-free and has no GA-library dependency: every operator the paper names is
written in it so that its exact behaviour is known (and documented in
docs/genetic-algorithm.md).

Paper vocabulary (section 3.1, items 1-9) and where it lives:

(1) Encoding / (3) Decoding  -> genome: :class:`VariableSpec`, :class:`GenomeLayout`
    Each variable is a binary string of ``L`` bits, most significant bit first; the integer
    value ``b`` of the string maps linearly onto the search range:
    ``P = Pmin + (Pmax - Pmin) * b / (2^L - 1)``.
(2) Population size          -> genome: :attr:`GASettings.population`
(4) Fitness                  -> operators: :func:`cost_to_fitness` (the paper's indices IAE
    and leg motion are costs to minimise; roulette selection needs a non-negative fitness)
(5) Fitness scaling          -> operators: :func:`linear_scaling` (Goldberg's linear scaling)
(6) Reproduction             -> operators: :func:`roulette_wheel_selection`
(7) Crossover                -> operators: :func:`uniform_crossover` (pairwise, rate Pc)
(8) Mutation                 -> operators: :func:`bit_flip_mutation` (each bit, rate Pm)
(9) Maximum generation       -> genome: :attr:`GASettings.generations`, plus the paper's
    "other criterion", the appearance of a string with the required fitness
    (:attr:`GASettings.target_cost`), and a cancel hook (the callback of :func:`run_ga`).

Defaults are those of Tables 2, 4 and 6 (gain configuration: 20 bits per gain, population 40,
60 generations, Pc 0.85, Pm 0.006); genome.ALLOCATION_SETTINGS and genome.ALLOCATION_LAYOUT
are Table 8 (mu_x, mu_y: 10 bits each in 0..1, population 20, 10 generations).

The cost function is called once per generation with the whole decoded population
``[population, n_vars]``. The operator cores (genome._decode_kernel; operators: scaling,
roulette, crossover, mutation, ``_next_generation``) are compiled functions called by the one
compiled generational loop here (``_evolve``), which :func:`run_ga` runs around a Python cost
and :func:`evolve_compiled` around the compiled allocation objective.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numba
import numpy as np

# _evolve compiles in the cores of genome and operators, but numba's cache checks only this
# file: tools/build_workspace.sh clears build/numba-cache whenever a source changes.
from hybrid_mt_ga.genome import GAIN_TUNING_SETTINGS, GASettings, GenomeLayout, _decode_kernel
from hybrid_mt_ga.objective import population_objective
from hybrid_mt_ga.operators import (
    _SCALING_REL_TOL,
    _fitness,
    _next_generation,
    _pairwise_sum,
    _stepper_for,
)

__all__ = [
    "OBJECTIVE_PYTHON",
    "OBJECTIVE_ALLOCATION",
    "StopReason",
    "GenerationRecord",
    "GAResult",
    "run_ga",
    "evolve_compiled",
]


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
_NO_INITIAL = np.zeros((0, 0), dtype=np.bool_)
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


def _python_record(
    slot, generation, gen_best, mean_cost, n_finite, values, genes, best_so_far, evaluations
) -> bool:
    run = _PYTHON_RUNS[slot]
    record = GenerationRecord(
        int(generation),
        float(gen_best),
        float(mean_cost),
        int(n_finite),
        values.copy(),
        genes.copy(),
        float(best_so_far),
        int(evaluations),
    )
    run.history.append(record)
    return True if run.callback is None else run.callback(int(generation), record) is not False


def _python_fitness(slot: int, costs: np.ndarray, finite: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(
        _fitness(costs, np.where(finite, costs, np.inf), finite, _PYTHON_RUNS[slot].transform, 0.0)
    )


# Each Python call in its own small function: objmode blocks inside _evolve's loop (with its
# breaks) made numba emit invalid LLVM ("Instruction does not dominate all uses").
@numba.njit(cache=True)
def _objmode_cost(slot, values):
    with numba.objmode(costs="float64[::1]"):
        costs = _python_cost(slot, values)
    return costs


@numba.njit(cache=True)
def _objmode_record(
    slot, generation, gen_best, mean_cost, n_finite, values, genes, best_so_far, evaluations
):
    with numba.objmode(proceed="boolean"):
        proceed = _python_record(
            slot,
            generation,
            gen_best,
            mean_cost,
            n_finite,
            values,
            genes,
            best_so_far,
            evaluations,
        )
    return proceed


@numba.njit(cache=True)
def _objmode_fitness(slot, costs, finite):
    with numba.objmode(fitness="float64[::1]"):
        fitness = _python_fitness(slot, costs, finite)
    return fitness


@numba.njit(cache=True)
def _evolve(
    objective,
    slot,
    params,
    rng,
    generations,
    n_pop,
    layout_args,
    fitness_code,
    eps,
    has_target,
    target,
    n_elite,
    thresholds,
    m,
    c,
    rel_tol,
    initial,
):
    """The paper's generational loop (section 3.1), the one implementation: random generation
    0 (its first rows replaced by the strings ``initial`` [k, bits], a warm start; k = 0: the
    paper's); per generation decode, evaluate (``objective``), rank (non-finite costs last),
    keep the best ever seen, stop on the target, a cancel or the last generation, else fitness,
    scale, select, cross and mutate (_next_generation). Python runs (OBJECTIVE_PYTHON) record
    each generation and hear the callback through ``_python_record``.

    Returns (best values, best cost, best genes, generation of the best, stop code into
    _STOP_REASONS, generations evaluated, last genes).
    """
    weights = layout_args[0]
    n_bits = weights.shape[0]
    genes = rng.random(n_pop * n_bits).reshape((n_pop, n_bits)) < 0.5
    for k in range(min(initial.shape[0], n_pop)):
        genes[k] = initial[k]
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
            raise ValueError(
                "a cost < 0: the 'inverse' fitness needs costs >= 0; use "
                "GASettings(fitness='offset')"
            )
        if generation == 0 or gen_best < best_cost:
            best_cost, best_generation = gen_best, generation
            best_values[:] = values[i_best]
            best_genes[:] = genes[i_best]
        proceed = True
        if objective == 0:
            gen_values, gen_genes = values[i_best], genes[i_best]
            proceed = _objmode_record(
                slot,
                generation,
                gen_best,
                mean_cost,
                n_finite,
                gen_values,
                gen_genes,
                best_cost,
                evaluated * n_pop,
            )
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
        genes = _next_generation(
            genes, fitness, rng.random(thresholds.size + m), thresholds, m, c, rel_tol, elite
        )
    return best_values, best_cost, best_genes, best_generation, stop, evaluated, genes


def evolve_compiled(
    objective: int,
    params: np.ndarray,
    layout: GenomeLayout,
    settings: GASettings,
    rng: np.random.Generator,
    initial: Optional[np.ndarray] = None,
):
    """_evolve around a compiled objective (no history, no callback): (best values, best cost,
    generation of the best, evaluations). For the online allocation, where a Python loop around
    the generations was most of the 0.3 ms budget. ``initial`` [k, bits]: strings that replace
    the first k of the random generation 0 (a warm start)."""
    if settings.fitness not in _FITNESS_CODES:
        raise ValueError("a compiled objective needs the 'inverse' or 'offset' fitness")
    step = _stepper_for(settings.population, layout.total_bits, settings)
    has_target = settings.target_cost is not None
    values, cost, _, best_generation, _, evaluated, _ = _evolve(
        objective,
        -1,
        params,
        rng,
        settings.generations,
        settings.population,
        layout.kernel_arguments(),
        _FITNESS_CODES[settings.fitness],
        float(settings.fitness_eps),
        has_target,
        float(settings.target_cost) if settings.target_cost is not None else 0.0,
        settings.elitism,
        step.thresholds,
        step.m,
        step.c,
        _SCALING_REL_TOL,
        _NO_INITIAL if initial is None else np.ascontiguousarray(initial, dtype=np.bool_),
    )
    return values, float(cost), int(best_generation), int(evaluated) * settings.population


def run_ga(
    cost_fn: CostFunction,
    layout: GenomeLayout,
    settings: GASettings = GAIN_TUNING_SETTINGS,
    rng: Optional[np.random.Generator] = None,
    callback: Optional[Callback] = None,
) -> GAResult:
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
            OBJECTIVE_PYTHON,
            slot,
            np.empty(0),
            rng,
            settings.generations,
            n_pop,
            layout.kernel_arguments(),
            _FITNESS_CODES.get(settings.fitness, 2) if isinstance(settings.fitness, str) else 2,
            float(settings.fitness_eps),
            has_target,
            float(settings.target_cost) if settings.target_cost is not None else 0.0,
            settings.elitism,
            step.thresholds,
            step.m,
            step.c,
            _SCALING_REL_TOL,
            _NO_INITIAL,
        )
    finally:
        del _PYTHON_RUNS[slot]
    return GAResult(
        best_values=values,
        best_cost=float(cost),
        best_genes=genes,
        best_generation=int(best_generation),
        stop_reason=_STOP_REASONS[stop],
        evaluations=int(evaluated) * n_pop,
        generations=len(run.history),
        history=run.history,
        final_genes=final,
        wall_time=time.perf_counter() - t_start,
        names=layout.names,
    )
