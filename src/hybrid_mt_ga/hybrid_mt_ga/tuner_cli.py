"""`ros2 run hybrid_mt_ga tune_offline`: loop-wise GA tuning of the CCPM gains, no ROS graph.

Examples:
    tune_offline --trajectory three --seed 1
    tune_offline --trajectory three --seeds 8   # seeds 1..8, keeps the best, reports the spread
    tune_offline --paper-tables            # all three paper trajectories, Tables 3/5/7 form
                                           # (the paper's law: --paper-tables implies --law paper)
    tune_offline --trajectory three --law paper   # Kc alone at US, Kp = 0
    tune_offline --trajectory my_part.ngc --seeds 4    # your own part program
    tune_offline --trajectory one two three my_part.ngc --name shop   # one set over them all

Writes, under --output-dir (default out/tuning; a new or empty folder, or --force to write
into an earlier run's, overwriting its files of the same name):
    gains_<name>.yaml   ROS parameter file for ccpm_controller (``ros__parameters``): the gains
                        of the best seed (<name>: the trajectory's, or --name of a family)
    tuning_<name>.json  gains, IAE and Er,max per level (of a family: each path's and the
                        worst), evaluations, wall time, seed; with several seeds every seed's
                        levels and the spread over them
    tables.md           (with --paper-tables or several trajectories) the tables in the form of
                        Tables 3, 5, 7, the spread over seeds, the robustness runs

Every argument (numbers, trajectories, the output folder) is checked before the first
generation; a refusal is one line and exit status 2. Gains are written only when usable
(certified, and no path diverges or holds); otherwise one line says which level found nothing
and why, nothing is written and the exit status is 1 (--force writes the levels before it, a
partial result, with a warning). Progress goes to stderr: on a terminal a
bar per level rewritten in place, otherwise one line per generation (best cost and mean over
the finite costs, how many members diverged).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from hybrid_mt_ga.tuning_progress import Progress
from hybrid_mt_ga.tuning_report import (
    campaign_record,
    margin_markdown,
    refusal_of,
    robustness_markdown,
    spread_markdown,
    table_markdown,
)

if TYPE_CHECKING:
    from hybrid_mt_ga.closed_loop import MachineModel
    from hybrid_mt_ga.seed_campaign import SeedCampaign
    from hybrid_mt_ga.tuning import TuningOutcome

# The model's modules compile numba kernels on import (about 4 s), so they are imported only
# after the arguments are parsed: --help and a refused argument answer at once. The defaults
# --help shows are therefore repeated here; test_tuner_cli checks them against their sources.
#: control_law.LEVELS, in order.
LEVEL_CHOICES = ("US", "CCS", "CCPM")
#: tuning.LAW_PROFILES and tuning.DEFAULT_LAW: tracking_p adds Kp on the tracking error (tuned
#: with Kc at US), paper is the paper's law (Kp = 0).
LAW_CHOICES, DEFAULT_LAW = ("tracking_p", "paper"), "tracking_p"
#: The law --paper-tables tunes with, whatever --law says: Tables 3, 5, 7 are the paper's law.
PAPER_TABLES_LAW = "paper"
#: tuning.ALLOCATION_CHECK: the constant allocations every candidate must also survive.
DEFAULT_ALLOCATION_CHECK = (0.5, 0.0)
#: tuning.PEAK_WEIGHT: the peak term's weight off the paper's three paths.
DEFAULT_PEAK_WEIGHT = 1.0
#: tuning.BITS_PER_GAIN and genome.MAX_BITS_PER_VARIABLE.
DEFAULT_BITS_PER_GAIN, MAX_BITS_PER_GAIN = 20, 40
#: genome.GASettings' defaults (Tables 2, 4, 6 of the paper).
DEFAULT_POPULATION, DEFAULT_GENERATIONS, DEFAULT_PC, DEFAULT_PM = 40, 60, 0.85, 0.006
PROG = "tune_offline"
#: What --name may be: it names files.
NAME_PATTERN = re.compile(r"[A-Za-z0-9_+-]+")


# -- the checks made before any tuning ---------------------------------------------------------


def argument_refusal(args: argparse.Namespace) -> str | None:
    """The first numeric argument out of its range, as one line naming it, or None. The same
    rules as GASettings and VariableSpec, checked here before the model is imported."""
    if args.seeds < 1:
        return f"--seeds {args.seeds}: at least 1"
    if args.seed < 0:
        return f"--seed {args.seed}: must be >= 0 (a numpy seed)"
    if args.population < 2:
        return f"--population {args.population}: must be >= 2"
    if args.generations < 1:
        return f"--generations {args.generations}: must be >= 1"
    if not 1 <= args.bits <= MAX_BITS_PER_GAIN:
        return f"--bits {args.bits}: must be within 1..{MAX_BITS_PER_GAIN}"
    for name in ("pc", "pm"):
        value = getattr(args, name)
        if not 0.0 <= value <= 1.0:
            return f"--{name} {value:g}: a probability, must be within [0, 1]"
    if not 0 <= args.elitism < args.population:
        return f"--elitism {args.elitism}: must be within [0, --population {args.population})"
    if args.peak_weight is not None and not (
        math.isfinite(args.peak_weight) and args.peak_weight >= 0.0
    ):
        return f"--peak-weight {args.peak_weight:g}: must be a finite number >= 0"
    for mu in args.allocation_check:
        if not 0.0 <= mu <= 1.0:
            return f"--allocation-check {mu:g}: mu must be within [0, 1]"
    return None


def output_dir_refusal(path: Path, force: bool) -> str | None:
    """Why tune_offline may not write its results into ``path``, or None. Results go to a new
    (or empty) folder; an earlier run's folder only with --force, so none is overwritten by
    mistake. A folder that cannot be created or written is refused before hours of tuning."""
    if path.exists() and not path.is_dir():
        return f"--output-dir {path}: exists and is not a folder"
    if path.is_dir() and not force and any(path.iterdir()):
        return (
            f"--output-dir {path}: not empty (results are written only to a new or empty "
            "folder; give another one, or --force to overwrite)"
        )
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        return f"--output-dir {path}: cannot be created or written ({exc.strerror or exc})"
    return None


def load_trajectories(specs: list[str], machine: MachineModel) -> list:
    """Every trajectory loaded and checked reachable, or TrajectoryError/OSError/ValueError
    naming the first that is not."""
    from hybrid_mt_control.trajectories import check_feasibility
    from hybrid_mt_control.trajectory_loading import load_trajectory

    trajectories = []
    for spec in specs:
        trajectory = load_trajectory(spec)
        check_feasibility(trajectory, machine.geometry, machine.base_travel_mm)
        trajectories.append(trajectory)
    return trajectories


def check_bits(bits: int) -> None:
    """ValueError when --bits cannot encode every default search range (genome.VariableSpec)."""
    from hybrid_mt_ga.genome import VariableSpec
    from hybrid_mt_ga.tuning import DEFAULT_RANGES

    for family in ("kc", "ke", "kv", "kp"):
        for lo, hi in zip(*DEFAULT_RANGES.bounds(family)):
            VariableSpec(family, bits, float(lo), float(hi))


# -- tuning ------------------------------------------------------------------------------------


def tuned_law(args: argparse.Namespace) -> str:
    """The law profile a tune_offline run tunes: --law, but the paper's with --paper-tables."""
    return PAPER_TABLES_LAW if args.paper_tables else args.law


