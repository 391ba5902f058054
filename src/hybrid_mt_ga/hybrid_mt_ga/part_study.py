"""`ros2 run hybrid_mt_ga part_study`: the user's own parts, measured (issue 26).

Three questions, each answered with the in-process simulator and the graph's limits:

1. Does a part program tune to gains that work on it? Each example program is tuned alone,
   seeds 1..N (``seed_campaign.tune_seeds``, the tune_offline defaults): per seed, certified or
   not, IAE, Er,max and the true distance of the tool to the programmed geometry (mm); best,
   median.
2. Does the general set (``config/gains_general.yaml``) run every path, and how does it compare
   with gains_one.yaml there? On each program and paper path: certified, stopped or not, IAE,
   Er,max, and the true distance on the programs.
3. Does the graph's default allocation (the GA with the recommended profile) hurt with the
   general set? Er,max with it over GA seeds 1..M as a ratio to mu = (1, 1): median, range.

Writes part_study.json and part_study.md into --output-dir (default docs/results/parts).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
PROGRAMS = ("pocket", "helix", "five_axis")
PAPER_PATHS = ("one", "two", "three")
CONFIG = ROOT / "src/hybrid_mt_bringup/config"
PROG = "part_study"


def program_path(name: str) -> Path:
    return ROOT / "examples/programs" / f"{name}.ngc"


def load(name: str):
    """(trajectory, program or None) of a paper path or an example program."""
    from hybrid_mt_control.feed_planning import plan_program_file
    from hybrid_mt_control.trajectories import paper_trajectory

    if name in PAPER_PATHS:
        return paper_trajectory(name), None
    planned = plan_program_file(program_path(name), 0.02)
    return planned.trajectory, planned.program


def run_figures(trajectory, program, gains, machine, allocator=None) -> dict:
    """One run's figures: stopped or not, IAE, Er,max and, on a program, the true distance."""
    import numpy as np

    from hybrid_mt_control.feed_planning import distance_to_program
    from hybrid_mt_ga.closed_loop import simulate

    run = simulate(trajectory, gains, machine, allocator)
    row = {
        "stopped": run.reason[0] or None,
        "iae_position_mm": float(run.iae_position[0]),
        "er_max_position_mm": float(run.er_max_position[0]),
        "iae_orientation_rad": float(run.iae_orientation[0]),
        "er_max_orientation_rad": float(run.er_max_orientation[0]),
    }
    if program is not None and run.diverged_at[0] < 0:
        true = distance_to_program(run.tool_pose[0, :, :3], program)
        row["true_distance_max_mm"] = float(np.max(true))
        row["true_distance_mean_mm"] = float(np.mean(true))
    return row


def certified(gains, trajectory, machine) -> str:
    """'' when certified on ``trajectory``, else the refusal."""
    from hybrid_mt_control.stability import certify
    from hybrid_mt_ga.tuning import CERTIFICATE_LIMITS, DEFAULT_LAW, certificate_model

    loop = certificate_model(machine)
    return certify(gains, loop, trajectory, CERTIFICATE_LIMITS[DEFAULT_LAW], False).refusal


def per_program_tuning(seeds: list[int], machine) -> list[dict]:
    import numpy as np

    from hybrid_mt_ga.seed_campaign import tune_seeds

    rows = []
    for name in PROGRAMS:
        trajectory, program = load(name)
        started = time.perf_counter()
        campaign = tune_seeds(trajectory, seeds, machine=machine)
        wall = time.perf_counter() - started
        per_seed = []
        for outcome in campaign.outcomes:
            figures = run_figures(trajectory, program, outcome.gains, machine)
            per_seed.append({"seed": outcome.seed, "usable": outcome.usable, **figures})
            print(f"  {name} seed {outcome.seed}: {per_seed[-1]}", file=sys.stderr, flush=True)
        iae = [r["iae_position_mm"] for r in per_seed]
        true = [r.get("true_distance_max_mm", float("inf")) for r in per_seed]
        best = int(np.argmin(iae))
        rows.append(
            {
                "program": name,
                "per_seed": per_seed,
                "all_usable": all(r["usable"] for r in per_seed),
                "best_seed": per_seed[best]["seed"],
                "best_iae_mm": iae[best],
                "best_true_distance_max_mm": true[best],
                "median_iae_mm": float(np.median(iae)),
                "median_true_distance_max_mm": float(np.median(true)),
                "wall_s": wall,
            }
        )
    return rows


def general_against_one(machine) -> list[dict]:
    from hybrid_mt_ga.gains_file import read_gains_file

    sets = {
        name: read_gains_file(CONFIG / f"gains_{name}.yaml").applied()
        for name in ("general", "one")
    }
    rows = []
    for path in PAPER_PATHS + PROGRAMS:
        trajectory, program = load(path)
        row: dict = {"path": path}
        for label, gains in sets.items():
            row[label] = {
                "certificate_refusal": certified(gains, trajectory, machine),
                **run_figures(trajectory, program, gains, machine),
            }
        rows.append(row)
        print(f"  {path}: {row}", file=sys.stderr, flush=True)
    return rows


