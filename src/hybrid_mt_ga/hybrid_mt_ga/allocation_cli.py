"""`ros2 run hybrid_mt_ga compare_allocation`: Tables 9, 10 and 11 of the paper, and mu(t).

For trajectories one and three (two has no x-y motion: the allocation is irrelevant there) it
runs the in-process closed loop at the CCPM level with the tuned gains, without allocation
(mu = (1, 1)), with the paper's online GA (Table 8; mu_allocator's profile paper, not the graph's
default recommended) and with the exact optimum, and writes to --output-dir (default
out/allocation):

    allocation_tables.md   IAE and Er,max (position, orientation) per strategy, the form of
                           Tables 9-11, with the paper's values beside them
    allocation.json        the same numbers, plus the GA/exact objective ratio over all steps
    mu_<trajectory>_<strategy>.csv   t_s, mu_x, mu_y per step

Gains: --gains-dir with gains_<trajectory>.yaml (tune_offline's output); default out/tuning if
it has them, else the shipped hybrid_mt_bringup config.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

# numpy and the model (numba kernels) are imported after the arguments are parsed, so --help
# answers at once.
STRATEGIES = (("fixed", "CCPM"), ("ga", "CCPM(GA)"), ("exact", "CCPM(exact)"))
#: The paper's published values (Tables 9, 10, 11): (IAE, Er,max); orientation for three.
PAPER = {
    "one": {"fixed": (0.0972, 0.3737), "ga": (0.11, 0.264)},
    "three": {"fixed": (0.0788, 0.4247), "ga": (0.0903, 0.2343)},
    "three_orientation": {"fixed": (0.0154, 0.0704), "ga": (0.0154, 0.0704)},
}


def default_gains_dir() -> Path:
    local = Path("out/tuning")
    if all((local / f"gains_{t}.yaml").exists() for t in ("one", "three")):
        return local
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory("hybrid_mt_bringup")) / "config"


def objective_ratios(trajectory, platform_poses: np.ndarray, seed: int) -> dict:
    """GA objective / exact objective at every step with an x-y part, at the poses of a run."""
    import numpy as np

    from hybrid_mt_ga.allocation import allocate

    increments = trajectory.increments
    ratios = []
    for n in range(trajectory.n_samples - 1):
        ga = allocate("ga", increments[n], platform_poses[n], seed=seed, step_index=n)
        exact = allocate("exact", increments[n], platform_poses[n])
        if ga.relevant and exact.objective_mm2 > 0:
            ratios.append(ga.objective_mm2 / exact.objective_mm2)
    r = np.array(ratios)
    return {
        "steps": int(r.size),
        "median": float(np.median(r)),
        "p95": float(np.percentile(r, 95)),
        "worst": float(r.max()),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="compare_allocation",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--gains-dir",
        type=Path,
        default=None,
        help="folder with gains_one.yaml and gains_three.yaml; None: out/tuning if it has "
        "them, else the shipped hybrid_mt_bringup config",
    )
    parser.add_argument(
        "--output-dir", type=Path, default=Path("out/allocation"), help="folder for the results"
    )
    parser.add_argument("--seed", type=int, default=1, help="seed of the online GA's streams")
    args = parser.parse_args(argv)
    import numpy as np

    from hybrid_mt_control.trajectories import paper_trajectory
    from hybrid_mt_ga.allocation import PAPER_GA_OPTIONS, make_allocator
    from hybrid_mt_ga.closed_loop import MachineModel, simulate
    from hybrid_mt_ga.gains_file import GainsFileError, read_gains_file

    gains_dir = args.gains_dir or default_gains_dir()
    machine = MachineModel()
    out = args.output_dir
    out.mkdir(parents=True, exist_ok=True)
    results: dict = {"gains_dir": str(gains_dir), "seed": args.seed, "trajectories": {}}
    lines = [
        "# Motion allocation (form of Tables 9, 10, 11)",
        "",
        f"In-process closed loop, CCPM gains from {gains_dir}, GA seed {args.seed}. GA = the "
        "paper's GA (Table 8; allocation_profile paper, not the graph's default recommended).",
        "",
    ]
    for name in ("one", "three"):
        try:
            gains = read_gains_file(gains_dir / f"gains_{name}.yaml").applied()
        except GainsFileError as exc:
            print(f"compare_allocation: error: {exc}", file=sys.stderr)
            return 2
        trajectory = paper_trajectory(name)
        runs = {}
        for strategy, _label in STRATEGIES:
            allocator = make_allocator(strategy, seed=args.seed, ga_options=PAPER_GA_OPTIONS)
            res = simulate(trajectory, gains, machine, allocator)
            runs[strategy] = res
            np.savetxt(
                out / f"mu_{name}_{strategy}.csv",
                np.column_stack([trajectory.time_s, res.mu[0]]),
                delimiter=",",
                header="t_s,mu_x,mu_y",
                comments="",
            )
        entry = {
            s: {
                "iae_position_mm": float(r.iae_position[0]),
                "er_max_position_mm": float(r.er_max_position[0]),
                "iae_orientation_rad": float(r.iae_orientation[0]),
                "er_max_orientation_rad": float(r.er_max_orientation[0]),
                "diverged_at": int(r.diverged_at[0]),
                "mu_mean": [float(v) for v in np.nanmean(r.mu[0, :-1], axis=0)],
                "mu_min": [float(v) for v in np.nanmin(r.mu[0, :-1], axis=0)],
            }
            for s, r in runs.items()
        }
        entry["ga_over_exact_objective"] = objective_ratios(
            trajectory, runs["ga"].platform_pose[0], args.seed
        )
        results["trajectories"][name] = entry
        table = {"one": 9, "three": 10}[name]
        lines += [
            f"## Trajectory {name} (position: Table {table})",
            "",
            "| run | IAE (mm) | Er,max (mm) | paper IAE | paper Er,max |",
            "|---|---|---|---|---|",
        ]
        for strategy, label in STRATEGIES:
            e = entry[strategy]
            paper = PAPER[name].get(strategy)
            ptxt = f"{paper[0]} | {paper[1]}" if paper else "- | -"
            lines.append(
                f"| {label} | {e['iae_position_mm']:.4f} | {e['er_max_position_mm']:.4f} | {ptxt} "
                "|"
            )
        if name == "three":
            lines += [
                "",
                "Orientation (Table 11, rad; the paper's unit is not stated):",
                "",
                "| run | IAE | Er,max | paper IAE | paper Er,max |",
                "|---|---|---|---|---|",
            ]
            for strategy, label in STRATEGIES:
                e = entry[strategy]
                paper = PAPER["three_orientation"].get(strategy)
                ptxt = f"{paper[0]} | {paper[1]}" if paper else "- | -"
                lines.append(
                    f"| {label} | {e['iae_orientation_rad']:.5f} | "
                    f"{e['er_max_orientation_rad']:.5f} | {ptxt} |"
                )
        q = entry["ga_over_exact_objective"]
        lines += [
            "",
            f"GA objective / exact objective over {q['steps']} steps: median {q['median']:.6f}, "
            f"95th percentile {q['p95']:.6f}, worst {q['worst']:.6f}.",
            "",
        ]
    (out / "allocation.json").write_text(json.dumps(results, indent=2))
    (out / "allocation_tables.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(
        f"compare_allocation: wrote {out / 'allocation_tables.md'}, {out / 'allocation.json'} and "
        "mu_*.csv"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
