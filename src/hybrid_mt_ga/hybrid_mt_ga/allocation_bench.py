"""Benchmark figures of the online motion allocation (``hybrid_mt_ga.allocation``), ROS-free.

Every function measures in this process and returns plain dicts (seconds, mm^2, ratios); none
writes files. ``figures()`` returns the list of entries that ``make bench``
(hybrid_mt_bringup.bench) records: name, value, unit, target, met.

* ``ga_per_call``, ``exact_per_call``: wall time of one ``allocate`` call (validation and result
  included) over trajectory-three steps (``trajectory_three_requests``), median and p99.
* ``pygad_per_call``: the same GA configured in PyGAD 3.9.2 (bench-only dependency), with the
  quality of its answers; ``ga_vs_pygad``: both timed interleaved in one process, with our
  speed-up (target >= 15x).
* ``objective_ratio_trajectory_three``: over every relevant step of trajectory three with the
  platform at its reference-following pose, the distribution of f(GA) / f(exact).
* ``platform_drift_trajectory_three``: what the myopic objective does when its answers are
  followed, kinematically (no dynamics): the platform's x-y excursion and leg range.

PyGAD configuration and its differences from the paper's GA (``engine``), Table 8:

=============================  =====================================  ==========================
item                           engine (paper)                         PyGAD 3.9.2 as configured
=============================  =====================================  ==========================
encoding                       2 x 10 bits, mu = b / 1023             20 genes, gene_space [0, 1]
                                                                      (int), decoded the same
                                                                      way in the fitness function
population, generations        20, 10 evaluated populations           sol_per_pop 20,
                                                                      num_generations 9 (PyGAD
                                                                      also evaluates the initial
                                                                      population: 10 in all)
fitness                        1 / (1e-12 + f)                        same, whole population per
                                                                      call (fitness_batch_size 20)
scaling                        Goldberg linear scaling, C = 2         none (PyGAD has no scaling)
selection                      roulette, 20 spins                     'rws', num_parents_mating 20
crossover                      pairs (0,1), (2,3)...; each pair       'uniform',
                               crosses with Pc = 0.85; a crossing     crossover_probability 0.85;
                               pair swaps the bits of a random mask   PyGAD draws, per child, the
                               (two complementary children)           parents eligible with
                                                                      P = 0.85 and mixes two of
                                                                      them picked at random (one
                                                                      child per mix; a child is a
                                                                      parent copy only if < 2
                                                                      parents are eligible)
mutation                       bit flip, Pm = 0.006 per bit           'random' with
                                                                      mutation_probability 0.006:
                                                                      a mutated gene takes
                                                                      another value of its space,
                                                                      i.e. a bit flip
elitism                        none                                   keep_elitism 0,
                                                                      keep_parents 0
result                         best ever seen                         best ever seen, tracked in
                                                                      the fitness function
                                                                      (PyGAD's best_solution()
                                                                      is the last population's)
random stream                  default_rng([seed, step])              random_seed = seed * 1000003
                                                                      + step (PyGAD wants one int)
=============================  =====================================  ==========================
"""

from __future__ import annotations

import time
from typing import Optional

import numpy as np

from hybrid_mt_control.kinematics import PlatformGeometry, inverse_kinematics
from hybrid_mt_control.trajectories import paper_trajectory
from hybrid_mt_ga.allocation import (
    PAPER_GA_OPTIONS,
    RECOMMENDED_GA_OPTIONS,
    XY_STEP_THRESHOLD_MM,
    GAOptions,
    allocate,
    allocation_objective,
    platform_step,
)
from hybrid_mt_ga.genome import ALLOCATION_LAYOUT, ALLOCATION_SETTINGS

__all__ = [
    "all_figures",
    "exact_per_call",
    "figures",
    "ga_per_call",
    "ga_vs_pygad",
    "objective_ratio_trajectory_three",
    "platform_drift_trajectory_three",
    "pygad_allocation",
    "pygad_per_call",
    "trajectory_three_requests",
]


