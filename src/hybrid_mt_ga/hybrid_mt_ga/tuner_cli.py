"""`ros2 run hybrid_mt_ga tune_offline`: loop-wise GA tuning of the CCPM gains, no ROS graph.

Examples:
    tune_offline --trajectory three --seed 1
    tune_offline --paper-tables            # all three paper trajectories, Tables 3/5/7 form

Writes, under --output-dir (default out/tuning):
    gains_<trajectory>.yaml   ROS parameter file for ccpm_controller (``ros__parameters``)
    tuning_<trajectory>.json  gains, IAE and Er,max per level, evaluations, wall time, seed
    tables.md                 (with --paper-tables) the tables in the form of Tables 3, 5, 7
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from hybrid_mt_control.control_law import GAIN_AXES, LEVEL_NAMES, LEVELS
from hybrid_mt_control.trajectories import (
    PAPER_TRAJECTORIES,
    TrajectoryError,
    check_feasibility,
    load_trajectory,
)
from hybrid_mt_ga.closed_loop import MachineModel
from hybrid_mt_ga.gains_file import write_gains_file
from hybrid_mt_ga.genome import GASettings
from hybrid_mt_ga.tuning import DEFAULT_RANGES, TuningOutcome, tune_loopwise

#: bench.py still imports the writer under this name; gains_file owns it.
write_gains_yaml = write_gains_file


def summary(outcome: TuningOutcome, settings: GASettings) -> dict:
    return {
        "trajectory": outcome.trajectory,
        "seed": outcome.seed,
        "ga_settings": {
            "population": settings.population,
            "generations": settings.generations,
            "pc": settings.pc,
            "pm": settings.pm,
            "scaling_c": settings.scaling_c,
            "elitism": settings.elitism,
        },
        "gain_axes": list(GAIN_AXES),
        "levels": [level.summary() for level in outcome.levels],
        "evaluations": outcome.evaluations,
        "wall_time_s": outcome.wall_time_s,
        "cancelled": outcome.cancelled,
    }


def table_markdown(outcome: TuningOutcome) -> str:
    """One trajectory's results in the form of Tables 3, 5, 7 (gains, IAE, Er,max per level)."""
    axes = [
        i
        for i, a in enumerate(GAIN_AXES)
        if any(getattr(lv.gains, f)[i] != 0.0 for lv in outcome.levels for f in ("kc", "ke", "kv"))
    ]
    lines = [
        f"### Trajectory {outcome.trajectory} (seed {outcome.seed})",
        "",
        "| level | axis | Kv | Ke | Kc | IAE pos (mm) | Er,max pos (mm) | IAE ori (rad) | Er,max "
        "ori (rad) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for lv in outcome.levels:
        for row, i in enumerate(axes):
            idx = (
                (
                    f"{lv.iae_position_mm:.4f} | {lv.er_max_position_mm:.4f} | "
                    f"{lv.iae_orientation_rad:.5f} | {lv.er_max_orientation_rad:.5f}"
                )
                if row == 0
                else " | | | "
            )
            name = LEVEL_NAMES[lv.level] if row == 0 else ""
            lines.append(
                f"| {name} | {GAIN_AXES[i]} | {lv.gains.kv[i]:.4g} | {lv.gains.ke[i]:.4g} | "
                f"{lv.gains.kc[i]:.4g} | {idx} |"
            )
    bound = sorted({g for lv in outcome.levels for g in lv.gains_on_bound})
    lines += [
        "",
        f"Gains that ended on a search bound: {', '.join(bound) if bound else 'none'}.",
        f"Evaluations: {outcome.evaluations}; wall time {outcome.wall_time_s:.1f} s.",
        "",
    ]
    return "\n".join(lines)


def _progress(stream):
    def report(level, generation, record):
        stream.write(
            f"\r  {LEVEL_NAMES[level]:>4}  generation {generation + 1:3d}  best cost "
            f"{record.best_cost:.6g}  mean {record.mean_cost:.6g}  best so far "
            f"{record.best_cost_so_far:.6g}   "
        )
        stream.flush()

    return report


def run_one(spec: str, args, machine: MachineModel, out_dir: Path) -> TuningOutcome:
    trajectory = load_trajectory(spec)
    check_feasibility(trajectory, machine.geometry, machine.base_travel_mm)
    settings = GASettings(
        population=args.population,
        generations=args.generations,
        pc=args.pc,
        pm=args.pm,
        elitism=args.elitism,
        seed=args.seed,
    )
    level = LEVELS[args.level]
    print(
        f"tuning trajectory {trajectory.name} ({trajectory.description}) up to {args.level}, "
        f"seed {args.seed}, population {settings.population}, {settings.generations} generations"
    )
    started = time.perf_counter()
    outcome = tune_loopwise(
        trajectory,
        level,
        DEFAULT_RANGES,
        settings,
        machine,
        args.bits,
        callback=None if args.quiet else _progress(sys.stderr),
    )
    if not args.quiet:
        sys.stderr.write("\n")
    for lv in outcome.levels:
        print(
            f"  {LEVEL_NAMES[lv.level]:>4}: IAE {lv.iae_position_mm:.4f} mm / "
            f"{lv.iae_orientation_rad:.5f} rad, "
            f"Er,max {lv.er_max_position_mm:.4f} mm / {lv.er_max_orientation_rad:.5f} rad, "
            f"{lv.evaluations} evaluations, {lv.wall_time_s:.1f} s"
            + (f", on bound: {', '.join(lv.gains_on_bound)}" if lv.gains_on_bound else "")
        )
    final_level = outcome.levels[-1].level
    yaml_path = out_dir / f"gains_{trajectory.name}.yaml"
    write_gains_file(
        yaml_path,
        outcome.gains,
        final_level,
        f"CCPM gains tuned by tune_offline on trajectory {trajectory.name}, seed {args.seed}.\n"
        "Arrays ordered x, y, z, alpha, beta, gamma.",
    )
    json_path = out_dir / f"tuning_{trajectory.name}.json"
    json_path.write_text(json.dumps(summary(outcome, settings), indent=2))
    print(f"  wrote {yaml_path} and {json_path} ({time.perf_counter() - started:.1f} s)")
    return outcome


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="tune_offline", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--trajectory",
        default="three",
        help="one, two, three, or a CSV path (t_s,x_mm,...,gamma_rad)",
    )
    parser.add_argument(
        "--paper-tables",
        action="store_true",
        help="tune all three paper trajectories and write tables.md",
    )
    parser.add_argument(
        "--level", default="CCPM", choices=list(LEVELS), help="tune up to this level"
    )
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--population", type=int, default=40)
    parser.add_argument("--generations", type=int, default=60)
    parser.add_argument("--bits", type=int, default=20, help="string bits per gain")
    parser.add_argument("--pc", type=float, default=0.85)
    parser.add_argument("--pm", type=float, default=0.006)
    parser.add_argument("--elitism", type=int, default=0)
    parser.add_argument("--output-dir", type=Path, default=Path("out/tuning"))
    parser.add_argument("--quiet", action="store_true", help="no per-generation progress line")
    args = parser.parse_args(argv)
    machine = MachineModel()
    specs = list(PAPER_TRAJECTORIES) if args.paper_tables else [args.trajectory]
    try:
        outcomes = [run_one(spec, args, machine, args.output_dir) for spec in specs]
    except (TrajectoryError, ValueError, OSError) as exc:
        print(f"tune_offline: error: {exc}", file=sys.stderr)
        return 2
    if args.paper_tables:
        path = args.output_dir / "tables.md"
        path.write_text(
            "# Tuned gains and tracking results (form of Tables 3, 5, 7)\n\n"
            + "\n".join(table_markdown(o) for o in outcomes)
        )
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