def default_allocation(ga_seeds: int, machine) -> list[dict]:
    import numpy as np

    from hybrid_mt_ga.allocation import RECOMMENDED_GA_OPTIONS, make_allocator
    from hybrid_mt_ga.gains_file import read_gains_file

    gains = read_gains_file(CONFIG / "gains_general.yaml").applied()
    rows = []
    for path in PAPER_PATHS + PROGRAMS:
        trajectory, program = load(path)
        without = run_figures(trajectory, program, gains, machine)
        ratios, stops = [], 0
        for seed in range(1, ga_seeds + 1):
            allocator = make_allocator("ga", seed=seed, ga_options=RECOMMENDED_GA_OPTIONS)
            run = run_figures(trajectory, program, gains, machine, allocator)
            stops += run["stopped"] is not None
            ratios.append(run["er_max_position_mm"] / without["er_max_position_mm"])
        rows.append(
            {
                "path": path,
                "er_max_mm_without": without["er_max_position_mm"],
                "er_max_ratio": [float(np.median(ratios)), min(ratios), max(ratios)],
                "stopped": stops,
                "ga_seeds": ga_seeds,
            }
        )
        print(f"  {path}: {rows[-1]}", file=sys.stderr, flush=True)
    return rows


def markdown(record: dict) -> str:
    lines = ["# Part programs and the general gains set (issue 26)", ""]

    def measured_by(question: str) -> list[str]:
        command, date = record["commands"][question]
        return [f"`{command}`, {date}.", ""]

    if record.get("tuning"):
        lines += [
            "## Each example program tuned alone (tune_offline defaults)",
            "",
            *measured_by("tuning"),
            "| program | seeds usable | best seed | best IAE (mm) | best true max (mm) | "
            "median IAE (mm) | median true max (mm) | wall (s) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in record["tuning"]:
            usable = sum(s["usable"] for s in r["per_seed"])
            lines.append(
                f"| {r['program']} | {usable} of {len(r['per_seed'])} | {r['best_seed']} | "
                f"{r['best_iae_mm']:.4f} | {r['best_true_distance_max_mm']:.4f} | "
                f"{r['median_iae_mm']:.4f} | {r['median_true_distance_max_mm']:.4f} | "
                f"{r['wall_s']:.0f} |"
            )
        lines.append("")
    if record.get("general"):
        lines += [
            "## gains_general.yaml against gains_one.yaml (mu = 1)",
            "",
            *measured_by("general"),
            "| path | set | certified | stopped | IAE (mm) | Er,max (mm) | true max (mm) |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in record["general"]:
            for label in ("general", "one"):
                f = r[label]
                true = f.get("true_distance_max_mm")
                lines.append(
                    f"| {r['path']} | {label} | {'yes' if not f['certificate_refusal'] else 'no'}"
                    f" | {f['stopped'] or 'no'} | {f['iae_position_mm']:.4f} | "
                    f"{f['er_max_position_mm']:.4f} | "
                    + (f"{true:.4f}" if true is not None else "-")
                    + " |"
                )
        lines.append("")
    if record.get("allocation"):
        lines += [
            "## The default allocation (GA, recommended profile) with gains_general.yaml",
            "",
            *measured_by("allocation"),
            "Er,max with the allocation over GA seeds, as a ratio to mu = (1, 1).",
            "",
            "| path | Er,max without (mm) | ratio median [min, max] | runs stopped |",
            "|---|---|---|---|",
        ]
        for r in record["allocation"]:
            med, lo, hi = r["er_max_ratio"]
            lines.append(
                f"| {r['path']} | {r['er_max_mm_without']:.4f} | {med:.3f} [{lo:.3f}, {hi:.3f}] "
                f"| {r['stopped']} of {r['ga_seeds']} |"
            )
        lines.append("")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--seeds", type=int, default=4, help="tuning seeds per program (1..N)")
    parser.add_argument("--ga-seeds", type=int, default=8, help="allocation GA seeds (1..M)")
    parser.add_argument(
        "--only",
        choices=("tuning", "general", "allocation"),
        nargs="+",
        default=["tuning", "general", "allocation"],
        help="which of the three questions to answer",
    )
    parser.add_argument(
        "--output-dir", type=Path, default=ROOT / "docs/results/parts", help="results folder"
    )
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.seeds < 1 or args.ga_seeds < 1:
        print(f"{PROG}: error: --seeds and --ga-seeds: at least 1", file=sys.stderr)
        return 2
    if not (CONFIG / "gains_general.yaml").is_file() and set(args.only) - {"tuning"}:
        print(f"{PROG}: error: {CONFIG / 'gains_general.yaml'}: no such file", file=sys.stderr)
        return 2
    from hybrid_mt_ga.closed_loop import MachineModel

    machine = MachineModel()
    # --only answers some questions: the others keep what an earlier run wrote.
    previous = args.output_dir / "part_study.json"
    record: dict = json.loads(previous.read_text()) if previous.is_file() else {}
    command = "part_study " + " ".join(argv if argv is not None else sys.argv[1:])
    # Each answer keeps the command and date that measured it.
    record.setdefault("commands", {}).update(
        {q: (command, time.strftime("%Y-%m-%d")) for q in args.only}
    )
    if "tuning" in args.only:
        record["tuning"] = per_program_tuning(list(range(1, args.seeds + 1)), machine)
    if "general" in args.only:
        record["general"] = general_against_one(machine)
    if "allocation" in args.only:
        record["allocation"] = default_allocation(args.ga_seeds, machine)
    args.output_dir.mkdir(parents=True, exist_ok=True)
    (args.output_dir / "part_study.json").write_text(json.dumps(record, indent=2))
    (args.output_dir / "part_study.md").write_text(markdown(record))
    print(markdown(record))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
