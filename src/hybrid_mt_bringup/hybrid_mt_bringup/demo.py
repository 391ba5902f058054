"""`make demo`: the main job of the stack, on the simulated machine.

1. Gains: out/tuning/gains_three.yaml, tuned offline by the GA (Sec. 3.2, loop-wise US -> CCS ->
   CCPM; one seed) if it does not exist yet (about 80 s on two cores).
2. The whole node graph in lockstep on trajectory three at the CCPM level, four times: without
   motion allocation (mu = (1, 1)), with the paper's online GA allocation (allocation_profile
   paper), with the allocation this project recommends and the graph runs by default (the GA
   with a warm start and a penalty on |dmu|, allocation_profile recommended; docs/allocation.md)
   and with the exact optimum, each as separate processes talking over Fast DDS.
3. The results in the form of the paper's Tables 7, 10 and 11, printed and written to
   out/demo/results.md and out/demo/results.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from hybrid_mt_bringup.graph_run import outcome, run_graph

# The graph runner, the machine and the GA are imported after the arguments are parsed (the GA
# compiles numba kernels on import), so --help answers at once.


def strategies() -> tuple:
    """(strategy, label, extra launch arguments) of the graph runs."""
    from hybrid_mt_ga.allocation import RECOMMENDED_GA_OPTIONS

    return (
        ("fixed", "CCPM (mu = 1, 1)", {}),
        ("ga", "CCPM (paper's GA, allocation_profile paper)", {"allocation_profile": "paper"}),
        (
            "ga",
            f"CCPM (GA, {RECOMMENDED_GA_OPTIONS.describe()}: allocation_profile recommended)",
            {"allocation_profile": "recommended"},
        ),
        ("exact", "CCPM (exact)", {}),
    )


def ensure_gains(path: Path, trajectory: str, seed: int) -> dict | None:
    """Tune if ``path`` is missing; return the tuner's JSON summary when there is one."""
    summary = path.with_name(f"tuning_{trajectory}.json")
    if not path.exists():
        print(f"demo: no gains file {path}: tuning trajectory {trajectory} with the GA first")
        from hybrid_mt_ga import tuner_cli

        # --force: out/tuning may hold other trajectories' results; this run writes the
        # missing gains file (and its summary) deliberately.
        rc = tuner_cli.main(
            [
                "--trajectory",
                trajectory,
                "--seed",
                str(seed),
                "--output-dir",
                str(path.parent),
                "--force",
            ]
        )
        if rc != 0:
            raise SystemExit(f"demo: tuning failed ({rc})")
    else:
        print(f"demo: using gains {path} (delete it to tune again)")
    return json.loads(summary.read_text()) if summary.exists() else None


def verdict(rows: list[dict]) -> str:
    """Whether this run reproduces the paper's claim for its GA allocation (Table 10: Er,max
    down, IAE up about 15 %), and what the recommended configuration did."""
    base, paper, recommended = rows[0], rows[1], rows[2]

    def ratio(row, key):
        return row[key] / base[key] if base[key] > 0 else float("nan")

    er, iae = ratio(paper, "er_max_position_mm"), ratio(paper, "iae_position_mm")
    from hybrid_mt_control.machine import load_machine
    from hybrid_mt_ga.allocation import RECOMMENDED_GA_OPTIONS

    er_rec = ratio(recommended, "er_max_position_mm")
    iae_rec = ratio(recommended, "iae_position_mm")
    outcome = (
        "reproduces here"
        if er < 1.0
        else "does not reproduce here (Eq. 14 minimises the platform's leg motion, not the "
        "contour error, and the paper's GA answers a nearly flat objective with a noisy mu that "
        "moves x-y motion between plants of different dynamics every period)"
    )
    machine = load_machine()
    setting = (
        f"machine.yaml: allocation_input {machine.allocation_input}, split {machine.split}; "
        f"the GA with {RECOMMENDED_GA_OPTIONS.describe()}, allocation_profile recommended, the "
        "graph's default"
    )
    return (
        f"The paper's GA allocation gives Er,max {er:.2f}x and IAE {iae:.2f}x the run without "
        f"allocation: the paper's claim (Er,max down, IAE up about 15 %) {outcome}. "
        f"The recommended configuration ({setting}) gives {er_rec:.2f}x and {iae_rec:.2f}x. "
        "Over 8 GA seeds and five trajectories: docs/allocation.md."
    )


