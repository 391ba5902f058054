"""`ros2 run hybrid_mt_ga tune_campaign`: seeds x trajectories x machine variants, each an
independent loop-wise tuning, run as tasks on dask.distributed.

Examples:
    tune_campaign --trajectory one two three --seeds 8                    # a LocalCluster here
    tune_campaign --trajectory three --variant nominal plant_gain_-10 card_20ms
    tune_campaign --trajectory three --seeds 8 --scheduler tcp://10.0.0.5:8786   # a cluster
    tune_campaign --trajectory three --law paper          # the paper's law (Kp = 0)

Every finished task is appended to <output-dir>/results.jsonl at once, so an interrupted
campaign resumes where it stopped: tasks already in the file are not run again (a task is its
trajectory, variant, law profile and seed). results.md is the table over everything in the
file: per trajectory, variant, law and level, the best seed and the
median [min, max] over seeds of IAE and Er,max. Inside a worker the simulator runs on one thread
(numba), so a LocalCluster of one worker per core does not oversubscribe the cores.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

# numpy, dask and the model (numba kernels) are imported where they are used, so --help and a
# refused argument answer at once.

#: Machine variants a campaign can run: the machine.yaml machine, its plants' gains off by
#: +/-10 % (an identification error), and an ideal card latching every 20 ms period.
VARIANTS = ("nominal", "plant_gain_+10", "plant_gain_-10", "card_20ms")
FIGURES = (
    "iae_position_mm",
    "er_max_position_mm",
    "iae_orientation_rad",
    "er_max_orientation_rad",
)


@dataclass(frozen=True)
class Task:
    trajectory: str
    seed: int
    variant: str
    law: str = "tracking_p"  # tuning.LAW_PROFILES

    @property
    def key(self) -> str:
        return f"{self.trajectory}|{self.variant}|{self.law}|{self.seed}"


IDEAL_CARD_CYCLE_S = 0.020  # a card that latches every control period


def machine_variant(variant: str, nominal=None):
    """The MachineModel of ``variant`` (one of VARIANTS), derived from ``nominal`` (default: the
    machine.yaml machine)."""
    from hybrid_mt_ga.closed_loop import MachineModel
    from hybrid_mt_sim.plants import DiscretePlantBank, paper_axis_models

    nominal = nominal or MachineModel()
    if variant == "nominal":
        return nominal
    if variant == "card_20ms":
        timing = replace(nominal.card_timing, card_cycle_s=IDEAL_CARD_CYCLE_S, sim_step_s=None)
        return replace(nominal, card_timing=timing, plant_bank=None)
    if variant in ("plant_gain_+10", "plant_gain_-10"):
        scale = 1.1 if variant.endswith("+10") else 0.9
        models = [replace(m, num=tuple(c * scale for c in m.num)) for m in paper_axis_models()]
        bank = DiscretePlantBank(models, nominal.card_timing.step_s)
        return replace(nominal, plant_bank=bank)
    raise ValueError(f"unknown machine variant {variant!r}; expected one of {VARIANTS}")


def _in_dask_worker() -> bool:
    try:
        from distributed import get_worker

        get_worker()
        return True
    except (ImportError, ValueError):
        return False


def run_task(task: Task, settings: dict, level: int) -> dict:
    """One tuning (what a worker runs): the task's key and the tuner's JSON summary."""
    import numba

    from hybrid_mt_control.trajectories import load_trajectory
    from hybrid_mt_ga.genome import GASettings
    from hybrid_mt_ga.tuner_cli import summary
    from hybrid_mt_ga.tuning import tune_loopwise

    if _in_dask_worker():
        numba.set_num_threads(1)  # one worker per core: the worker is the unit of parallelism
    ga = GASettings(**{**settings, "seed": task.seed})
    started = time.perf_counter()
    outcome = tune_loopwise(
        load_trajectory(task.trajectory),
        level,
        settings=ga,
        machine=machine_variant(task.variant),
        law=task.law,
    )
    record = summary(outcome, ga)
    record.update(
        key=task.key,
        trajectory_spec=task.trajectory,
        variant=task.variant,
        law=task.law,
        task_wall_time_s=time.perf_counter() - started,
    )
    return record


def read_results(path: Path) -> dict[str, dict]:
    """key -> record of every complete line of a results file (a torn last line is ignored)."""
    done: dict[str, dict] = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                continue
            done[record["key"]] = record
    return done


def run_campaign(tasks: list[Task], results: Path, settings: dict, level: int, client=None):
    """Run the tasks not in ``results`` yet on ``client`` (a dask Client; None: here, one after
    the other), appending each as it finishes; returns every record in the file."""
    done = read_results(results)
    todo = [t for t in tasks if t.key not in done]
    print(
        f"campaign: {len(tasks)} tasks, {len(tasks) - len(todo)} already in {results}, "
        f"{len(todo)} to run",
        flush=True,
    )
    results.parent.mkdir(parents=True, exist_ok=True)
    # A torn last line (the interruption) is dropped before anything is appended after it.
    results.write_text("".join(json.dumps(r) + "\n" for r in done.values()))
    with results.open("a") as out:

        def keep(record: dict) -> None:
            out.write(json.dumps(record) + "\n")
            out.flush()
            done[record["key"]] = record
            final = record["levels"][-1]
            print(
                f"campaign: {len(done)}/{len(tasks)} {record['key']}: {final['level']} IAE "
                f"{final['iae_position_mm']:.4f} mm, Er,max {final['er_max_position_mm']:.4f} "
                f"mm ({record['task_wall_time_s']:.0f} s)",
                flush=True,
            )

        if client is None:
            for task in todo:
                keep(run_task(task, settings, level))
        else:
            from distributed import as_completed

            futures = [client.submit(run_task, t, settings, level, key=t.key) for t in todo]
            for future in as_completed(futures):
                keep(future.result())
    return done


def spread_rows(records: dict[str, dict]) -> list[dict]:
    """Per trajectory, variant, law and level: best seed (lowest final cost) and
    median/min/max."""
    import numpy as np

    groups: dict[tuple[str, str, str], list[dict]] = {}
    for record in records.values():
        # A record from before the law profiles ran the paper's law.
        key = (record["trajectory_spec"], record["variant"], record.get("law", "paper"))
        groups.setdefault(key, []).append(record)
    rows = []
    for (trajectory, variant, law), group in sorted(groups.items()):
        best = min(group, key=lambda r: r["levels"][-1]["best_cost"])
        for i in range(min(len(r["levels"]) for r in group)):
            row = {
                "trajectory": trajectory,
                "variant": variant,
                "law": law,
                "seeds": sorted(r["seed"] for r in group),
                "best_seed": best["seed"],
                "level": group[0]["levels"][i]["level"],
            }
            for name in FIGURES:
                values = np.array([r["levels"][i][name] for r in group])
                row[name] = {
                    "best": best["levels"][i][name],
                    "median": float(np.median(values)),
                    "min": float(values.min()),
                    "max": float(values.max()),
                }
            rows.append(row)
    return rows


def rows_markdown(rows: list[dict]) -> str:
    lines = [
        "Each cell: the best seed's value (lowest final cost), then median [min, max] over seeds.",
        "",
        "| trajectory | variant | seeds | level | law | IAE pos (mm) | Er,max pos (mm) | IAE ori "
        "(rad) | Er,max ori (rad) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        cells = [
            f"{row[f]['best']:.4g}; {row[f]['median']:.4g} [{row[f]['min']:.4g}, "
            f"{row[f]['max']:.4g}]"
            for f in FIGURES
        ]
        lines.append(
            f"| {row['trajectory']} | {row['variant']} | {len(row['seeds'])} | {row['level']} | "
            f"{row['law']} | " + " | ".join(cells) + " |"
        )
    return "\n".join(lines + [""])


def main(argv=None) -> int:
    from hybrid_mt_ga.tuner_cli import (
        DEFAULT_GENERATIONS,
        DEFAULT_LAW,
        DEFAULT_POPULATION,
        LAW_CHOICES,
        LEVEL_CHOICES,
    )

    parser = argparse.ArgumentParser(
        prog="tune_campaign",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--trajectory",
        nargs="+",
        default=["three"],
        help="one, two, three, CSV paths or part programs (.ngc)",
    )
    parser.add_argument("--seeds", type=int, default=8, help="seeds --seed .. --seed + N - 1")
    parser.add_argument("--seed", type=int, default=1, help="first seed")
    parser.add_argument(
        "--variant", nargs="+", default=["nominal"], choices=VARIANTS, help="machine variants"
    )
    parser.add_argument(
        "--level", default="CCPM", choices=LEVEL_CHOICES, help="tune up to this level"
    )
    parser.add_argument(
        "--law",
        default=DEFAULT_LAW,
        choices=LAW_CHOICES,
        help="law profile: tracking_p adds a proportional term Kp on the tracking error, tuned "
        "with Kc at US (a departure from the paper); paper is the paper's law, Kc alone (Kp = 0)",
    )
    parser.add_argument(
        "--population", type=int, default=DEFAULT_POPULATION, help="GA population size"
    )
    parser.add_argument(
        "--generations", type=int, default=DEFAULT_GENERATIONS, help="generations per level"
    )
    parser.add_argument(
        "--scheduler", default=None, help="address of a running dask scheduler (tcp://host:port)"
    )
    parser.add_argument(
        "--workers", type=int, default=2, help="LocalCluster workers when no --scheduler"
    )
    parser.add_argument(
        "--local",
        action="store_true",
        help="run the tasks in this process, one after the other (no dask)",
    )
    parser.add_argument(
        "--output-dir",
        type=Path,
        default=Path("out/campaign"),
        help="folder of results.jsonl (a campaign there resumes) and results.md",
    )
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error(f"--seeds {args.seeds}: at least 1")
    from hybrid_mt_control.gains import LEVELS
    from hybrid_mt_control.trajectories import TrajectoryError, load_trajectory

    try:
        for spec in args.trajectory:
            load_trajectory(spec)
    except (TrajectoryError, OSError) as exc:
        print(f"tune_campaign: error: {exc}", file=sys.stderr)
        return 2
    tasks = [
        Task(spec, seed, variant, args.law)
        for spec in args.trajectory
        for variant in args.variant
        for seed in range(args.seed, args.seed + args.seeds)
    ]
    settings = {"population": args.population, "generations": args.generations}
    level = LEVELS[args.level]
    results = args.output_dir / "results.jsonl"
    if args.local:
        records = run_campaign(tasks, results, settings, level)
    else:
        from distributed import Client, LocalCluster

        if args.scheduler:
            client = Client(args.scheduler)
            cluster = None
        else:
            cluster = LocalCluster(
                n_workers=args.workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
            )
            client = Client(cluster)
        print(f"campaign: dask scheduler {client.scheduler.address}", flush=True)
        try:
            records = run_campaign(tasks, results, settings, level, client)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    keys = {t.key for t in tasks}
    table = rows_markdown(spread_rows({k: r for k, r in records.items() if k in keys}))
    (args.output_dir / "results.md").write_text("# Tuning campaign\n\n" + table)
    print(table)
    print(f"campaign: wrote {results} and {args.output_dir / 'results.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
