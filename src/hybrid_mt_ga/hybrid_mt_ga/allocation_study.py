"""`ros2 run hybrid_mt_ga allocation_study`: the online allocation over GA seeds (Tables 9-11).

For each trajectory (the paper's one and three, and the example CSVs not in the paper) with its
committed CCPM gains (docs/results), each allocation reading (``allocation_input``, ``split``)
and each GA profile (the paper's; warm start; the recommended warm start and |dmu| penalty),
the in-process simulator runs the allocation with GA seeds 1..N and reports Er,max and IAE as
ratios to the run without allocation (mu = (1, 1)): median, min and max, with the exact optimum
beside them; the orientation indices too (Table 11), and mu(t) plots of GA seed 1 (Figs. 19,
24). Then the default reading and the paper's and recommended GA over the CCPM gains of every
tuning seed on record. Writes markdown tables, a JSON file and the plots.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hybrid_mt_control.gains import Gains
    from hybrid_mt_ga.allocation import GAOptions
    from hybrid_mt_ga.closed_loop import MachineModel

# numpy and the model (numba kernels, about 4 s) are imported inside the functions that use
# them, so the command line answers --help and a refused argument at once.

#: The source tree this module sits in (a symlinked colcon install resolves to it).
ROOT = Path(__file__).resolve().parents[3]
#: (trajectory, results JSON with its CCPM gains), relative to the repository.
CASES = (
    ("one", "docs/results/tuning_one.json"),
    ("two", "docs/results/tuning_two.json"),
    ("three", "docs/results/tuning_three.json"),
    ("examples/trajectories/lemniscate.csv", "docs/results/own/tuning_lemniscate.json"),
    ("examples/trajectories/rounded_square.csv", "docs/results/own/tuning_rounded_square.json"),
)
ORIENTATION_FLOOR_RAD = 1e-9
#: The readings compared (the first: machine.yaml's, whose mu(t) the plots show).
READINGS = (("command", "plant_normalised"), ("command", "literal"), ("reference", "literal"))
#: The paper trajectories whose every tuning seed's gains the study runs too.
TUNING_SEED_CASES = (
    ("one", "docs/results/tuning_one.json"),
    ("two", "docs/results/tuning_two.json"),
    ("three", "docs/results/tuning_three.json"),
)


def ga_profiles() -> tuple[tuple[str, GAOptions], ...]:
    """The GA profiles compared: (label, GAOptions)."""
    from hybrid_mt_ga.allocation import PAPER_GA_OPTIONS, RECOMMENDED_GA_OPTIONS, GAOptions

    return (
        ("paper's GA", PAPER_GA_OPTIONS),
        ("warm start", GAOptions(warm_start=True)),
        ("recommended", RECOMMENDED_GA_OPTIONS),
    )


def committed_gains(results: Path) -> Gains:
    return _gains(json.loads(results.read_text())["levels"][-1]["gains"])


def tuning_seed_gains(results: Path) -> dict[int, Gains]:
    """CCPM gains of every tuning seed on record that found finite ones."""
    import numpy as np

    record = json.loads(results.read_text())
    return {
        int(run["seed"]): _gains(run["levels"][-1]["gains"])
        for run in record.get("per_seed", [])
        if np.isfinite(run["levels"][-1]["best_cost"])
    }


def _gains(gains: dict) -> Gains:
    import numpy as np

    from hybrid_mt_control.gains import GAIN_AXES, Gains

    return Gains(
        *(
            np.array([gains[f"{family}_{axis}"] for axis in GAIN_AXES])
            for family in ("kc", "ke", "kv")
        ),
        # Kp: a tuning from before the law profiles has none (the paper's law, zeros).
        np.array([gains.get(f"kp_{axis}", 0.0) for axis in GAIN_AXES]),
    )


def ga_runs(trajectory, gains: Gains, machine: MachineModel, options: GAOptions, seeds: int):
    """One closed-loop run per GA seed 1..``seeds`` of the allocation with ``options``."""
    from hybrid_mt_ga.allocation import make_allocator
    from hybrid_mt_ga.closed_loop import simulate

    return [
        simulate(trajectory, gains, machine, make_allocator("ga", seed=s, ga_options=options))
        for s in range(1, seeds + 1)
    ]


def study(
    root: Path,
    seeds: int,
    figures: Path | None = None,
    cases=CASES,
    readings=READINGS,
    profiles=None,
) -> list[dict]:
    """The configurations' rows; ``profiles`` None: every profile of ga_profiles()."""
    import numpy as np

    from hybrid_mt_control.trajectory_loading import load_trajectory
    from hybrid_mt_ga.allocation import make_allocator
    from hybrid_mt_ga.closed_loop import MachineModel, simulate

    profiles = ga_profiles() if profiles is None else profiles
    rows = []
    for name, results in cases:
        trajectory = load_trajectory(str(root / name) if name.endswith(".csv") else name)
        gains = committed_gains(root / results)
        for allocation_input, split in readings:
            machine = MachineModel(allocation_input=allocation_input, split=split)
            base = simulate(trajectory, gains, machine)
            exact = simulate(trajectory, gains, machine, make_allocator("exact"))

            # A trajectory that holds its orientation exactly (one, the rounded square: ~1e-15
            # rad) has no orientation ratio to speak of.
            oriented = base.iae_orientation[0] > ORIENTATION_FLOOR_RAD

            def ratios(run):
                return (
                    run.er_max_position[0] / base.er_max_position[0],
                    run.iae_position[0] / base.iae_position[0],
                    run.er_max_orientation[0] / base.er_max_orientation[0] if oriented else np.nan,
                    run.iae_orientation[0] / base.iae_orientation[0] if oriented else np.nan,
                )

            first_seed = {"exact": exact}

            for profile, options in profiles:
                runs = ga_runs(trajectory, gains, machine, options, seeds)
                first_seed[profile] = runs[0]
                er, iae, er_o, iae_o = np.array([ratios(r) for r in runs]).T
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
                        "er_max_ratio": _spread(er),
                        "iae_ratio": _spread(iae),
                        "er_max_orientation_ratio": _spread(er_o),
                        "iae_orientation_ratio": _spread(iae_o),
                        "exact_ratio": [float(x) for x in ratios(exact)[:2]],
                        "max_platform_xy_mm": float(
                            max(np.nanmax(np.abs(r.platform_pose[0, :, :2])) for r in runs)
                        ),
                        "diverged_or_held": int(sum(r.diverged_at[0] >= 0 for r in runs)),
                        "mean_abs_dmu": float(
                            np.median([np.nanmean(np.abs(np.diff(r.mu[0, :, 0]))) for r in runs])
                        ),
                    }
                )
                print(_line(rows[-1]), flush=True)
            if (allocation_input, split) == readings[0] and figures is not None:
                _figure_mu(Path(name).stem, trajectory.time_s, first_seed, figures)
    return rows


