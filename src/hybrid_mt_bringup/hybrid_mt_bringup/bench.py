"""`make bench`: speed figures of the stack, written to out/bench/bench.json.

Every figure is measured in this run on this machine; targets are compared as ratios measured
in the same run where the target is a ratio, so a noisy shared machine slows both sides alike.
Each entry: name, value, unit, target (text), met (bool or null when there is no target).

    python -m hybrid_mt_bringup.bench [--only BENCH ...] [--output out/bench/bench.json]
        [--realtime-s 120]   # BENCH: kinematics tuning allocation console part_program graph;
                             # realtime alone
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from hybrid_mt_bringup.bench_figures import Figure, best_time, figure
from hybrid_mt_bringup.bench_graph import bench_graph
from hybrid_mt_bringup.bench_realtime import bench_realtime

if TYPE_CHECKING:
    import numpy as np

# The stack's modules compile numba kernels on import (about 4 s) and numpy takes a few tenths:
# each bench imports what it uses, so --help answers at once.


def workspace_poses(n: int, seed: int = 0) -> np.ndarray:
    import numpy as np

    from hybrid_mt_control.kinematics import PlatformGeometry

    rng = np.random.default_rng(seed)
    home = PlatformGeometry().home_pose()
    spread = np.array([15.0, 15.0, 10.0, np.radians(6), np.radians(6), np.radians(6)])
    return home + rng.uniform(-1, 1, (n, 6)) * spread


def bench_kinematics() -> list[Figure]:
    import numpy as np

    from hybrid_mt_control.kinematics import (
        PlatformGeometry,
        forward_kinematics,
        inverse_kinematics,
    )
    from hybrid_mt_control.trajectories import paper_trajectory

    geometry = PlatformGeometry()
    poses = workspace_poses(4000)
    lengths = inverse_kinematics(poses, geometry)
    start = poses + np.array([0.05, -0.05, 0.05, 1e-3, -1e-3, 1e-3])  # a warm start nearby
    n_loop = 400
    ik_batch = best_time(lambda: inverse_kinematics(poses, geometry), 5) / len(poses)
    ik_loop = (
        best_time(lambda: [inverse_kinematics(p, geometry) for p in poses[:n_loop]], 3) / n_loop
    )
    fk_batch = best_time(lambda: forward_kinematics(lengths, geometry, start), 5) / len(poses)
    fk_loop = (
        best_time(
            lambda: [forward_kinematics(lengths[k], geometry, start[k]) for k in range(n_loop)], 3
        )
        / n_loop
    )
    # Newton iterations with warm start along trajectory three (platform under the tool).
    traj = paper_trajectory("three")
    platform = traj.pose.copy()
    platform[:, :2] = 0.0
    legs = inverse_kinematics(platform, geometry)
    iterations, previous = [], platform[0]
    for k in range(traj.n_samples):
        result = forward_kinematics(legs[k], geometry, previous)
        iterations.append(int(result.iterations))
        previous = result.pose
    ik_ratio, fk_ratio = ik_loop / ik_batch, fk_loop / fk_batch
    return [
        figure("kinematics.ik_batch_throughput", 1 / ik_batch, "poses/s", batch=len(poses)),
        figure("kinematics.ik_loop_throughput", 1 / ik_loop, "poses/s"),
        figure("kinematics.ik_batch_speedup", ik_ratio, "x", ">= 20x the loop", ik_ratio >= 20),
        figure("kinematics.fk_batch_throughput", 1 / fk_batch, "poses/s", batch=len(poses)),
        figure("kinematics.fk_loop_throughput", 1 / fk_loop, "poses/s"),
        figure("kinematics.fk_batch_speedup", fk_ratio, "x", ">= 20x the loop", fk_ratio >= 20),
        figure(
            "kinematics.fk_warm_iterations_median",
            statistics.median(iterations),
            "iterations",
            note="trajectory three, warm start from the previous sample",
        ),
        figure("kinematics.fk_warm_iterations_max", max(iterations), "iterations"),
    ]


def bench_tuning() -> list[Figure]:
    from hybrid_mt_ga import tuning_bench

    return tuning_bench.figures()


def bench_allocation() -> list[Figure]:
    try:
        from hybrid_mt_ga import allocation_bench
    except ImportError:  # the allocation issue adds it
        return []
    return allocation_bench.figures()


def get_share(package: str) -> str:
    from ament_index_python.packages import get_package_share_directory

    return get_package_share_directory(package)


#: The issue's bound for a refusal, a --help and a dead node's report, s.
CONSOLE_TARGET_S = 2.0


def _wall_s(command: list[str], repeats: int = 3) -> tuple[float, int]:
    """(median wall time of ``command`` over ``repeats`` runs, s; its last exit status)."""
    import subprocess

    times, code = [], 0
    for _ in range(repeats):
        began = time.perf_counter()
        code = subprocess.run(command, capture_output=True, timeout=120).returncode
        times.append(time.perf_counter() - began)
    return statistics.median(times), code


def synthetic_program(lines: int, seed: int = 1) -> str:
    """A part program of ``lines`` motion blocks (two G1 of 0.5-3 mm with z steps, then a G2/G3
    R arc, repeated) wandering inside +/-40 mm of the datum: the planner's benchmark load."""
    import numpy as np

    rng = np.random.default_rng(seed)
    out = ["G21 G90 G17", "G0 X0 Y0 Z0", "F600"]
    x = y = 0.0
    for i in range(lines):
        nx = float(np.clip(x + rng.uniform(-3, 3), -40, 40))
        ny = float(np.clip(y + rng.uniform(-3, 3), -40, 40))
        chord = float(np.hypot(nx - x, ny - y))
        if i % 3 == 2 and chord > 1e-3:
            out.append(f"G{2 + i % 2} X{nx:.3f} Y{ny:.3f} R{chord / 2 + 0.5:.3f}")
        else:
            out.append(f"G1 X{nx:.3f} Y{ny:.3f} Z{rng.uniform(-2, 2):.3f}")
        x, y = nx, ny
    out.append("M30")
    return "\n".join(out) + "\n"