def peak_text(paths, peak_weight: float | None) -> str:
    """What the cost adds to the IAE: '' or ' + W x the peak distance to the path'."""
    from hybrid_mt_ga.tuning import default_peak_weight

    weight = default_peak_weight(paths) if peak_weight is None else peak_weight
    return f" + {weight:g} x the tool's peak distance to the path" if weight else " (the paper's)"


def run_one(paths, args, machine: MachineModel, out_dir: Path, name: str):
    """Tune one gains set over ``paths`` (one trajectory or a family) and write its files.
    Returns (campaign, record), or (campaign, None) when nothing usable was written."""
    from hybrid_mt_control.gains import LEVEL_NAMES, LEVELS
    from hybrid_mt_ga.gains_file import write_gains_file
    from hybrid_mt_ga.genome import GASettings
    from hybrid_mt_ga.seed_campaign import tune_seeds
    from hybrid_mt_ga.tuning import DEFAULT_RANGES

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
    law = tuned_law(args)
    what = (
        f"trajectory {paths[0].name} ({paths[0].description})"
        if len(paths) == 1
        else f"family {name} ({len(paths)} paths: {', '.join(p.name for p in paths)}; the worst "
        "path's lag counts)"
    )
    print(
        f"tuning {what} up to {args.level}, "
        f"law {law}"
        + (" (Kc and Kp at US)" if law == "tracking_p" else " (the paper's: Kp = 0)")
        + ", "
        f"seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}, population "
        f"{settings.population}, {settings.generations} generations"
        + (f", elitism {settings.elitism}" if settings.elitism else ", no elitism (the paper's)")
        + (
            ", a candidate for the best must also run with mu = "
            + ", ".join(f"{m:g}" for m in check)
            if check
            else ", the paper's cost (mu = 1 only)"
        )
        + (", and with every command one sim step late" if args.late_command_check else "")
        + f"; cost IAE{peak_text(paths, args.peak_weight)}",
        flush=True,
    )
    started = time.perf_counter()
    progress = (
        None if args.quiet else Progress(sys.stderr, settings.generations, settings.population)
    )

    def report_seed(seed: int, outcome: TuningOutcome) -> None:
        if progress is not None:
            progress.close()
        print(f" seed {seed}:")
        for lv in outcome.levels:
            notes = []
            if lv.incumbent_kept:
                notes.append("GA found nothing better: kept the level before")
            if lv.diverged_generations:
                notes.append(f"{lv.diverged_generations} generations all diverged")
            if lv.gains_on_bound:
                notes.append(f"on bound: {', '.join(lv.gains_on_bound)}")
            if not lv.usable:
                notes.append("NOT USABLE")
            worst = "worst path: " if lv.per_path else ""
            figures = (
                f"{worst}IAE {lv.iae_position_mm:.4f} mm / {lv.iae_orientation_rad:.5f} rad "
                f"({lv.iae_orientation_ab_rad:.5f} without gamma), Er,max "
                f"{lv.er_max_position_mm:.4f} mm / {lv.er_max_orientation_rad:.5f} rad"
                if all(
                    math.isfinite(v)
                    for v in (lv.iae_position_mm, lv.er_max_position_mm, lv.iae_orientation_rad)
                )
                else "the gains kept diverge (no finite IAE or Er,max)"
            )
            print(
                f"  {LEVEL_NAMES[lv.level]:>4}: {figures}, {lv.evaluations} evaluations, "
                f"{lv.wall_time_s:.1f} s" + "".join(f"; {n}" for n in notes),
                flush=True,
            )

    campaign = tune_seeds(
        paths,
        seeds,
        settings,
        on_seed=report_seed,
        up_to_level=level,
        ranges=DEFAULT_RANGES,
        machine=machine,
        bits_per_gain=args.bits,
        callback=progress,
        allocation_check=check,
        late_command_check=args.late_command_check,
        law=law,
        peak_weight=args.peak_weight,
    )
    if progress is not None:
        progress.close()
    best = campaign.best
    if len(seeds) > 1:
        print(spread_markdown(campaign))
        failed = [o.seed for o in campaign.outcomes if not o.usable]
        if failed and best.usable:
            print(f"  seeds without usable gains: {', '.join(map(str, failed))}")
    written = best
    if not best.usable:
        partial = best.usable_levels
        if not (args.force and partial):
            print(
                f"{PROG}: nothing usable for {name}: {refusal_of(best)}; nothing written"
                + (" (--force writes the levels before it)" if partial else ""),
                file=sys.stderr,
            )
            return campaign, None
        written = replace(best, levels=partial)
        print(
            f"{PROG}: warning: partial result for {name} (--force): {refusal_of(best)}; "
            f"writing the gains of {LEVEL_NAMES[partial[-1].level]}",
            file=sys.stderr,
        )
    final_level = written.levels[-1].level
    yaml_path = out_dir / f"gains_{name}.yaml"
    write_gains_file(
        yaml_path,
        written.gains,
        final_level,
        f"CCPM gains tuned by tune_offline on {what}, seed {best.seed}"
        + (f" (the best of seeds {seeds[0]}..{seeds[-1]})" if len(seeds) > 1 else "")
        + f", law profile {law}"
        + ("" if written is best else f", a partial result: {refusal_of(best)}")
        + ".\nArrays ordered x, y, z, alpha, beta, gamma.",
    )
    record = campaign_record(with_written(campaign, best, written), settings, paths, machine)
    print(robustness_markdown(record["robustness"]))
    print(margin_markdown(record["gain_margin"]))
    json_path = out_dir / f"tuning_{name}.json"
    json_path.write_text(json.dumps(record, indent=2))
    print(f"  wrote {yaml_path} and {json_path} ({time.perf_counter() - started:.1f} s)")
    return campaign, record


