"""`python -m hybrid_mt_ga.allocation_study`: the online allocation over GA seeds (Tables 10-11).

For each trajectory (the paper's one and three, and the example CSVs not in the paper) with its
committed CCPM gains (docs/results), each allocation reading (``allocation_input``, ``split``)
and each GA profile (the paper's; warm start; the recommended warm start and |dmu| penalty),
the in-process simulator runs the allocation with GA seeds 1..N and reports Er,max and IAE as
ratios to the run without allocation (mu = (1, 1)): median, min and max, with the exact optimum
beside them. Writes a markdown table and a JSON file.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from hybrid_mt_control.control_law import GAIN_AXES, Gains
from hybrid_mt_control.trajectories import load_trajectory
from hybrid_mt_ga.allocation import (
    PAPER_GA_OPTIONS,
    RECOMMENDED_GA_OPTIONS,
    GAOptions,
    make_allocator,
)
from hybrid_mt_ga.closed_loop import MachineModel, simulate

ROOT = Path(__file__).resolve().parents[3]
#: (trajectory, results JSON with its CCPM gains), relative to the repository.
CASES = (
    ("one", "docs/results/tuning_one.json"),
    ("three", "docs/results/tuning_three.json"),
    ("examples/trajectories/lemniscate.csv", "docs/results/own/tuning_lemniscate.json"),
    ("examples/trajectories/rounded_square.csv", "docs/results/own/tuning_rounded_square.json"),
)
READINGS = (("command", "literal"), ("command", "plant_normalised"), ("reference", "literal"))
PROFILES = (
    ("paper's GA", PAPER_GA_OPTIONS),
    ("warm start", GAOptions(warm_start=True)),
    ("recommended", RECOMMENDED_GA_OPTIONS),
)


def committed_gains(results: Path) -> Gains:
    gains = json.loads(results.read_text())["levels"][-1]["gains"]
    return Gains(
        *(
            np.array([gains[f"{family}_{axis}"] for axis in GAIN_AXES])
            for family in ("kc", "ke", "kv")
        )
    )


def study(root: Path, seeds: int) -> list[dict]:
    rows = []
    for name, results in CASES:
        trajectory = load_trajectory(str(root / name) if name.endswith(".csv") else name)
        gains = committed_gains(root / results)
        for allocation_input, split in READINGS:
            machine = MachineModel(allocation_input=allocation_input, split=split)
            base = simulate(trajectory, gains, machine)
            exact = simulate(trajectory, gains, machine, make_allocator("exact"))

            def ratios(run):
                return (
                    run.er_max_position[0] / base.er_max_position[0],
                    run.iae_position[0] / base.iae_position[0],
                )

            for profile, options in PROFILES:
                runs = [
                    simulate(
                        trajectory,
                        gains,
                        machine,
                        make_allocator("ga", seed=seed, ga_options=options),
                    )
                    for seed in range(1, seeds + 1)
                ]
                er, iae = np.array([ratios(r) for r in runs]).T
                rows.append(
                    {
                        "trajectory": Path(name).stem,
                        "allocation_input": allocation_input,
                        "split": split,
                        "ga": profile,
                        "ga_options": options._asdict(),
                        "seeds": seeds,
                        "er_max_mm_without": float(base.er_max_position[0]),
                        "iae_mm_without": float(base.iae_position[0]),
                        "er_max_ratio": [float(np.median(er)), float(er.min()), float(er.max())],
                        "iae_ratio": [float(np.median(iae)), float(iae.min()), float(iae.max())],
                        "exact_ratio": [float(x) for x in ratios(exact)],
                        "diverged_or_held": int(sum(r.diverged_at[0] >= 0 for r in runs)),
                        "mean_abs_dmu": float(
                            np.median([np.nanmean(np.abs(np.diff(r.mu[0, :, 0]))) for r in runs])
                        ),
                    }
                )
                print(_line(rows[-1]), flush=True)
    return rows


def _line(row: dict) -> str:
    er, iae = row["er_max_ratio"], row["iae_ratio"]
    return (
        f"| {row['trajectory']} | {row['allocation_input']} | {row['split']} | {row['ga']} | "
        f"{row['er_max_mm_without']:.4f} | {er[0]:.2f} ({er[1]:.2f}-{er[2]:.2f}) | "
        f"{row['iae_mm_without']:.4f} | {iae[0]:.2f} ({iae[1]:.2f}-{iae[2]:.2f}) | "
        f"{row['exact_ratio'][0]:.2f} / {row['exact_ratio'][1]:.2f} | {row['mean_abs_dmu']:.4f} | "
        f"{row['diverged_or_held']} |"
    )


HEADER = (
    "| trajectory | allocation_input | split | GA | Er,max without (mm) | Er,max ratio median "
    "(min-max) | IAE without (mm) | IAE ratio median (min-max) | exact: Er,max / IAE ratio | "
    "mean abs dmu | diverged or held |\n|---|---|---|---|---|---|---|---|---|---|---|"
)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="allocation_study",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--seeds", type=int, default=8, help="GA seeds 1..N per configuration")
    parser.add_argument("--root", type=Path, default=ROOT, help="repository with docs/results")
    parser.add_argument(
        "--out", type=Path, default=Path("out/allocation_study"), help="folder for the results"
    )
    args = parser.parse_args(argv)
    if args.seeds < 1:
        print(f"allocation_study: --seeds must be >= 1, got {args.seeds}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    print(HEADER, flush=True)
    rows = study(args.root, args.seeds)
    (args.out / "allocation_study.json").write_text(json.dumps(rows, indent=2) + "\n")
    (args.out / "allocation_study.md").write_text(
        HEADER + "\n" + "\n".join(_line(r) for r in rows) + "\n"
    )
    print(f"allocation_study: wrote {args.out}/allocation_study.md and .json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
