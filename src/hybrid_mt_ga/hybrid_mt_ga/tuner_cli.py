"""`ros2 run hybrid_mt_ga tune_offline`: loop-wise GA tuning of the CCPM gains, no ROS graph.

Examples:
    tune_offline --trajectory three --seed 1
    tune_offline --trajectory three --seeds 8   # seeds 1..8, keeps the best, reports the spread
    tune_offline --paper-tables            # all three paper trajectories, Tables 3/5/7 form

Writes, under --output-dir (default out/tuning):
    gains_<trajectory>.yaml   ROS parameter file for ccpm_controller (``ros__parameters``): the
                              gains of the best seed
    tuning_<trajectory>.json  gains, IAE and Er,max per level, evaluations, wall time, seed; with
                              several seeds every seed's levels and the spread over them
    tables.md                 (with --paper-tables or several trajectories) the tables in the form
                              of Tables 3, 5, 7, the spread over seeds, the robustness runs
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
from hybrid_mt_ga.closed_loop import MachineModel, fixed_allocator, simulate
from hybrid_mt_ga.gains_file import write_gains_file
from hybrid_mt_ga.genome import GASettings
from hybrid_mt_ga.tuning import (
    ALLOCATION_CHECK,
    DEFAULT_RANGES,
    SPREAD_FIGURES,
    SeedCampaign,
    TuningOutcome,
    gain_margin,
    late_command_machine,
    stability_check_machine,
    tune_seeds,
)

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


def campaign_record(
    campaign: SeedCampaign, settings: GASettings, trajectory, machine: MachineModel
) -> dict:
    """The JSON summary of a tuning (tune_offline's and tune_gains' alike): the best seed's
    levels, the seeds, with several seeds the spread and every seed's levels, the robustness
    runs of the best gains."""
    best = campaign.best
    record = summary(best, settings)
    record["seeds"] = campaign.seeds
    record["best_seed"] = best.seed
    if len(campaign.outcomes) > 1:
        record["spread"] = campaign.spread()
        record["per_seed"] = [summary(o, settings) for o in campaign.outcomes]
    record["robustness"] = robustness(best, trajectory, machine) if best.levels else []
    margins = {}
    if best.levels:
        for mu in MARGIN_MU:
            margins[f"mu = {mu:g}"] = gain_margin(trajectory, best.gains, machine, mu)
        late = late_command_machine(machine)
        if late is not None:  # None: a card that latches every period (no late step to model)
            margins["mu = 1, commands late"] = gain_margin(trajectory, best.gains, late, 1.0)
    record["gain_margin"] = margins
    return record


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
        "Levels that kept the level before (the GA found nothing better): "
        + (
            ", ".join(LEVEL_NAMES[lv.level] for lv in outcome.levels if lv.incumbent_kept)
            or "none"
        )
        + ".",
        "Generations in which every member diverged: "
        + ", ".join(f"{LEVEL_NAMES[lv.level]} {lv.diverged_generations}" for lv in outcome.levels)
        + ".",
        "Orientation without gamma (alpha-beta part; the paper has no gamma gains): "
        + ", ".join(
            f"{LEVEL_NAMES[lv.level]} IAE {lv.iae_orientation_ab_rad:.5f} rad, "
            f"Er,max {lv.er_max_orientation_ab_rad:.5f} rad"
            for lv in outcome.levels
        )
        + ".",
        f"Evaluations: {outcome.evaluations}; wall time {outcome.wall_time_s:.1f} s.",
        "",
    ]
    return "\n".join(lines)


#: Constant allocations the robustness table runs the tuned gains with.
ROBUSTNESS_MU = (1.0, 0.5, 0.0)


def robustness(outcome: TuningOutcome, trajectory, machine: MachineModel) -> list[dict]:
    """The tuned gains run again: under constant mu (x-y through base and legs) and with the
    ideal 20 ms card instead of the PCI-8134's 50 ms latch, same gains (tuned with 50 ms)."""
    from hybrid_mt_ga.campaign import machine_variant

    checked = stability_check_machine(machine)  # as the tuning's checks: literal split, no band
    runs = [(f"mu = {mu:g}", checked, fixed_allocator(mu, mu)) for mu in ROBUSTNESS_MU]
    runs.append(("20 ms card, mu = 1", machine_variant("card_20ms", machine), None))
    late = late_command_machine(machine)
    if late is not None:
        runs.append(("commands one sim step late, mu = 1", late, None))
    rows = []
    for label, model, allocator in runs:
        r = simulate(trajectory, outcome.gains, model, allocator)
        rows.append(
            {
                "run": label,
                "iae_position_mm": float(r.iae_position[0]),
                "er_max_position_mm": float(r.er_max_position[0]),
                "iae_orientation_rad": float(r.iae_orientation[0]),
                "er_max_orientation_rad": float(r.er_max_orientation[0]),
                "stopped": r.reason[0] or None,
                "stopped_at_step": int(r.diverged_at[0]),
                "stop_commands": int(r.stop_commands[0]),
            }
        )
    return rows


