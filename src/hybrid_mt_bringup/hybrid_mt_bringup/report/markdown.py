"""report.md: the tables beside the paper's values, the claims, the diagnostics and the figures."""

from __future__ import annotations

import os
from pathlib import Path

from hybrid_mt_bringup.report.claims import fmt
from hybrid_mt_bringup.report.paper import (
    AXES,
    LEVEL_ORDER,
    PAPER_ALLOCATION,
    PAPER_LEVELS,
    PAPER_NOTE,
    STRATEGY_LABEL,
    STRATEGY_ORDER,
    TABLE_AXES,
    TABLE_OF,
)
from hybrid_mt_ga.tuning_report import splitter_stop_note


def _g(value) -> str:
    if value is None:
        return "—"
    return "0" if value == 0 else f"{value:.4g}"


def levels_table(traj: str, tables: dict) -> list[str]:
    lines = [
        f"### Trajectory {traj} (form of {TABLE_OF[traj]})",
        "",
        "Gains: ours (card command units per mm or rad) | paper's (unstated units: not comparable "
        "in "
        "absolute value). Indices: ours | paper's.",
        "",
        "| level | axis | Kv | Ke | Kc | paper Kv | paper Ke | paper Kc | IAE pos (mm) | paper | "
        "Er,max pos (mm) | paper | IAE ori (rad) | paper | Er,max ori (rad) | paper |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for level in LEVEL_ORDER:
        row = tables.get(level)
        if row is None:
            lines.append(f"| {level} | — | run missing | | | | | | | | | | | | | |")
            continue
        paper = PAPER_LEVELS[traj][level]
        for i, axis in enumerate(TABLE_AXES[traj]):
            a = AXES.index(axis)
            gains = row.get("gains") or {}
            ours = [_g(gains[f][a]) if gains else "—" for f in ("kv", "ke", "kc")]
            theirs = [_g(paper[f].get(axis)) for f in ("kv", "ke", "kc")]
            if i == 0:
                idx = []
                for key, pkey, d in (
                    ("iae_position_mm", "iae_position", 4),
                    ("er_max_position_mm", "er_max_position", 4),
                    ("iae_orientation_rad", "iae_orientation", 5),
                    ("er_max_orientation_rad", "er_max_orientation", 5),
                ):
                    idx += [fmt(row.get(key), d), _g(paper.get(pkey))]
                lines.append(f"| {level} | {axis} | " + " | ".join(ours + theirs + idx) + " |")
            else:
                lines.append(f"|  | {axis} | " + " | ".join(ours + theirs) + " | | | | | | | | |")
    lines.append("")
    stats = [
        f"{lv}: {tables[lv]['tuning']['evaluations']} evaluations, "
        f"{tables[lv]['tuning']['wall_time_s']:.1f} s"
        for lv in LEVEL_ORDER
        if lv in tables and (tables[lv].get("tuning") or {}).get("evaluations") is not None
    ]
    if stats:
        lines += [
            "GA tuning (offline, loop-wise, Tables 2/4/6 settings): " + "; ".join(stats) + ".",
            "",
        ]
    certified = [lv for lv in LEVEL_ORDER if (tables.get(lv) or {}).get("certificate")]
    if certified:
        lines += [
            "Stability certificate of these gains on this trajectory (docs/stability.md): the "
            "worst spectral radius per period over its configurations (proven: below the 10 s "
            "settling bound on time and one step late, below 1 with the gains x2), and the "
            "smallest classical margins over the axes, mu and delay (python-control); Kp, the "
            "departure from the paper's law, beside them.",
            "",
            "| level | certificate | spectral radius | gain margin | phase margin (deg) | "
            "delay margin (ms) | Kp x, y, z, alpha, beta, gamma |",
            "|---|---|---|---|---|---|---|",
        ]
        for lv in certified:
            c = tables[lv]["certificate"]
            kp = (tables[lv].get("gains") or {}).get("kp") or [0.0] * 6
            verdict = "proven" if c["proven"] else f"refused: {c['refusal']}"
            lines.append(
                f"| {lv} | {verdict} | {c['spectral_radius']:.5f} | {c['gain_margin']:.2f} | "
                f"{c['phase_margin_deg']:.1f} | {1e3 * c['delay_margin_s']:.1f} | "
                + ", ".join(_g(v) for v in kp)
                + " |"
            )
        lines.append("")
    return lines


def allocation_table(traj: str, rows: dict) -> list[str]:
    paper = PAPER_ALLOCATION.get(traj, {})
    title = {
        "one": "Table 9 (position)",
        "two": "no table in the paper: Sec. 4.5.2, allocation irrelevant",
        "three": "Tables 10 (position) and 11 (orientation)",
    }[traj]
    lines = [
        f"### Trajectory {traj}: without vs with allocation ({title})",
        "",
        "| run | IAE pos (mm) | paper | Er,max pos (mm) | paper | IAE ori (rad) | paper | Er,max "
        "ori (rad) | paper "
        "| mean mu | mu != 1 | leg motion f / f(1,1) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for strategy in STRATEGY_ORDER:
        row = rows.get(strategy)
        if row is None:
            continue
        p = paper.get(strategy, {})
        mu = row.get("mu", {})
        leg = row.get("leg_motion", {})
        cells = [
            fmt(row["iae_position_mm"], 4),
            _g(p.get("iae_position")),
            fmt(row["er_max_position_mm"], 4),
            _g(p.get("er_max_position")),
            fmt(row["iae_orientation_rad"], 5),
            _g(p.get("iae_orientation")),
            fmt(row["er_max_orientation_rad"], 5),
            _g(p.get("er_max_orientation")),
            f"({mu['mean'][0]:.3f}, {mu['mean'][1]:.3f})" if mu else "—",
            f"{100 * mu.get('fraction_off_one', 0):.0f}%" if mu else "—",
            f"{leg['ratio_to_at_one']:.4f}" if leg else "—",
        ]
        lines.append(f"| {STRATEGY_LABEL[strategy]} | " + " | ".join(cells) + " |")
    lines.append("")
    return lines


def markdown(report: dict, runs: dict) -> str:
    s = report["settings"]
    lines = [
        "# Report: Chin & Chen (2007) reproduced on the simulated hybrid machine",
        "",
        f"Generated by `report` ({report['mode']}). Trajectories: {', '.join(s['trajectories'])}; "
        f"duration {s['duration_s']:g} s per run; allocation seed {s['seed']}.",
        "",
        "Sources of the runs:",
        "",
    ]
    for key, run in report["runs"].items():
        lines.append(f"- `{key}`: {run['source']}")
    lines += [
        "",
        "Gains (never re-tuned by the report): a bag's run shows the gains the bag ran with (its "
        "custom_data `hmt.gains`); the simulator and the GA tuning statistics use:",
        "",
    ]
    for traj, src in report["gains_sources"].items():
        lines.append(f"- trajectory {traj}: {src}")
    for warning in report.get("warnings", []):
        lines.append(f"- warning: {warning}")
    lines += [
        "",
        PAPER_NOTE,
        "",
        "Contour error: the Koren-style estimate at the reference point, IAE = mean |E|, "
        "Er,max = max |E| over the run (docs/control-law.md). Levels without allocation run with "
        "mu = (1, 1).",
        "",
        "## Tuned gains and tracking results (Tables 3, 5, 7)",
        "",
    ]
    for traj in s["trajectories"]:
        lines += levels_table(traj, report["tables"]["levels"].get(traj, {}))
    lines += [
        "## Motion allocation (Tables 9, 10, 11)",
        "",
        "Without allocation mu = (1, 1); GA = the paper's online GA (Table 8: 2 x 10 bits, "
        "population 20, 10 generations; allocation_profile paper, not the graph's default "
        "recommended); exact = the true minimiser of the leg motion (Eq. 14) at the same "
        "state. "
        "'mu != 1': share of the steps with an x-y part where mu differs from (1, 1); 'leg "
        "motion': "
        "summed f(mu) over summed f(1, 1) at the states of the run.",
        "",
    ]
    for traj in s["trajectories"]:
        rows = report["tables"]["allocation"].get(traj, {})
        if rows:
            lines += allocation_table(traj, rows)
    lines += [
        "## The paper's claims, checked",
        "",
        "| # | claim | paper | criterion | measured | verdict |",
        "|---|---|---|---|---|---|",
    ]
    for c in report["claims"]:
        lines.append(
            f"| {c['id']} | {c['claim']} | {c['paper']} | {c['criterion']} | {c['measured']} | "
            f"**{c['verdict']}** |"
        )
    notes = [c for c in report["claims"] if c.get("note")]
    if notes:
        lines += ["", "Notes:", ""]
        lines += [f"- {c['id']}: {c['note']}" for c in notes]
    diag = report.get("diagnostics", {}).get("constant_mu")
    lines += [
        "",
        "## Allocation and the loop gain",
        "",
        "Whatever share 1 - mu of the x-y command the allocation gives the platform is executed "
        "by the legs (Eq. 26; leg plant Eq. 15: another gain and resonance than the base's, "
        "Eq. 16-17). With machine.yaml's split: literal (Eq. 24-26 as written) the x-y loop "
        "gain therefore changes with mu; split: plant_normalised converts the share with the "
        "plants' velocity gains and leaves it alone. The gains are tuned at mu = (1, 1), "
        "the paper's procedure, with one rule added (docs/tuning.md): every candidate must also "
        "run under constant mu = 0.5 and 0 without diverging or holding. Eq. 14 minimises leg "
        "motion step by step, not the contour error: this report runs the paper's GA "
        "(allocation_profile paper), which raises Er,max here. The GA with a warm start and a "
        "penalty on mu changes (allocation_profile recommended, the graph's default and what "
        "make demo runs beside the paper's) does no harm on the paper's trajectories over 8 "
        "seeds; the study over readings, options, GA seeds and tuning "
        "seeds is docs/allocation.md (python -m hybrid_mt_ga.allocation_study).",
    ]
    if diag:
        lines += [
            "",
            "Diagnostic (simulator only, not part of the bag/simulator comparison): the CCPM "
            "gains under constant mu, with an ideal card latching every 20 ms period, and with "
            "every command one 10 ms step late (a loaded host in realtime):",
            "",
            "| trajectory | run | IAE pos (mm) | Er,max pos (mm) | IAE ori (rad) | Er,max ori "
            "(rad) | stopped |",
            "|---|---|---|---|---|---|---|",
        ]
        for row in diag:
            stopped = (row["stopped"] or "no") + splitter_stop_note(row)
            lines.append(
                f"| {row['trajectory']} | {row['run']} | {fmt(row['iae_position_mm'], 4)} | "
                f"{fmt(row['er_max_position_mm'], 4)} | {fmt(row['iae_orientation_rad'], 5)} | "
                f"{fmt(row['er_max_orientation_rad'], 5)} | {stopped} |"
            )
    band = report.get("diagnostics", {}).get("workspace_band")
    if band:
        lines += [
            "",
            "## The platform's workspace band",
            "",
            "Eq. 14 looks one step ahead and mu in [0, 1] never brings the platform back, so a "
            "segment whose steps the allocation keeps sharing walks the platform off centre. "
            "Trajectory three's CCPM gains, the allocation on, the band off (inf) and on "
            "(machine.yaml platform_xy_band_mm; docs/allocation.md). At a constant tilt the "
            "optimum of a pure translation is mu = (1, 1), so nothing walks; while tilting, the "
            "platform takes a share of every step:",
            "",
            "| segment | allocation | band (mm) | largest platform x-y offset (mm) | "
            "Er,max pos (mm) | stop periods | stopped |",
            "|---|---|---|---|---|---|---|",
        ]
        for row in band:
            lines.append(
                f"| {row['segment']} | {row['allocation']} | "
                f"{'off' if row['band_mm'] == float('inf') else fmt(row['band_mm'], 1)} | "
                f"{fmt(row['max_platform_xy_mm'], 3)} | {fmt(row['er_max_position_mm'], 4)} | "
                f"{row['stop_commands']} | {row['stopped'] or 'no'} |"
            )
    cards = report.get("diagnostics", {}).get("card_timing")
    if cards:
        lines += [
            "",
            "## Card timing",
            "",
            "The PCI-8134 latches a command every 50 ms, so of the five 20 ms commands of two "
            "card cycles three never act (docs/plants-and-card.md). The same gains (tuned with "
            "the 50 ms latch) with an ideal card that latches every period, mu = 1:",
            "",
            "| trajectory | level | IAE pos 50 ms | IAE pos 20 ms | Er,max pos 50 ms | "
            "Er,max pos 20 ms | IAE ori 50 ms | IAE ori 20 ms |",
            "|---|---|---|---|---|---|---|---|",
        ]
        slow, ideal = "50 ms (PCI-8134)", "20 ms (ideal)"
        for row in cards:
            a, b = row[slow], row[ideal]
            lines.append(
                f"| {row['trajectory']} | {row['level']} | {fmt(a['iae_position_mm'], 4)} | "
                f"{fmt(b['iae_position_mm'], 4)} | {fmt(a['er_max_position_mm'], 4)} | "
                f"{fmt(b['er_max_position_mm'], 4)} | {fmt(a['iae_orientation_rad'], 5)} | "
                f"{fmt(b['iae_orientation_rad'], 5)} |"
            )
    agreement = report.get("agreement")
    if agreement:
        lines += [
            "",
            "## Graph (bags) vs in-process simulator",
            "",
            "Same gains, same seed; largest absolute difference of any per-sample series or "
            "index:",
            "",
            "| run | max difference |",
            "|---|---|",
        ]
        lines += [f"| `{k}` | {v:.3g} |" for k, v in agreement.items()]
    lines += ["", "## Figures", ""]
    for fig in report["figures"]:
        rel = os.path.relpath(fig, report["report_dir"])
        lines.append(f"![{Path(fig).stem}]({rel})")
        lines.append("")
    return "\n".join(lines) + "\n"