def program_demo(args) -> int:
    """``--program``: the part program through the graph (program_run)."""
    from ament_index_python.packages import get_package_share_directory

    from hybrid_mt_bringup.program_run import run_program
    from hybrid_mt_control.feed_planning import plan_program_file
    from hybrid_mt_control.machine import load_machine
    from hybrid_mt_control.trajectories import TrajectoryError

    if not args.program.is_file():
        print(f"demo: error: --program {args.program}: no such file", file=sys.stderr)
        return 2
    machine = load_machine()
    try:
        # Planned once, here: a refusal names the line before anything starts.
        planned = plan_program_file(args.program, machine.control_period_s, machine)
    except TrajectoryError as error:
        print(f"demo: error: --program {args.program}: {error}", file=sys.stderr)
        return 2
    gains = args.gains or (
        Path(get_package_share_directory("hybrid_mt_bringup")) / "config" / "gains_one.yaml"
    )
    if not gains.is_file():
        print(f"demo: error: --gains {gains}: no such file", file=sys.stderr)
        return 2
    # Without allocation and with the recommended one (the first and third of strategies()).
    chosen = [strategies()[0], strategies()[2]]
    return run_program(planned, args.program, gains, args.out, args.timeout, chosen)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="demo",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--trajectory",
        default="three",
        choices=["one", "two", "three"],
        help="paper trajectory to run",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("out"),
        help="output root: OUT/tuning, OUT/demo, OUT/logs, OUT/report",
    )
    parser.add_argument(
        "--seed", type=int, default=1, help="GA seed of the tuning when there are no gains yet"
    )
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds per graph run")
    parser.add_argument(
        "--program",
        type=Path,
        help="run this part program (G-code, e.g. examples/programs/pocket.ngc) instead: "
        "planned, run through the graph without allocation and with the recommended one, and "
        "judged by its contour error along the programmed path (OUT/demo/program_<name>.*)",
    )
    parser.add_argument(
        "--gains",
        type=Path,
        help="with --program: the gains file (default: the shipped gains of trajectory one, "
        "tuned for x-y-z motion; tune_offline --trajectory <program> tunes your own)",
    )
    args = parser.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if args.program is not None:
        return program_demo(args)
    gains = args.out / "tuning" / f"gains_{args.trajectory}.yaml"
    tuning = ensure_gains(gains, args.trajectory, args.seed)

    rows = []
    for run, (strategy, label, extra) in enumerate(strategies()):
        print(
            f"demo: running the graph (lockstep, trajectory {args.trajectory}, {label}) ...",
            flush=True,
        )
        record = run_graph(
            args.trajectory,
            strategy,
            gains,
            args.out / "logs" / f"demo_{run}_{strategy}",
            args.timeout,
            extra,
        )
        if not (record.finished or record.held):
            print(
                f"demo: the graph did not finish: {record.summary()} "
                f"(logs in {args.out / 'logs'})",
                file=sys.stderr,
            )
            return 1
        # A HOLD is the machine's answer (a safe, reported state), so it is a result: the
        # table says where and why the run stopped, with the indices up to there.
        last = record.last
        rows.append(
            {
                "run": label,
                "strategy": strategy,
                "outcome": outcome(record),
                "steps": len(record.states),
                "iae_position_mm": last.iae_position_mm,
                "er_max_position_mm": last.er_max_position_mm,
                "iae_orientation_rad": last.iae_orientation_rad,
                "er_max_orientation_rad": last.er_max_orientation_rad,
                "wall_time_s": record.wall_time_s,
                "speed_vs_realtime": record.speed_vs_realtime(),
            }
        )
        print(f"demo:   {record.summary()}")

    lines = [f"# Demo: trajectory {args.trajectory} through the node graph (lockstep)", ""]
    if tuning:
        lines += [
            "## Off-line tuned levels (in-process simulator, form of Table 7)",
            "",
            "| level | IAE pos (mm) | Er,max pos (mm) | IAE ori (rad) | Er,max ori (rad) |",
            "|---|---|---|---|---|",
        ]
        for lv in tuning["levels"]:
            lines.append(
                f"| {lv['level']} | {lv['iae_position_mm']:.4f} | {lv['er_max_position_mm']:.4f} "
                "| "
                f"{lv['iae_orientation_rad']:.5f} | {lv['er_max_orientation_rad']:.5f} |"
            )
        lines.append("")
    lines += [
        "## Motion allocation through the graph (form of Tables 10 and 11)",
        "",
        "| run | IAE pos (mm) | Er,max pos (mm) | IAE ori (rad) | Er,max ori (rad) "
        "| x real time | outcome |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['run']} | {r['iae_position_mm']:.4f} | {r['er_max_position_mm']:.4f} | "
            f"{r['iae_orientation_rad']:.5f} | {r['er_max_orientation_rad']:.5f} | "
            f"{r['speed_vs_realtime']:.1f} | {r['outcome']} |"
        )
    lines += ["", verdict(rows)]
    if any(r["outcome"] != "finished" for r in rows):
        lines += [
            "",
            "A run that ends in HOLD stopped safely where the controller's following error passed "
            "its limit (machine.yaml); its indices cover the samples up to there.",
        ]
    text = "\n".join(lines) + "\n"
    out_dir = args.out / "demo"
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "results.md").write_text(text)
    (out_dir / "results.json").write_text(
        json.dumps(
            {
                "trajectory": args.trajectory,
                "gains_file": str(gains),
                "tuning": tuning,
                "graph_runs": rows,
            },
            indent=2,
        )
    )
    print()
    print(text)
    print(f"demo: wrote {out_dir / 'results.md'} and {out_dir / 'results.json'}")
    try:
        # build pulls in the report's dependencies (the package itself loads them lazily).
        from hybrid_mt_bringup.report.build import build_report  # noqa: F401
        from hybrid_mt_bringup.report.cli import main as report_main
    except ImportError:
        return 0
    return report_main(["--out", str(args.out)])


if __name__ == "__main__":
    raise SystemExit(main())