def trajectory_three_requests(
    geometry: Optional[PlatformGeometry] = None, duration_s: float = 10.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(step indices [N], deltas [N, 6], platform poses [N, 6]) of trajectory three's relevant
    steps.

    delta = P_f(n+1) - P_f(n) (mm, rad); the platform at its reference-following pose: x = y = 0
    (the base carries x-y, mu = 1 motion), z and angles of the reference. The last sample (zero
    increment, irrelevant) is left out.
    """
    traj = paper_trajectory("three", duration_s=duration_s)
    deltas = traj.increments
    poses = traj.pose.copy()
    poses[:, :2] = 0.0
    relevant = (np.abs(deltas[:, :2]) > XY_STEP_THRESHOLD_MM).any(axis=1)
    index = np.flatnonzero(relevant)
    return index, deltas[index], poses[index]


def _summary(times: np.ndarray) -> dict:
    return {
        "median_s": float(np.median(times)),
        "p99_s": float(np.percentile(times, 99)),
        "mean_s": float(np.mean(times)),
        "max_s": float(np.max(times)),
        "n_calls": int(times.size),
    }


def _time_calls(fn, n_calls: int, n_warmup: int) -> np.ndarray:
    for k in range(n_warmup):
        fn(k)
    clock = time.perf_counter
    times = np.empty(n_calls)
    for k in range(n_calls):
        t0 = clock()
        fn(k)
        times[k] = clock() - t0
    return times


def ga_per_call(
    n_calls: int = 2000,
    seed: int = 0,
    geometry: Optional[PlatformGeometry] = None,
    ga_options: GAOptions = PAPER_GA_OPTIONS,
) -> dict:
    """Wall time of ``allocate("ga", ...)`` (Table 8 GA, engine.run_ga) per call, over
    trajectory-three steps taken in turn; call k uses step_index k and, with ``ga_options``,
    the previous call's answer as its previous mu."""
    geometry = geometry or PlatformGeometry()
    _, deltas, poses = trajectory_three_requests(geometry)
    n = len(deltas)
    previous = [(1.0, 1.0)]

    def call(k: int) -> None:
        result = allocate(
            "ga",
            deltas[k % n],
            poses[k % n],
            geometry,
            seed=seed,
            step_index=k,
            ga_options=ga_options,
            previous_mu=previous[0],
        )
        previous[0] = (result.mu_x, result.mu_y)

    out = _summary(_time_calls(call, n_calls, 20))
    out.update(
        strategy="ga",
        evaluations_per_call=ALLOCATION_SETTINGS.population * ALLOCATION_SETTINGS.generations,
    )
    return out


def exact_per_call(n_calls: int = 2000, geometry: Optional[PlatformGeometry] = None) -> dict:
    """Wall time of ``allocate("exact", ...)`` per call over trajectory-three steps
    (target median <= 0.05 ms)."""
    geometry = geometry or PlatformGeometry()
    _, deltas, poses = trajectory_three_requests(geometry)
    n = len(deltas)
    evaluations = []

    def call(k: int) -> None:
        evaluations.append(allocate("exact", deltas[k % n], poses[k % n], geometry).evaluations)

    out = _summary(_time_calls(call, n_calls, 50))
    out.update(
        strategy="exact",
        target_median_s=5e-5,
        evaluations_median=float(np.median(evaluations)),
        evaluations_max=int(np.max(evaluations)),
    )
    out["met"] = out["median_s"] <= out["target_median_s"]
    return out


# --------------------------------------------------------------------------------------------
# PyGAD
# --------------------------------------------------------------------------------------------

_BIT_WEIGHTS = np.zeros((20, 2))
_BIT_WEIGHTS[:10, 0] = 2.0 ** np.arange(9, -1, -1)
_BIT_WEIGHTS[10:, 1] = 2.0 ** np.arange(9, -1, -1)


def pygad_allocation(
    delta,
    platform_pose,
    geometry: Optional[PlatformGeometry] = None,
    seed: int = 0,
    step_index: int = 0,
) -> dict:
    """One allocation by the Table 8 GA configured in PyGAD (see the module docstring).

    Returns {"mu": [2], "objective_mm2", "evaluations"}; construction of the pygad.GA object is
    part of the call (a new GA per request, as the online use needs).
    """
    import pygad  # bench-only dependency

    geometry = geometry or PlatformGeometry()
    delta = np.asarray(delta, dtype=float)
    pose = np.asarray(platform_pose, dtype=float)
    max_code = float(ALLOCATION_LAYOUT.max_code[0])
    eps = float(ALLOCATION_SETTINGS.fitness_eps)
    best = {"cost": np.inf, "mu": None, "evaluations": 0}

    def fitness(ga, solutions, indices):
        mu = np.asarray(solutions, dtype=float) @ _BIT_WEIGHTS / max_code
        cost = allocation_objective(delta, pose, mu, geometry)
        k = int(np.argmin(cost))
        best["evaluations"] += len(cost)
        if cost[k] < best["cost"]:
            best["cost"], best["mu"] = float(cost[k]), mu[k].copy()
        return 1.0 / (eps + cost)

    ga = pygad.GA(
        num_generations=ALLOCATION_SETTINGS.generations - 1,
        num_parents_mating=ALLOCATION_SETTINGS.population,
        sol_per_pop=ALLOCATION_SETTINGS.population,
        num_genes=20,
        gene_space=[0, 1],
        gene_type=int,
        fitness_func=fitness,
        fitness_batch_size=ALLOCATION_SETTINGS.population,
        parent_selection_type="rws",
        crossover_type="uniform",
        crossover_probability=ALLOCATION_SETTINGS.pc,
        mutation_type="random",
        mutation_probability=ALLOCATION_SETTINGS.pm,
        keep_elitism=0,
        keep_parents=0,
        random_seed=int(seed) * 1000003 + int(step_index),
        suppress_warnings=True,
        save_best_solutions=False,
        save_solutions=False,
    )
    ga.run()
    return {"mu": best["mu"], "objective_mm2": best["cost"], "evaluations": best["evaluations"]}


def pygad_per_call(
    n_calls: int = 200, seed: int = 0, geometry: Optional[PlatformGeometry] = None
) -> dict:
    """Wall time of ``pygad_allocation`` per call over trajectory-three steps, and the quality
    of its answers relative to the exact minimiser (f(PyGAD) / f(exact), median and worst)."""
    geometry = geometry or PlatformGeometry()
    _, deltas, poses = trajectory_three_requests(geometry)
    n = len(deltas)
    ratios = []
    evaluations = []

    def call(k: int) -> None:
        out = pygad_allocation(deltas[k % n], poses[k % n], geometry, seed=seed, step_index=k)
        evaluations.append(out["evaluations"])
        ratios.append((k, out["objective_mm2"]))

    times = _time_calls(call, n_calls, 5)
    quality = []
    for k, f in ratios[5:]:
        exact = allocate("exact", deltas[k % n], poses[k % n], geometry).objective_mm2
        quality.append(f / exact)
    out = _summary(times)
    out.update(
        strategy="pygad",
        evaluations_per_call=int(np.median(evaluations)),
        objective_ratio_median=float(np.median(quality)),
        objective_ratio_worst=float(np.max(quality)),
    )
    return out


def ga_vs_pygad(
    n_calls_ga: int = 2000,
    n_calls_pygad: int = 200,
    seed: int = 0,
    geometry: Optional[PlatformGeometry] = None,
) -> dict:
    """Our GA (``allocate("ga")``) and the PyGAD configuration, timed interleaved in this process
    (one PyGAD call, then n_calls_ga // n_calls_pygad of ours, repeated), so that a change of
    machine load affects both alike; speed-up = ratio of the medians (target >= 15)."""
    geometry = geometry or PlatformGeometry()
    _, deltas, poses = trajectory_three_requests(geometry)
    n = len(deltas)
    per_block = max(1, n_calls_ga // n_calls_pygad)
    clock = time.perf_counter
    for k in range(5):  # warm-up
        pygad_allocation(deltas[k], poses[k], geometry, seed=seed, step_index=k)
        allocate("ga", deltas[k], poses[k], geometry, seed=seed, step_index=k)
    ours, theirs = [], []
    k_ga = 0
    for k in range(n_calls_pygad):
        t0 = clock()
        pygad_allocation(deltas[k % n], poses[k % n], geometry, seed=seed, step_index=k)
        theirs.append(clock() - t0)
        for _ in range(per_block):
            t0 = clock()
            allocate("ga", deltas[k_ga % n], poses[k_ga % n], geometry, seed=seed, step_index=k_ga)
            ours.append(clock() - t0)
            k_ga += 1
    ours_s, theirs_s = _summary(np.array(ours)), _summary(np.array(theirs))
    ratio = theirs_s["median_s"] / ours_s["median_s"]
    return {
        "ga": ours_s,
        "pygad": theirs_s,
        "speedup_median": ratio,
        "speedup_p99": theirs_s["p99_s"] / ours_s["p99_s"],
        "target_speedup": 15.0,
        "met": ratio >= 15.0,
    }


# --------------------------------------------------------------------------------------------
# Quality of the GA along trajectory three
# --------------------------------------------------------------------------------------------


def objective_ratio_trajectory_three(
    seed: int = 0, geometry: Optional[PlatformGeometry] = None
) -> dict:
    """f(GA) / f(exact) over every relevant step of trajectory three (platform x, y = 0, z and
    angles of the reference: the mu = 1 motion), GA stream (seed, step index n).

    Also: f(exact) / f(1, 1) (what allocation can gain at all), how often the exact optimum
    leaves (1, 1), and the range of the exact and GA mu.
    """
    geometry = geometry or PlatformGeometry()
    index, deltas, poses = trajectory_three_requests(geometry)
    ga_f, ex_f, one_f, ga_mu, ex_mu = [], [], [], [], []
    for n, delta, pose in zip(index.tolist(), deltas, poses):
        ga = allocate("ga", delta, pose, geometry, seed=seed, step_index=n)
        ex = allocate("exact", delta, pose, geometry)
        ga_f.append(ga.objective_mm2)
        ex_f.append(ex.objective_mm2)
        one_f.append(ex.objective_without_allocation_mm2)
        ga_mu.append(ga.mu)
        ex_mu.append(ex.mu)
    ga_f, ex_f, one_f = np.array(ga_f), np.array(ex_f), np.array(one_f)
    ga_mu, ex_mu = np.array(ga_mu), np.array(ex_mu)
    ratio = ga_f / ex_f
    gain = ex_f / one_f
    return {
        "n_steps": int(len(ratio)),
        "ga_over_exact_median": float(np.median(ratio)),
        "ga_over_exact_p95": float(np.percentile(ratio, 95)),
        "ga_over_exact_worst": float(np.max(ratio)),
        "ga_excess_mm2_median": float(np.median(ga_f - ex_f)),
        "exact_over_without_median": float(np.median(gain)),
        "exact_over_without_min": float(np.min(gain)),
        "ga_over_without_median": float(np.median(ga_f / one_f)),
        "ga_worse_than_without_fraction": float(np.mean(ga_f > one_f)),
        "exact_off_one_one_fraction": float(np.mean(np.any(ex_mu < 1.0 - 1e-9, axis=1))),
        "exact_mu_min": ex_mu.min(axis=0).tolist(),
        "exact_mu_mean": ex_mu.mean(axis=0).tolist(),
        "ga_mu_mean": ga_mu.mean(axis=0).tolist(),
        "ga_mu_distance_to_exact_median": float(np.median(np.linalg.norm(ga_mu - ex_mu, axis=1))),
        "seed": int(seed),
    }


def platform_drift_trajectory_three(
    strategy: str = "exact", seed: int = 0, geometry: Optional[PlatformGeometry] = None
) -> dict:
    """Follow the allocation kinematically along trajectory three: P_PS(n+1) = P_PS(n) +
    Dp_PS(mu_n), with mu_n allocated at the current P_PS(n) (no dynamics, no control).

    The objective is myopic (one step) and mu in [0, 1] lets the platform follow the step but
    never return: this reports how far the platform wanders in x-y and the legs' range against
    the stroke.
    """
    geometry = geometry or PlatformGeometry()
    traj = paper_trajectory("three")
    pose = traj.pose[0].copy()
    pose[:2] = 0.0
    path = [pose.copy()]
    total_legs = 0.0
    for n in range(traj.n_samples - 1):
        delta = traj.increments[n]
        result = allocate(strategy, delta, pose, geometry, seed=seed, step_index=n)
        total_legs += result.objective_mm2
        pose = pose + platform_step(delta, result.mu)
        path.append(pose.copy())
    path = np.array(path)
    legs = inverse_kinematics(path, geometry)
    return {
        "strategy": strategy,
        "platform_x_range_mm": [float(path[:, 0].min()), float(path[:, 0].max())],
        "platform_y_range_mm": [float(path[:, 1].min()), float(path[:, 1].max())],
        "platform_xy_final_mm": path[-1, :2].tolist(),
        "leg_range_mm": [float(legs.min()), float(legs.max())],
        "stroke_mm": [geometry.stroke_min_mm, geometry.stroke_max_mm],
        "sum_objective_mm2": float(total_legs),
    }


def all_figures(quick: bool = False) -> dict:
    """Every measurement above as nested dicts (``quick``: fewer calls, for a smoke run)."""
    n_ga, n_pygad = (200, 20) if quick else (2000, 200)
    return {
        "exact_per_call": exact_per_call(n_ga),
        "ga_per_call": ga_per_call(n_ga),
        "pygad_per_call": pygad_per_call(n_pygad),
        "ga_vs_pygad": ga_vs_pygad(n_ga, n_pygad),
        "objective_ratio_trajectory_three": objective_ratio_trajectory_three(),
        "platform_drift_exact": platform_drift_trajectory_three("exact"),
        "platform_drift_ga": platform_drift_trajectory_three("ga"),
    }


def _figure(
    name: str,
    value: float,
    unit: str,
    target: Optional[str] = None,
    met: Optional[bool] = None,
    **extra,
) -> dict:
    """One entry in the ``make bench`` format: name, value, unit, target (text), met."""
    return {
        "name": name,
        "value": float(value),
        "unit": unit,
        "target": target,
        "met": met,
        **extra,
    }


def figures(quick: bool = False) -> list[dict]:
    """The allocation figures for ``make bench`` (hybrid_mt_bringup.bench), measured now.

    Targets: exact median <= 0.05 ms per call; GA p99 inside the paper's 20 ms period; GA
    >= 15x faster than the same GA in PyGAD (interleaved timing, ratio of medians).
    """
    n_ga, n_pygad = (200, 20) if quick else (2000, 200)
    ms = 1e3
    exact = exact_per_call(n_ga)
    versus = ga_vs_pygad(n_ga, n_pygad)
    ga, pg = versus["ga"], versus["pygad"]
    quality = pygad_per_call(max(10, n_pygad // 4))
    options = ga_per_call(n_ga, ga_options=RECOMMENDED_GA_OPTIONS)
    ratio = objective_ratio_trajectory_three()
    drift = platform_drift_trajectory_three("exact")
    drift_xy = max(abs(v) for v in drift["platform_x_range_mm"] + drift["platform_y_range_mm"])
    note3 = "trajectory three, platform at x = y = 0 (mu = 1 motion), every relevant step"
    return [
        _figure(
            "allocation.exact_per_call_median",
            exact["median_s"] * ms,
            "ms",
            "<= 0.05 ms",
            exact["median_s"] <= 5e-5,
            n_calls=exact["n_calls"],
        ),
        _figure("allocation.exact_per_call_p99", exact["p99_s"] * ms, "ms"),
        _figure(
            "allocation.ga_per_call_median",
            ga["median_s"] * ms,
            "ms",
            "<= 0.3 ms",
            ga["median_s"] <= 3e-4,
            note="Table 8 GA (engine.run_ga, allocation_profile paper), 200 evaluations, "
            "allocate() call",
        ),
        _figure(
            "allocation.ga_per_call_p99",
            ga["p99_s"] * ms,
            "ms",
            "<= 1 ms (the paper's budget: 20 ms)",
            ga["p99_s"] <= 1e-3,
        ),
        _figure(
            "allocation.ga_options_per_call_median",
            options["median_s"] * ms,
            "ms",
            "<= 0.3 ms",
            options["median_s"] <= 3e-4,
            note=f"the GA with {RECOMMENDED_GA_OPTIONS.describe()} (allocation_profile "
            "recommended, the graph's default)",
        ),
        _figure(
            "allocation.ga_options_per_call_p99",
            options["p99_s"] * ms,
            "ms",
            "<= 1 ms",
            options["p99_s"] <= 1e-3,
        ),
        _figure(
            "allocation.pygad_per_call_median",
            pg["median_s"] * ms,
            "ms",
            note="same GA in PyGAD 3.9.2, see allocation_bench docstring",
        ),
        _figure(
            "allocation.ga_speedup_vs_pygad",
            versus["speedup_median"],
            "x",
            ">= 15x",
            versus["speedup_median"] >= 15.0,
            p99_ratio=versus["speedup_p99"],
        ),
        _figure(
            "allocation.pygad_over_exact_objective_median",
            quality["objective_ratio_median"],
            "ratio",
        ),
        _figure(
            "allocation.ga_over_exact_objective_median",
            ratio["ga_over_exact_median"],
            "ratio",
            note=note3,
        ),
        _figure("allocation.ga_over_exact_objective_p95", ratio["ga_over_exact_p95"], "ratio"),
        _figure("allocation.ga_over_exact_objective_worst", ratio["ga_over_exact_worst"], "ratio"),
        _figure(
            "allocation.exact_over_without_allocation_min",
            ratio["exact_over_without_min"],
            "ratio",
            note="best gain of allocation at all: f(exact) / f(1, 1), smallest over the steps",
        ),
        _figure(
            "allocation.ga_worse_than_without_fraction",
            ratio["ga_worse_than_without_fraction"],
            "fraction",
            note="steps where f(GA) > f(1, 1)",
        ),
        _figure(
            "allocation.exact_off_one_one_fraction",
            ratio["exact_off_one_one_fraction"],
            "fraction",
        ),
        _figure(
            "allocation.exact_platform_drift_max_xy",
            drift_xy,
            "mm",
            note="platform x-y excursion following exact allocation kinematically, trajectory "
            "three",
        ),
    ]
