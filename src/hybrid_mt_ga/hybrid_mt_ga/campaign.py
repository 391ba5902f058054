"""`ros2 run hybrid_mt_ga tune_campaign`: seeds x machine variants, each an independent
loop-wise tuning of one gains set over the trajectories given, run as tasks on dask.distributed.

Examples:
    tune_campaign --trajectory three --seeds 8                            # a LocalCluster here
    tune_campaign --trajectory one two three --seeds 8 --name paper   # one set over all three
    tune_campaign --trajectory three --variant nominal plant_gain_-10 card_20ms
    tune_campaign --trajectory three --seeds 8 --scheduler tcp://10.0.0.5:8786   # a cluster
    tune_campaign --trajectory three --law paper          # the paper's law (Kp = 0)

Several --trajectory are one family, as for tune_offline: each task tunes one gains set over
them all (its cost the worst path's lag); run the campaign once per trajectory for a set each.
Every finished task is appended to <output-dir>/results.jsonl at once, so an interrupted
campaign resumes where it stopped: tasks already in the file are not run again (a task is its
trajectories, variant, law profile and seed). results.md is the table over the campaign's
tasks in the file: per family, variant, law and level, the best usable seed and the median
[min, max] over seeds of IAE and Er,max (of a family: the worst path's), and how many seeds
found usable gains. A seed whose gains are not usable (tune_offline's rule) is said so with the
reason; the exit status is 1 when a variant has no usable seed. Inside a worker the simulator
runs on one thread (numba), so a LocalCluster of one worker per core does not oversubscribe the
cores.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from hybrid_mt_ga.machine_variants import VARIANTS, machine_variant

# numpy, dask and the model (numba kernels) are imported where they are used, so --help and a
# refused argument answer at once.

FIGURES = (
    "iae_position_mm",
    "er_max_position_mm",
    "iae_orientation_rad",
    "er_max_orientation_rad",
)


@dataclass(frozen=True)
class Task:
    trajectories: tuple[str, ...]  # the specs of the family's paths (one: a single path)
    seed: int
    variant: str
    law: str = "tracking_p"  # tuning.LAW_PROFILES
    name: str = ""  # the family's, for the table (default: tuning.family_name)

    @property
    def spec(self) -> str:
        """The trajectories as one string ('+'-joined): one path's spec as it is."""
        return "+".join(self.trajectories)

    @property
    def key(self) -> str:
        # The paths, not the name: a renamed family is the same tuning (and an older campaign's
        # single-path keys stay valid).
        return f"{self.spec}|{self.variant}|{self.law}|{self.seed}"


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

    from hybrid_mt_control.trajectory_loading import load_trajectory
    from hybrid_mt_ga.genome import GASettings
    from hybrid_mt_ga.tuning import tune_loopwise
    from hybrid_mt_ga.tuning_report import refusal_of, summary

    if _in_dask_worker():
        numba.set_num_threads(1)  # one worker per core: the worker is the unit of parallelism
    ga = GASettings(**{**settings, "seed": task.seed})
    started = time.perf_counter()
    outcome = tune_loopwise(
        tuple(load_trajectory(spec) for spec in task.trajectories),
        level,
        settings=ga,
        machine=machine_variant(task.variant),
        law=task.law,
    )
    record = summary(outcome, ga)
    record.update(
        key=task.key,
        trajectory_spec=task.spec,
        family=list(task.trajectories),
        name=task.name or outcome.trajectory,
        variant=task.variant,
        law=task.law,
        usable=outcome.usable,
        refusal="" if outcome.usable else refusal_of(outcome),
        task_wall_time_s=time.perf_counter() - started,
    )
    return record