#: Constant allocations of the per-axis gain margin (base only, legs only).
MARGIN_MU = (1.0, 0.0)


def margin_markdown(margins: dict) -> str:
    if not margins:
        return ""
    lines = [
        "Gain margin per axis (tuning.gain_margin): the largest factor, of 16 from 1 to 8, by "
        "which that axis's Kc, Ke and Kv together can grow with the run neither diverging nor "
        "holding (1.00: the next factor, 1.15, already fails; 8.00: none failed):",
        "",
        "| run | " + " | ".join(GAIN_AXES) + " |",
        "|---|" + "---|" * len(GAIN_AXES),
    ]
    for run, per_axis in margins.items():
        lines.append(f"| {run} | " + " | ".join(f"{per_axis[a]:.2f}" for a in GAIN_AXES) + " |")
    return "\n".join(lines + [""])


def splitter_stop_note(row: dict) -> str:
    """ "; N splitter stop(s)" for a robustness row whose run had stops, else ""."""
    stops = row.get("stop_commands") or 0
    return f"; {stops} splitter stop{'s' if stops != 1 else ''}" if stops else ""


def robustness_markdown(rows: list[dict]) -> str:
    lines = [
        "The tuned gains (best seed) run again: under constant allocations, with an ideal "
        "card that latches every 20 ms period (tuned with the PCI-8134's 50 ms latch), and with "
        "every command one 10 ms simulation step late (a loaded host in realtime):",
        "",
        "| run | IAE pos (mm) | Er,max pos (mm) | IAE ori (rad) | Er,max ori (rad) | stopped |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        stopped = f"{row['stopped']} (step {row['stopped_at_step']})" if row["stopped"] else "no"
        stopped += splitter_stop_note(row)
        lines.append(
            f"| {row['run']} | {row['iae_position_mm']:.4f} | {row['er_max_position_mm']:.4f} | "
            f"{row['iae_orientation_rad']:.5f} | {row['er_max_orientation_rad']:.5f} | "
            f"{stopped} |"
        )
    return "\n".join(lines + [""])


def spread_markdown(campaign: SeedCampaign) -> str:
    """The best seed's figures and their median [min, max] over the campaign's seeds."""
    seeds = ", ".join(str(s) for s in campaign.seeds)
    heads = {
        "iae_position_mm": "IAE pos (mm)",
        "er_max_position_mm": "Er,max pos (mm)",
        "iae_orientation_rad": "IAE ori (rad)",
        "er_max_orientation_rad": "Er,max ori (rad)",
        "iae_orientation_ab_rad": "IAE ori a-b (rad)",
        "er_max_orientation_ab_rad": "Er,max ori a-b (rad)",
    }
    lines = [
        f"Over {len(campaign.outcomes)} seeds ({seeds}); best seed {campaign.best.seed}. "
        "Each cell: best seed's value, then median [min, max] over the seeds.",
        "",
        "| level | " + " | ".join(heads[f] for f in SPREAD_FIGURES) + " | kept incumbent |",
        "|---|" + "---|" * (len(SPREAD_FIGURES) + 1),
    ]
    for row in campaign.spread():
        cells = [
            f"{row[f]['best']:.4g}; {row[f]['median']:.4g} "
            f"[{row[f]['min']:.4g}, {row[f]['max']:.4g}]"
            for f in SPREAD_FIGURES
        ]
        lines.append(
            f"| {row['level']} | " + " | ".join(cells) + f" | {row['incumbent_kept']} seeds |"
        )
    return "\n".join(lines + [""])


PROGRESS_EVERY = 10  # generations between progress lines


def _progress(stream, generations: int):
    """One line every PROGRESS_EVERY generations and at a level's last (a log stays readable)."""

    def report(level, generation, record):
        if (generation + 1) % PROGRESS_EVERY and generation + 1 != generations:
            return
        mean = f"{record.mean_cost:.6g}" if record.n_finite else "none finite"
        stream.write(
            f"  {LEVEL_NAMES[level]:>4}  generation {generation + 1:3d}/{generations}  best "
            f"{record.best_cost:.6g}  mean {mean}  best so far {record.best_cost_so_far:.6g}\n"
        )
        stream.flush()

    return report


def run_one(spec: str, args, machine: MachineModel, out_dir: Path) -> tuple[SeedCampaign, dict]:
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
    seeds = list(range(args.seed, args.seed + args.seeds))
    check = tuple(args.allocation_check)
    print(
        f"tuning trajectory {trajectory.name} ({trajectory.description}) up to {args.level}, "
        f"seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}, population "
        f"{settings.population}, {settings.generations} generations"
        + (f", elitism {settings.elitism}" if settings.elitism else ", no elitism (the paper's)")
        + (
            f", every candidate must also run with mu = {', '.join(f'{m:g}' for m in check)}"
            if check
            else ", the paper's cost (mu = 1 only)"
        )
        + (", and with every command one sim step late" if args.late_command_check else "")
    )
    started = time.perf_counter()

    def report_seed(seed: int, outcome: TuningOutcome) -> None:
        print(f" seed {seed}:")
        for lv in outcome.levels:
            notes = []
            if lv.incumbent_kept:
                notes.append("GA found nothing better: kept the level before")
            if lv.diverged_generations:
                notes.append(f"{lv.diverged_generations} generations all diverged")
            if lv.gains_on_bound:
                notes.append(f"on bound: {', '.join(lv.gains_on_bound)}")
            print(
                f"  {LEVEL_NAMES[lv.level]:>4}: IAE {lv.iae_position_mm:.4f} mm / "
                f"{lv.iae_orientation_rad:.5f} rad ({lv.iae_orientation_ab_rad:.5f} without "
                f"gamma), Er,max {lv.er_max_position_mm:.4f} mm / "
                f"{lv.er_max_orientation_rad:.5f} rad, {lv.evaluations} evaluations, "
                f"{lv.wall_time_s:.1f} s" + "".join(f"; {n}" for n in notes)
            )

    campaign = tune_seeds(
        trajectory,
        seeds,
        settings,
        on_seed=report_seed,
        up_to_level=level,
        ranges=DEFAULT_RANGES,
        machine=machine,
        bits_per_gain=args.bits,
        callback=None if args.quiet else _progress(sys.stderr, settings.generations),
        allocation_check=check,
        late_command_check=args.late_command_check,
    )
    best = campaign.best
    if len(seeds) > 1:
        print(spread_markdown(campaign))
    final_level = best.levels[-1].level
    yaml_path = out_dir / f"gains_{trajectory.name}.yaml"
    write_gains_file(
        yaml_path,
        best.gains,
        final_level,
        f"CCPM gains tuned by tune_offline on trajectory {trajectory.name}, seed {best.seed}"
        + (f" (the best of seeds {seeds[0]}..{seeds[-1]})" if len(seeds) > 1 else "")
        + ".\nArrays ordered x, y, z, alpha, beta, gamma.",
    )
    record = campaign_record(campaign, settings, trajectory, machine)
    print(robustness_markdown(record["robustness"]))
    print(margin_markdown(record["gain_margin"]))
    json_path = out_dir / f"tuning_{trajectory.name}.json"
    json_path.write_text(json.dumps(record, indent=2))
    print(f"  wrote {yaml_path} and {json_path} ({time.perf_counter() - started:.1f} s)")
    return campaign, record


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="tune_offline", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--trajectory",
        nargs="+",
        default=["three"],
        help="one, two, three, or CSV paths (t_s,x_mm,...,gamma_rad); several: each is tuned "
        "and tables.md lists them all (default: three)",
    )
    parser.add_argument(
        "--paper-tables",
        action="store_true",
        help="tune all three paper trajectories and write tables.md",
    )
    parser.add_argument(
        "--level", default="CCPM", choices=list(LEVELS), help="tune up to this level"
    )
    parser.add_argument("--seed", type=int, default=1, help="first GA seed (default 1)")
    parser.add_argument(
        "--seeds",
        type=int,
        default=1,
        help="tune this many seeds (seed, seed + 1, ...) and keep the best (default 1)",
    )
    parser.add_argument("--population", type=int, default=40)
    parser.add_argument("--generations", type=int, default=60)
    parser.add_argument("--bits", type=int, default=20, help="string bits per gain")
    parser.add_argument("--pc", type=float, default=0.85)
    parser.add_argument("--pm", type=float, default=0.006)
    parser.add_argument("--elitism", type=int, default=0)
    parser.add_argument(
        "--allocation-check",
        type=float,
        nargs="*",
        default=list(ALLOCATION_CHECK),
        metavar="MU",
        help="constant mu (x-y share of the base) under which every candidate must also run "
        "without diverging or holding (default: "
        + " ".join(f"{m:g}" for m in ALLOCATION_CHECK)
        + "; give none for the paper's cost, mu = 1 only)",
    )
    parser.add_argument(
        "--no-late-command-check",
        dest="late_command_check",
        action="store_false",
        help="do not also run every candidate with each command one simulation step late (a "
        "command that misses the sim driver's window in realtime); default: run it, and a "
        "candidate that diverges or holds so is out",
    )
    parser.add_argument("--output-dir", type=Path, default=Path("out/tuning"))
    parser.add_argument("--quiet", action="store_true", help="no per-generation progress line")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error(f"--seeds {args.seeds}: at least 1")
    for mu in args.allocation_check:
        if not 0.0 <= mu <= 1.0:
            parser.error(f"--allocation-check {mu:g}: mu must be within [0, 1]")
    machine = MachineModel()
    specs = list(PAPER_TRAJECTORIES) if args.paper_tables else list(args.trajectory)
    try:
        campaigns = [run_one(spec, args, machine, args.output_dir) for spec in specs]
    except (TrajectoryError, ValueError, OSError) as exc:
        print(f"tune_offline: error: {exc}", file=sys.stderr)
        return 2
    if args.paper_tables or len(specs) > 1:
        path = args.output_dir / "tables.md"
        path.write_text(
            "# Tuned gains and tracking results (form of Tables 3, 5, 7)\n\n"
            + "\n".join(
                table_markdown(c.best)
                + ("\n" + spread_markdown(c) if len(c.outcomes) > 1 else "")
                + "\n"
                + robustness_markdown(record["robustness"])
                + "\n"
                + margin_markdown(record["gain_margin"])
                for c, record in campaigns
            )
        )
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