def bench_part_program() -> list[Figure]:
    """Parsing and feed planning of a 1000-line program (median of 3 after a warm-up), and the
    planned result checked on all eight drives at every sample."""
    from hybrid_mt_control.feed_planning import AxisLimits, limit_violations, plan_program
    from hybrid_mt_control.machine import load_machine
    from hybrid_mt_control.part_program import parse_program

    machine = load_machine()
    limits = AxisLimits.from_machine(machine)
    text = synthetic_program(1000)

    def plan():
        program = parse_program(text, "synthetic.ngc", machine.program_datum_mm)
        return plan_program(
            program,
            machine.control_period_s,
            limits,
            machine.geometry,
            machine.base_travel_mm,
            rapid_feed_mm_s=machine.rapid_feed_mm_min / 60.0,
        )

    plan()
    times = []
    for _ in range(3):
        start = time.perf_counter()
        planned = plan()
        times.append(time.perf_counter() - start)
    seconds = statistics.median(times)
    violations = limit_violations(
        planned.trajectory.pose,
        machine.control_period_s,
        machine.geometry,
        limits,
        planned.feed_mm_s,
    )
    return [
        figure(
            "part_program.plan_1000_lines_s",
            seconds,
            "s",
            "<= 1 s",
            seconds <= 1.0,
            samples=planned.trajectory.n_samples,
        ),
        figure(
            "part_program.limit_violations",
            float(len(violations)),
            "samples x axes",
            "0",
            not violations,
        ),
    ]