def with_written(campaign: SeedCampaign, best: TuningOutcome, written: TuningOutcome):
    """``campaign`` with its best seed's tuning replaced by what is written (a partial)."""
    if written is best:
        return campaign
    outcomes = [written if o is best else o for o in campaign.outcomes]
    return replace(campaign, outcomes=outcomes)


class _OneLineParser(argparse.ArgumentParser):
    """Argument errors as one line (the usage is in --help), exit status 2 as argparse's."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog=PROG,
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--trajectory",
        nargs="+",
        default=["three"],
        help="one, two, three, CSV paths (t_s,x_mm,...,gamma_rad) or part programs (.ngc); "
        "several: one gains set tuned over them all (a family; its cost is the worst path's, "
        "each path's cost divided by its mean speed: a lag in s), tables.md lists each path",
    )
    parser.add_argument(
        "--paper-tables",
        action="store_true",
        help="tune all three paper trajectories with the paper's law (Kp = 0, whatever --law "
        "says) and write tables.md",
    )
    parser.add_argument(
        "--law",
        default=DEFAULT_LAW,
        choices=LAW_CHOICES,
        help="law profile: tracking_p adds a proportional term Kp on the tracking error, tuned "
        "with Kc at US (a departure from the paper); paper is the paper's law, Kc alone (Kp = 0)",
    )
    parser.add_argument(
        "--level", default="CCPM", choices=LEVEL_CHOICES, help="tune up to this level"
    )
    parser.add_argument("--seed", type=int, default=1, help="first GA seed")
    parser.add_argument(
        "--seeds",
        type=int,
        default=1,
        help="tune this many seeds (seed, seed + 1, ...) and keep the best",
    )
    parser.add_argument(
        "--population", type=int, default=DEFAULT_POPULATION, help="GA population size"
    )
    parser.add_argument(
        "--generations", type=int, default=DEFAULT_GENERATIONS, help="generations per level"
    )
    parser.add_argument(
        "--bits", type=int, default=DEFAULT_BITS_PER_GAIN, help="string bits per gain"
    )
    parser.add_argument("--pc", type=float, default=DEFAULT_PC, help="crossover rate per pair")
    parser.add_argument("--pm", type=float, default=DEFAULT_PM, help="mutation rate per bit")
    parser.add_argument(
        "--elitism",
        type=int,
        default=0,
        help="individuals copied unchanged into the next generation (0: the paper's GA)",
    )
    parser.add_argument(
        "--allocation-check",
        type=float,
        nargs="*",
        default=list(DEFAULT_ALLOCATION_CHECK),
        metavar="MU",
        help="constant mu (x-y share of the base) under which every candidate must also run "
        "without diverging or holding; give none for the paper's cost, mu = 1 only",
    )
    parser.add_argument(
        "--no-late-command-check",
        dest="late_command_check",
        action="store_false",
        help="do not also run every candidate with each command one simulation step late (a "
        "command that misses the sim driver's window in realtime); by default it is run, and a "
        "candidate that diverges or holds so is out",
    )
    parser.add_argument(
        "--peak-weight",
        type=float,
        default=None,
        metavar="W",
        help="weight of the tool's largest distance to the path (mm) in the cost; default: 0 "
        "(the paper's cost, IAE alone) for one, two or three tuned alone, "
        f"{DEFAULT_PEAK_WEIGHT:g} for anything else (a part program's exact stops let the tool "
        "overshoot unseen by the IAE)",
    )
    parser.add_argument(
        "--name",
        default=None,
        help="name of the files of a tuning over several trajectories (gains_<name>.yaml); "
        "default: their names joined by '+'",
    )
    parser.add_argument(
        "--output-dir",
        type=Path,
        default=Path("out/tuning"),
        help="folder for the results: new or empty, unless --force",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="write even so: into a non-empty --output-dir, overwriting files of the same "
        "name; and when a level finds nothing usable, the levels before it (a partial result; "
        "without --force nothing is written and the exit status is 1)",
    )
    parser.add_argument(
        "--quiet", action="store_true", help="no per-generation progress on stderr"
    )
    return parser


def _refuse(message: str) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    problem = argument_refusal(args)
    if problem:
        parser.error(problem)
    # Every check before the first generation: a refusal costs seconds, not a tuning.
    from hybrid_mt_control.trajectories import PAPER_TRAJECTORIES, TrajectoryError
    from hybrid_mt_ga.closed_loop import MachineModel

    try:
        check_bits(args.bits)
    except ValueError as exc:
        return _refuse(f"--bits {args.bits}: {exc}")
    machine = MachineModel()
    specs = list(PAPER_TRAJECTORIES) if args.paper_tables else list(args.trajectory)
    try:
        trajectories = load_trajectories(specs, machine)
    except (TrajectoryError, ValueError, OSError) as exc:
        return _refuse(f"--trajectory: {exc}")
    from hybrid_mt_ga.tuning import family_name, path_speed_mm_per_s

    # --paper-tables: each paper trajectory its own gains; otherwise one set over every path.
    jobs = (
        [((t,), t.name) for t in trajectories]
        if args.paper_tables
        else [(tuple(trajectories), args.name or family_name(trajectories))]
    )
    if args.name is not None and args.paper_tables:
        return _refuse("--name: --paper-tables names each trajectory's files by itself")
    if args.name is not None and not NAME_PATTERN.fullmatch(args.name):
        return _refuse(f"--name {args.name!r}: letters, digits, '_', '-' and '+' only")
    if len(trajectories) > 1 and not args.paper_tables:
        try:
            for t in trajectories:
                path_speed_mm_per_s(t, machine.geometry.platform_radius_mm)
        except ValueError as exc:
            return _refuse(f"--trajectory: {exc}")
    problem = output_dir_refusal(args.output_dir, args.force)
    if problem:
        return _refuse(problem)
    try:
        campaigns = [run_one(paths, args, machine, args.output_dir, name) for paths, name in jobs]
    except (TrajectoryError, ValueError, OSError) as exc:
        return _refuse(str(exc))
    if any(record is None for _c, record in campaigns):
        return 1  # run_one said why, in one line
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