def over_tuning_seeds(
    root: Path, seeds: int, cases=TUNING_SEED_CASES, readings=READINGS, profiles=None
) -> list[dict]:
    """Each reading over the gains of every tuning seed: per tuning seed the median over GA
    seeds 1..N of the Er,max and IAE ratios; then their median and range. ``profiles`` None:
    the paper's GA and the recommended one."""
    import numpy as np

    from hybrid_mt_control.trajectory_loading import load_trajectory
    from hybrid_mt_ga.closed_loop import MachineModel, simulate

    profiles = ga_profiles()[::2] if profiles is None else profiles
    rows = []
    for (name, results), (allocation_input, split), (profile, options) in itertools.product(
        cases, readings, profiles
    ):
        trajectory = load_trajectory(name)
        per_seed = tuning_seed_gains(root / results)
        machine = MachineModel(allocation_input=allocation_input, split=split)
        medians = []
        failed = 0
        for gains in per_seed.values():
            base = simulate(trajectory, gains, machine)
            runs = ga_runs(trajectory, gains, machine, options, seeds)
            failed += sum(int(r.diverged_at[0] >= 0) for r in runs)
            medians.append(
                (
                    np.median([r.er_max_position[0] for r in runs]) / base.er_max_position[0],
                    np.median([r.iae_position[0] for r in runs]) / base.iae_position[0],
                )
            )
        er, iae = np.array(medians).T
        rows.append(
            {
                "trajectory": name,
                "allocation_input": allocation_input,
                "split": split,
                "ga": profile,
                "tuning_seeds": sorted(per_seed),
                "ga_seeds": seeds,
                "er_max_ratio": _spread(er),
                "iae_ratio": _spread(iae),
                "diverged_or_held": failed,
            }
        )
        print(_seed_line(rows[-1]), flush=True)
    return rows


def _seed_line(row: dict) -> str:
    er, iae = row["er_max_ratio"], row["iae_ratio"]
    return (
        f"| {row['trajectory']} | {row['allocation_input']} | {row['split']} | {row['ga']} | "
        f"{len(row['tuning_seeds'])} x {row['ga_seeds']} | "
        f"{er[0]:.2f} ({er[1]:.2f}-{er[2]:.2f}) | {iae[0]:.2f} ({iae[1]:.2f}-{iae[2]:.2f}) | "
        f"{row['diverged_or_held']} |"
    )


