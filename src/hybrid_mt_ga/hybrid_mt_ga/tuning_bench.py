"""Benchmark figures of the offline gain tuner (``hybrid_mt_ga.tuning``), ROS-free.

``figures()`` returns the entries ``make bench`` (hybrid_mt_bringup.bench) records: name, value,
unit, target, met. Measured in this process; nothing is written.

* ``population_simulation_wall`` / ``population_simulator_speedup``: one population of 40 on
  trajectory three, and against one gain set at a time.
* ``ga_bookkeeping_per_generation``: the GA's own work per generation.
* ``one_level_wall``: US on trajectory three (tune_offline's defaults).
* ``eight_seeds_three_wall``: seeds 1-8 of trajectory three, all three levels (issue 26).
* ``program_1000_lines_wall``: one seed, three levels, of a 1000-line part program
  (``thousand_line_program``: short straight moves and arcs, exact stops).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hybrid_mt_control.gains import Gains


def _figure(name, value, unit, target=None, met=None, **extra) -> dict:
    return {
        "name": name,
        "value": float(value),
        "unit": unit,
        "target": target,
        "met": met,
        **extra,
    }


def _best_time(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def random_population(pop: int, seed: int) -> Gains:
    import numpy as np

    from hybrid_mt_control.gains import Gains

    rng = np.random.default_rng(seed)
    kc, ke, kv = (
        rng.uniform(0.2, 1.5, (pop, 6)),
        rng.uniform(0, 40, (pop, 6)),
        rng.uniform(100, 300, (pop, 6)),
    )
    for k in (kc, ke, kv):
        k[:, 5] = 0.0
    return Gains(kc, ke, kv)


def ga_bookkeeping_per_generation(repeats: int = 2000, seed: int = 0) -> float:
    """Median wall time (s) of one operators.bookkeeping_step (scale, select, crossover, mutate)
    in the shape of Tables 2/4/6: population 40 x 3 variables x 20 bits. The steps are chained
    (each output is the next input) with a fixed random fitness vector, after a short warm-up."""
    import numpy as np

    from hybrid_mt_ga.genome import PAPER_GAIN_BITS, GASettings, GenomeLayout
    from hybrid_mt_ga.operators import bookkeeping_step

    settings = GASettings()
    layout = GenomeLayout.uniform(("k1", "k2", "k3"), PAPER_GAIN_BITS, 0.0, 1.0)
    rng = np.random.default_rng(seed)
    genes = layout.random_genes(settings.population, rng)
    fitness = rng.random(settings.population) + 0.1
    for _ in range(min(100, repeats)):
        genes = bookkeeping_step(genes, fitness, rng, settings)
    times = np.empty(int(repeats))
    for k in range(times.size):
        t0 = time.perf_counter()
        genes = bookkeeping_step(genes, fitness, rng, settings)
        times[k] = time.perf_counter() - t0
    return float(np.median(times))


def level_figures() -> list[dict]:
    from hybrid_mt_control.gains import Gains
    from hybrid_mt_control.trajectories import paper_trajectory
    from hybrid_mt_ga.closed_loop import MachineModel, simulate
    from hybrid_mt_ga.genome import GASettings
    from hybrid_mt_ga.tuning import tune_level

    machine = MachineModel()
    traj = paper_trajectory("three")
    population = random_population(40, 1)
    batch = _best_time(lambda: simulate(traj, population, machine), 2)
    one_at_a_time = (
        _best_time(lambda: [simulate(traj, population.member(k), machine) for k in range(8)], 1)
        * 5
    )
    ratio = one_at_a_time / batch
    bookkeeping = ga_bookkeeping_per_generation(repeats=3000)
    started = time.perf_counter()
    outcome = tune_level(traj, 0, Gains.zeros(), settings=GASettings(seed=1), machine=machine)
    level_wall = time.perf_counter() - started
    return [
        _figure(
            "tuning.population_simulation_wall",
            batch,
            "s",
            note="40 gain sets, 501 steps, trajectory three",
        ),
        _figure(
            "tuning.population_simulator_speedup",
            ratio,
            "x",
            ">= 30x one gain set at a time",
            ratio >= 30,
        ),
        _figure(
            "tuning.ga_bookkeeping_per_generation",
            bookkeeping * 1e3,
            "ms",
            "<= 0.2 ms",
            bookkeeping * 1e3 <= 0.2,
            note="pop 40, 3 x 20 bits",
        ),
        _figure(
            "tuning.one_level_wall",
            level_wall,
            "s",
            "<= 3 s",
            level_wall <= 3.0,
            note="US on trajectory three, pop 40, 60 generations, 20 bits, 501 steps",
            evaluations=outcome.evaluations,
        ),
    ]


def thousand_line_program(lines: int = 1000, seed: int = 26) -> str:
    """A part program of ``lines`` lines: a header, then straight moves and arcs of a few mm
    (exact stops), inside the machine's reach, and M30."""
    import numpy as np

    rng = np.random.default_rng(seed)
    out = ["G21 G90 G17", "F600"]
    x = y = 0.0
    while len(out) < lines - 1:
        nx, ny = np.clip([x, y] + rng.uniform(-3.0, 3.0, 2), -15.0, 15.0)
        chord = float(np.hypot(nx - x, ny - y))
        if rng.uniform() < 0.3 and chord > 0.5:
            out.append(f"G{rng.choice([2, 3])} X{nx:.3f} Y{ny:.3f} R{chord / 2 + 1.0:.3f}")
        else:
            out.append(f"G1 X{nx:.3f} Y{ny:.3f} Z{rng.uniform(-1.0, 1.0):.3f}")
        x, y = nx, ny
    return "\n".join(out + ["M30"]) + "\n"


def campaign_figures() -> list[dict]:
    """Whole tunings: eight seeds of trajectory three, one seed of a 1000-line program."""
    from hybrid_mt_control.feed_planning import plan_within_machine
    from hybrid_mt_control.machine import load_machine
    from hybrid_mt_control.part_program import parse_program
    from hybrid_mt_control.trajectories import paper_trajectory
    from hybrid_mt_ga.seed_campaign import tune_seeds

    started = time.perf_counter()
    campaign = tune_seeds(paper_trajectory("three"), list(range(1, 9)))
    eight = time.perf_counter() - started
    machine = load_machine()
    program = parse_program(thousand_line_program(), "bench.ngc", machine.program_datum_mm)
    planned = plan_within_machine(program, machine.control_period_s, machine)
    started = time.perf_counter()
    long_one = tune_seeds(planned.trajectory, [1])
    program_wall = time.perf_counter() - started
    return [
        _figure(
            "tuning.eight_seeds_three_wall",
            eight,
            "s",
            "<= 60 s",
            eight <= 60.0,
            note="seeds 1-8 of trajectory three, US + CCS + CCPM, tune_offline's defaults",
            usable_seeds=sum(o.usable for o in campaign.outcomes),
        ),
        _figure(
            "tuning.program_1000_lines_wall",
            program_wall,
            "s",
            "<= 300 s",
            program_wall <= 300.0,
            note=f"one seed, three levels, {planned.trajectory.n_samples} samples "
            f"({planned.trajectory.time_s[-1]:.0f} s of motion)",
            usable=long_one.outcomes[0].usable,
        ),
    ]


def figures() -> list[dict]:
    return level_figures() + campaign_figures()
