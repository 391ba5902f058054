"""What a tune_offline run writes of a tuning: its JSON summary and record (with the robustness
runs and gain margins of the best gains), the tables in the form of the paper's Tables 3, 5, 7,
and why gains are not usable, in one line (``refusal_of``; tune_gains and the action too)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hybrid_mt_ga.closed_loop import MachineModel
    from hybrid_mt_ga.genome import GASettings
    from hybrid_mt_ga.seed_campaign import SeedCampaign
    from hybrid_mt_ga.tuning import TuningOutcome

# The model's modules (numba kernels) are imported where they are used: tune_offline imports
# this before it parses its arguments.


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