SEED_HEADER = (
    "| trajectory | allocation_input | split | GA | tuning seeds x GA seeds | Er,max ratio: "
    "median over tuning seeds (range) | IAE ratio: median (range) | diverged or held |\n"
    "|---|---|---|---|---|---|---|---|"
)


def _spread(values) -> list[float] | None:
    import numpy as np

    if np.isnan(values).any():
        return None
    return [float(np.median(values)), float(np.min(values)), float(np.max(values))]


def _figure_mu(name: str, time_s, runs: dict, folder: Path) -> None:
    """mu_x(t) and mu_y(t) of GA seed 1 of each profile and of the exact optimum."""
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
    for label, run in runs.items():
        for k, ax in enumerate(axes):
            mu = run.mu[0, :, k]
            ax.plot(time_s[: mu.size], mu, lw=0.8, label=f"{label} (mean {np.nanmean(mu):.3f})")
    for k, ax in enumerate(axes):
        ax.set_ylabel(("mu_x", "mu_y")[k])
        ax.set_ylim(-0.05, 1.05)
    axes[0].legend(fontsize=7, loc="lower left")
    axes[1].set_xlabel("t (s)")
    axes[0].set_title(f"{name}: allocation (GA seed 1), {READINGS[0][0]} / {READINGS[0][1]}")
    fig.tight_layout()
    folder.mkdir(parents=True, exist_ok=True)
    fig.savefig(folder / f"mu_{name}.png", dpi=110)
    plt.close(fig)


def _line(row: dict) -> str:
    def cell(spread):
        return "—" if spread is None else f"{spread[0]:.2f} ({spread[1]:.2f}-{spread[2]:.2f})"

    return (
        f"| {row['trajectory']} | {row['allocation_input']} | {row['split']} | {row['ga']} | "
        f"{row['er_max_mm_without']:.4f} | {cell(row['er_max_ratio'])} | "
        f"{row['iae_mm_without']:.4f} | {cell(row['iae_ratio'])} | "
        f"{cell(row['er_max_orientation_ratio'])} | {cell(row['iae_orientation_ratio'])} | "
        f"{row['exact_ratio'][0]:.2f} / {row['exact_ratio'][1]:.2f} | {row['mean_abs_dmu']:.4f} | "
        f"{row['max_platform_xy_mm']:.2f} | {row['diverged_or_held']} |"
    )


HEADER = (
    "| trajectory | allocation_input | split | GA | Er,max without (mm) | Er,max ratio median "
    "(min-max) | IAE without (mm) | IAE ratio median (min-max) | orientation Er,max ratio | "
    "orientation IAE ratio | exact: Er,max / IAE ratio | mean abs dmu | max platform x-y (mm) | "
    "diverged or held |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="allocation_study",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--seeds", type=int, default=8, help="GA seeds 1..N per configuration")
    parser.add_argument(
        "--root",
        type=Path,
        default=Path.cwd() if (Path.cwd() / CASES[0][1]).is_file() else ROOT,
        help="repository with docs/results (default: the current directory if it has them)",
    )
    parser.add_argument(
        "--out", type=Path, default=Path("out/allocation_study"), help="folder for the results"
    )
    args = parser.parse_args(argv)
    if args.seeds < 1:
        print(f"allocation_study: --seeds must be >= 1, got {args.seeds}", file=sys.stderr)
        return 2
    missing = [r for _, r in CASES if not (args.root / r).is_file()]
    if missing:
        print(
            f"allocation_study: --root {args.root} has no {missing[0]} (give the repository "
            "with docs/results)",
            file=sys.stderr,
        )
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    print(HEADER, flush=True)
    rows = study(args.root, args.seeds, args.out)
    print(SEED_HEADER, flush=True)
    seed_rows = over_tuning_seeds(args.root, args.seeds)
    (args.out / "allocation_study.json").write_text(
        json.dumps({"configurations": rows, "over_tuning_seeds": seed_rows}, indent=2) + "\n"
    )
    (args.out / "allocation_study.md").write_text(
        HEADER
        + "\n"
        + "\n".join(_line(r) for r in rows)
        + "\n\nOver the gains of every tuning seed on record (docs/results):\n\n"
        + SEED_HEADER
        + "\n"
        + "\n".join(_seed_line(r) for r in seed_rows)
        + "\n"
    )
    print(f"allocation_study: wrote {args.out}/allocation_study.md and .json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