def record_usable(record: dict) -> bool:
    """Whether a results line's gains are usable; a line from before the flag: its last level
    certified (when recorded) with a finite cost."""
    if "usable" in record:
        return bool(record["usable"])
    final = record["levels"][-1]
    return not final.get("certificate_refusal") and math.isfinite(final["best_cost"])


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
            worst = "worst path " if final.get("per_path") else ""
            print(
                f"campaign: {len(done)}/{len(tasks)} {record['key']}: {final['level']} {worst}IAE "
                f"{final['iae_position_mm']:.4f} mm, Er,max {final['er_max_position_mm']:.4f} "
                f"mm ({record['task_wall_time_s']:.0f} s)"
                + ("" if record_usable(record) else f"; NOT USABLE: {record['refusal']}"),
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
    """Per family, variant, law and level: best seed (the usable one of lowest final cost; of
    all when none is usable), median/min/max, and the seeds whose gains are usable."""
    import numpy as np

    groups: dict[tuple[str, str, str], list[dict]] = {}
    for record in records.values():
        # A record from before the law profiles ran the paper's law.
        key = (record["trajectory_spec"], record["variant"], record.get("law", "paper"))
        groups.setdefault(key, []).append(record)
    rows = []
    for (spec, variant, law), group in sorted(groups.items()):
        usable = [r for r in group if record_usable(r)]
        best = min(usable or group, key=lambda r: r["levels"][-1]["best_cost"])
        for i in range(min(len(r["levels"]) for r in group)):
            row = {
                "trajectory": best.get("name", spec),
                "variant": variant,
                "law": law,
                "seeds": sorted(r["seed"] for r in group),
                "usable_seeds": sorted(r["seed"] for r in usable),
                "best_seed": best["seed"],
                "refusal": "" if usable else best.get("refusal", "not usable"),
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
        "Each cell: the best seed's value (the usable seed of lowest final cost), then median "
        "[min, max] over seeds; of a family (names joined by '+'), the worst path's. Usable: "
        "the seeds whose gains are certified and run every path.",
        "",
        "| trajectory | variant | seeds | level | law | IAE pos (mm) | Er,max pos (mm) | IAE ori "
        "(rad) | Er,max ori (rad) | usable |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        cells = [
            f"{row[f]['best']:.4g}; {row[f]['median']:.4g} [{row[f]['min']:.4g}, "
            f"{row[f]['max']:.4g}]"
            for f in FIGURES
        ]
        usable = f"{len(row['usable_seeds'])} of {len(row['seeds'])}"
        lines.append(
            f"| {row['trajectory']} | {row['variant']} | {len(row['seeds'])} | {row['level']} | "
            f"{row['law']} | " + " | ".join(cells) + f" | {usable} |"
        )
    return "\n".join(lines + [""])


def main(argv=None) -> int:
    from hybrid_mt_ga.tuner_cli import (
        DEFAULT_GENERATIONS,
        DEFAULT_LAW,
        DEFAULT_POPULATION,
        LAW_CHOICES,
        LEVEL_CHOICES,
        NAME_PATTERN,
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
        help="one, two, three, CSV paths or part programs (.ngc); several: one gains set tuned "
        "over them all (a family: the worst path's lag counts), as tune_offline",
    )
    parser.add_argument(
        "--name",
        default=None,
        help="the family's name in the results; default: the trajectories' names joined by '+'",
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
    if args.name is not None and not NAME_PATTERN.fullmatch(args.name):
        parser.error(f"--name {args.name!r}: letters, digits, '_', '-' and '+' only")
    from hybrid_mt_control.gains import LEVELS
    from hybrid_mt_control.trajectories import TrajectoryError
    from hybrid_mt_ga.closed_loop import MachineModel
    from hybrid_mt_ga.tuner_cli import load_trajectories
    from hybrid_mt_ga.tuning import family_name, path_speed_mm_per_s

    machine = MachineModel()
    try:
        paths = load_trajectories(list(args.trajectory), machine)
        if len(paths) > 1:  # a family weighs each path's cost by its speed
            for path in paths:
                path_speed_mm_per_s(path, machine.geometry.platform_radius_mm)
    except (TrajectoryError, ValueError, OSError) as exc:
        print(f"tune_campaign: error: --trajectory: {exc}", file=sys.stderr)
        return 2
    name = args.name or family_name(paths)
    tasks = [
        Task(tuple(args.trajectory), seed, variant, args.law, name)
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
    rows = spread_rows({k: r for k, r in records.items() if k in keys})
    table = rows_markdown(rows)
    (args.output_dir / "results.md").write_text("# Tuning campaign\n\n" + table)
    print(table)
    print(f"campaign: wrote {results} and {args.output_dir / 'results.md'}")
    # One line per variant whose every seed came out unusable (its rows share the verdict).
    failed = {(r["trajectory"], r["variant"], r["law"]): r for r in rows if not r["usable_seeds"]}
    for (family, variant, law), row in failed.items():
        print(
            f"tune_campaign: nothing usable for {family}, variant {variant}, law {law}: no seed "
            f"of {len(row['seeds'])} found usable gains (best seed {row['best_seed']}: "
            f"{row['refusal']})",
            file=sys.stderr,
        )
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