def bench_console() -> list[Figure]:
    """What a user waits for at the console: the runner refusing a bad setting (a name, and an
    unreachable CSV trajectory, the slowest check: it loads the kinematics), and the slowest
    --help of every installed executable."""
    import tempfile

    import numpy as np
    from ament_index_python.packages import get_package_prefix

    runner = [sys.executable, "-m", "hybrid_mt_bringup.runner", "--until-finished"]
    figures = []
    with tempfile.TemporaryDirectory() as tmp:
        csv = Path(tmp) / "far.csv"
        t = np.arange(0.0, 2.0, 0.02)
        csv.write_text(
            "t_s,x_mm,y_mm,z_mm,alpha_rad,beta_rad,gamma_rad\n"
            + "".join(f"{s:.2f},0,0,{257.5 + 100 * s:.3f},0,0,0\n" for s in t)
        )
        gains = Path(get_share("hybrid_mt_bringup")) / "config" / "gains_one.yaml"
        cases = {
            "trajectory_name": ["trajectory:=four"],
            "unreachable_csv": [f"trajectory:={csv}", f"gains_file:={gains}"],
        }
        for name, arguments in cases.items():
            took, code = _wall_s(runner + arguments)
            figures.append(
                figure(
                    f"console.refusal_{name}_s",
                    took,
                    "s",
                    f"<= {CONSOLE_TARGET_S:g} s, exit 2",
                    took <= CONSOLE_TARGET_S and code == 2,
                )
            )
    slowest, which = 0.0, ""
    for package in ("hybrid_mt_control", "hybrid_mt_ga", "hybrid_mt_sim", "hybrid_mt_bringup"):
        lib = Path(get_package_prefix(package)) / "lib" / package
        for exe in sorted(p for p in lib.iterdir() if p.is_file() and os.access(p, os.X_OK)):
            took, code = _wall_s([str(exe), "--help"], repeats=1)
            if took > slowest or code != 0:
                slowest, which = max(took, slowest), exe.name + ("" if code == 0 else " (failed)")
    figures.append(
        figure(
            "console.help_slowest_s",
            slowest,
            "s",
            f"<= {CONSOLE_TARGET_S:g} s, exit 0",
            slowest <= CONSOLE_TARGET_S and "failed" not in which,
            executable=which,
        )
    )
    return figures


BENCHES = {
    "kinematics": bench_kinematics,
    "tuning": bench_tuning,
    "allocation": bench_allocation,
    "console": bench_console,
    "part_program": bench_part_program,
    "graph": bench_graph,
    # Section 3 of graph alone (its figures keep their graph. names); not in the default run.
    "realtime": bench_realtime,
}
#: Run by default: every bench once (graph includes realtime).
DEFAULT_BENCHES = ["kinematics", "tuning", "allocation", "console", "part_program", "graph"]


def machine_info() -> dict:
    import numpy as np

    return {
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "numpy": np.__version__,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="bench",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--only",
        nargs="*",
        default=DEFAULT_BENCHES,
        choices=list(BENCHES),
        help="benches to run (realtime is the realtime section of graph alone)",
    )
    parser.add_argument(
        "--output",
        type=Path,
        default=Path("out/bench/bench.json"),
        help="JSON file of the figures (figures already in it and not run now are kept)",
    )
    parser.add_argument(
        "--realtime-s",
        type=float,
        default=120.0,
        help="length of the realtime window of graph / realtime, s",
    )
    args = parser.parse_args(argv)
    timed = {"graph", "realtime"}
    existing = {}
    if args.output.exists():
        existing = {f["name"]: f for f in json.loads(args.output.read_text()).get("figures", [])}
    for name in args.only:
        print(f"bench: {name} ...", flush=True)
        run = BENCHES[name]
        for fig in run(args.realtime_s) if name in timed else run():
            existing[fig["name"]] = fig
            mark = "" if fig["met"] is None else ("  [met]" if fig["met"] else "  [NOT MET]")
            target = f"  target {fig['target']}" if fig["target"] else ""
            value = "n/a" if fig["value"] is None else f"{fig['value']:.6g}"
            print(f"  {fig['name']:<48} {value:>14} {fig['unit']}{target}{mark}", flush=True)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(
        json.dumps({"machine": machine_info(), "figures": list(existing.values())}, indent=2)
    )
    print(f"bench: wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
