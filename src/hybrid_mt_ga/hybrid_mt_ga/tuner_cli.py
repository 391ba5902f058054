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
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

if TYPE_CHECKING:
    from hybrid_mt_ga.closed_loop import MachineModel
    from hybrid_mt_ga.genome import GASettings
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


def summary(outcome: TuningOutcome, settings: GASettings) -> dict:
    from hybrid_mt_control.gains import GAIN_AXES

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
    from hybrid_mt_ga.machine_variants import late_command_machine
    from hybrid_mt_ga.tuning import family, gain_margin

    paths = family(trajectory)
    best = campaign.best
    record = summary(best, settings)
    record["family"] = [path.name for path in paths]
    record["usable"] = best.usable
    record["seeds"] = campaign.seeds
    record["best_seed"] = best.seed
    record["usable_seeds"] = [o.seed for o in campaign.outcomes if o.usable]
    if len(campaign.outcomes) > 1:
        record["spread"] = campaign.spread()
        record["per_seed"] = [summary(o, settings) for o in campaign.outcomes]

    # A family's runs and margins per path, labelled with it.
    def label(path, run: str) -> str:
        return run if len(paths) == 1 else f"{path.name}: {run}"

    record["robustness"] = []
    margins = {}
    if best.levels:
        late = late_command_machine(machine)
        for path in paths:
            for row in robustness(best, path, machine):
                record["robustness"].append({**row, "run": label(path, row["run"])})
            for mu in MARGIN_MU:
                margins[label(path, f"mu = {mu:g}")] = gain_margin(path, best.gains, machine, mu)
            if late is not None:  # None: a card that latches every period (no late step)
                margins[label(path, "mu = 1, commands late")] = gain_margin(
                    path, best.gains, late, 1.0
                )
    record["gain_margin"] = margins
    return record


def table_markdown(outcome: TuningOutcome) -> str:
    """One trajectory's results in the form of Tables 3, 5, 7 (gains, IAE, Er,max per level)."""
    from hybrid_mt_control.gains import GAIN_AXES, LEVEL_NAMES

    axes = [
        i
        for i, a in enumerate(GAIN_AXES)
        if any(
            getattr(lv.gains, f)[i] != 0.0
            for lv in outcome.levels
            for f in ("kc", "ke", "kv", "kp")
        )
    ]
    laws = sorted({lv.law for lv in outcome.levels})
    lines = [
        f"### Trajectory {outcome.trajectory} (seed {outcome.seed}, law {', '.join(laws)})",
        "",
        "| level | axis | Kv | Ke | Kc | IAE pos (mm) | Er,max pos (mm) | IAE ori (rad) | Er,max "
        "ori (rad) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    kp_axes = [i for i in axes if any(lv.gains.kp[i] != 0.0 for lv in outcome.levels)]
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
    if outcome.levels and outcome.levels[-1].per_path:  # a family: each path's figures
        lines += [
            "",
            "| path (CCPM gains above) | IAE pos (mm) | Er,max pos (mm) | IAE ori (rad) | Er,max "
            "ori (rad) | mean speed (mm/s) |",
            "|---|---|---|---|---|---|",
        ]
        lines += [
            f"| {row['trajectory']} | {row['iae_position_mm']:.4f} | "
            f"{row['er_max_position_mm']:.4f} | {row['iae_orientation_rad']:.5f} | "
            f"{row['er_max_orientation_rad']:.5f} | {row['speed_mm_per_s']:.3g} |"
            for row in outcome.levels[-1].per_path
        ]
    bound = sorted({g for lv in outcome.levels for g in lv.gains_on_bound})
    if kp_axes:  # law tracking_p: Kp is not in the paper's tables, so it is listed beside them
        lines += [
            "",
            "Kp (proportional gains on the tracking error, a departure from the paper; fixed "
            "from US on): "
            + ", ".join(f"{GAIN_AXES[i]} {outcome.levels[-1].gains.kp[i]:.4g}" for i in kp_axes)
            + ".",
        ]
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
    from hybrid_mt_ga.closed_loop import fixed_allocator, simulate
    from hybrid_mt_ga.machine_variants import (
        late_command_machine,
        machine_variant,
        stability_check_machine,
    )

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
    from hybrid_mt_control.gains import GAIN_AXES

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
    from hybrid_mt_ga.seed_campaign import SPREAD_FIGURES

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


# -- progress ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GenerationStats:
    """What a progress line says of one generation. A diverged member (or one out of a check)
    has no finite cost, so the statistics are over the finite costs only: ``best_cost`` is
    their lowest and ``mean_cost`` their mean, both NaN when every member diverged (and then
    never printed)."""

    members: int
    diverged: int
    best_cost: float
    mean_cost: float
    best_cost_so_far: float = math.inf

    @property
    def all_diverged(self) -> bool:
        return self.diverged >= self.members

    @classmethod
    def from_costs(
        cls, costs: Sequence[float], best_cost_so_far: float = math.inf
    ) -> GenerationStats:
        finite = [float(c) for c in costs if math.isfinite(c)]
        return cls(
            members=len(costs),
            diverged=len(costs) - len(finite),
            best_cost=min(finite) if finite else math.nan,
            mean_cost=sum(finite) / len(finite) if finite else math.nan,
            best_cost_so_far=best_cost_so_far,
        )

    @classmethod
    def from_record(cls, record, members: int) -> GenerationStats:
        """From an engine.GenerationRecord (its mean is already over the finite costs)."""
        finite = record.n_finite > 0
        return cls(
            members=members,
            diverged=members - record.n_finite,
            best_cost=record.best_cost if finite else math.nan,
            mean_cost=record.mean_cost if finite else math.nan,
            best_cost_so_far=record.best_cost_so_far,
        )


def progress_text(stats: GenerationStats) -> str:
    """The statistics part of a progress line; no NaN or inf ever reaches it."""
    if stats.all_diverged:
        text = f"all diverged ({stats.diverged} of {stats.members})"
    else:
        mean = "mean of finite" if stats.diverged else "mean"
        text = (
            f"best cost {stats.best_cost:.6g}  {mean} {stats.mean_cost:.6g}  "
            f"{stats.diverged} of {stats.members} diverged"
        )
    if math.isfinite(stats.best_cost_so_far):
        return f"{text}  best so far {stats.best_cost_so_far:.6g}"
    return f"{text}  no finite cost so far"


def progress_line(level: str, generation: int, generations: int, stats: GenerationStats) -> str:
    """One plain log line per generation (``generation`` counts from 1)."""
    return f"  {level:>4}  generation {generation:3d}/{generations}  {progress_text(stats)}"


BAR_WIDTH = 20  # characters of the terminal bar


def progress_bar(level: str, generation: int, generations: int, stats: GenerationStats) -> str:
    """The terminal form: a bar rewritten in place (carriage return, then erase to line end)."""
    filled = BAR_WIDTH * generation // max(generations, 1)
    bar = "#" * filled + "." * (BAR_WIDTH - filled)
    return f"\r  {level:>4} [{bar}] {generation:3d}/{generations}  {progress_text(stats)}\x1b[K"


class Progress:
    """The tuning callback that reports each generation to ``stream``: on a terminal one bar
    per level rewritten in place, otherwise (a log, a pipe) one plain line per generation."""

    def __init__(self, stream, generations: int, members: int, tty: bool | None = None):
        self.stream, self.generations, self.members = stream, generations, members
        self.tty = stream.isatty() if tty is None else tty
        self.open = False  # a bar without its newline yet
        from hybrid_mt_control.gains import LEVEL_NAMES

        self.level_names = LEVEL_NAMES

    def __call__(self, level: int, generation: int, record) -> None:
        stats = GenerationStats.from_record(record, self.members)
        name, done = self.level_names[level], generation + 1
        if self.tty:
            self.stream.write(progress_bar(name, done, self.generations, stats))
            self.open = done < self.generations
            if not self.open:
                self.stream.write("\n")
        else:
            self.stream.write(progress_line(name, done, self.generations, stats) + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End a bar left open (a level that stopped early) before other output."""
        if self.open:
            self.stream.write("\n")
            self.stream.flush()
            self.open = False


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


def refusal_of(outcome: TuningOutcome) -> str:
    """Why a tuning's gains are not usable, in one line (its first level that is not; '' when
    they are)."""
    from hybrid_mt_control.gains import LEVEL_NAMES

    if not outcome.levels:
        return "no level was tuned"
    level = next((lv for lv in outcome.levels if not lv.usable), None)
    if level is None:
        return ""
    if level.distinct_genomes and not level.certified_genomes:
        what = f"none of its {level.distinct_genomes} candidates has a stability certificate"
    elif level.certificate_refusal:
        what = f"no certificate ({level.certificate_refusal})"
    elif level.open_axes and math.isfinite(level.best_cost):
        what = f"no feedback on {', '.join(level.open_axes)} (open loop)"
    else:
        what = (
            f"each of its {level.certified_genomes} certified candidates diverged or held on a "
            "path or a check"
        )
    return f"{LEVEL_NAMES[level.level]} found no usable gains: {what}"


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
