"""A part program through the node graph (``demo --program``): planned, run in lockstep at CCPM,
and judged by its contour error along the programmed path.

Two contour errors are reported per sample: the controller's estimate |E_r| (Eq. 4-7, from the
reference's Frenet frame; at an exact-stop corner the reference stands still and the estimate
falls back as contour.py says) and the true distance of the actual tool point to the programmed
geometry (``feed_planning.distance_to_program``). "At corners" means within ``CORNER_RADIUS_MM``
of a block end where the path turns by more than 10 degrees.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

#: Samples whose actual tool point is this close to a corner count as "at the corner", mm.
CORNER_RADIUS_MM = 1.0


def contour_summary(program, tool_xyz: np.ndarray, estimate_mm: np.ndarray):
    """(summary, true distance [N] mm, corners [C, 3]): the summary holds the max and mean of
    the estimate and of the true distance, overall and at corners."""
    from hybrid_mt_control.feed_planning import corner_points, distance_to_program

    true_mm = distance_to_program(tool_xyz, program)
    corners = corner_points(program)
    if corners.size:
        gaps = np.linalg.norm(tool_xyz[:, None, :] - corners[None, :, :], axis=2).min(axis=1)
        at_corner = gaps <= CORNER_RADIUS_MM
    else:
        at_corner = np.zeros(len(tool_xyz), dtype=bool)

    def stats(values, mask):
        return (
            {"max_mm": float(values[mask].max()), "mean_mm": float(values[mask].mean())}
            if mask.any()
            else None
        )

    every = np.ones(len(tool_xyz), dtype=bool)
    summary = {
        "samples": int(len(tool_xyz)),
        "corners": int(len(corners)),
        "samples_at_corners": int(at_corner.sum()),
        "true_distance": {"all": stats(true_mm, every), "at_corners": stats(true_mm, at_corner)},
        "estimate": {
            "all": stats(estimate_mm, every),
            "at_corners": stats(estimate_mm, at_corner),
        },
    }
    return summary, true_mm, corners


def run_program(
    planned,
    program_path: Path,
    gains: Path,
    out: Path,
    timeout_s: float,
    runs: list[tuple[str, str, dict]],
) -> int:
    """Run ``program_path`` (``planned``: its PlannedProgram) through the graph once per
    (strategy, label, extra launch arguments); write OUT/demo/program_<name>.{md,json,png}.
    Returns the exit status."""
    import sys

    from hybrid_mt_bringup.graph_run import outcome, run_graph
    from hybrid_mt_bringup.report.figures import figure_program_contour
    from hybrid_mt_control.feed_planning import programmed_path

    program, trajectory = planned.program, planned.trajectory
    name = Path(program_path).stem
    print(
        f"demo: part program {program_path}: {len(program.moves)} moves, "
        f"{trajectory.n_samples} samples ({trajectory.n_samples * trajectory.period_s:.1f} s), "
        f"exact stop at every block, gains {gains}",
        flush=True,
    )
    rows, figures = [], []
    out_dir = out / "demo"
    out_dir.mkdir(parents=True, exist_ok=True)
    for k, (strategy, label, extra) in enumerate(runs):
        print(f"demo: running the graph (lockstep, {name}, {label}) ...", flush=True)
        record = run_graph(
            str(Path(program_path).resolve()),
            strategy,
            gains,
            out / "logs" / f"demo_program_{name}_{k}_{strategy}",
            timeout_s,
            extra,
        )
        if not (record.finished or record.held):
            print(f"demo: the graph did not finish: {record.summary()}", file=sys.stderr)
            return 1
        steps = sorted(record.states)
        tool = record.tool_pose()[:, :3]
        estimate = np.array([record.states[n].position_contour_error_mm for n in steps])
        summary, true_mm, corners = contour_summary(program, tool, estimate)
        figure = out_dir / f"program_{name}_{k}_{strategy}.png"
        figure_program_contour(
            f"{name}: {label}, true contour error max {true_mm.max():.3f} mm",
            programmed_path(program, 0.05),
            tool,
            true_mm,
            corners,
            figure,
        )
        figures.append(figure)
        last = record.last
        rows.append(
            {
                "run": label,
                "strategy": strategy,
                "outcome": outcome(record),
                "iae_position_mm": last.iae_position_mm,
                "er_max_position_mm": last.er_max_position_mm,
                "contour": summary,
                "figure": str(figure),
            }
        )
        print(f"demo:   {record.summary()}")
    lines = [
        f"# Part program {name} through the node graph (lockstep, CCPM)",
        "",
        f"{program_path}: {len(program.moves)} moves, {trajectory.n_samples} samples, exact stop "
        f"at every block; gains {gains}.",
        "",
        "| run | outcome | Er,max (estimate) mm | true max mm | true mean mm "
        "| at corners: estimate max | true max |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        c = r["contour"]
        true_all, est_all = c["true_distance"]["all"], c["estimate"]["all"]
        corner_est = c["estimate"]["at_corners"] or {"max_mm": float("nan")}
        corner_true = c["true_distance"]["at_corners"] or {"max_mm": float("nan")}
        lines.append(
            f"| {r['run']} | {r['outcome']} | {est_all['max_mm']:.4f} | "
            f"{true_all['max_mm']:.4f} | {true_all['mean_mm']:.4f} | "
            f"{corner_est['max_mm']:.4f} | {corner_true['max_mm']:.4f} |"
        )
    lines += ["", "Figures: " + ", ".join(str(f) for f in figures), ""]
    text = "\n".join(lines)
    (out_dir / f"program_{name}.md").write_text(text)
    (out_dir / f"program_{name}.json").write_text(
        json.dumps(
            {"program": str(program_path), "gains_file": str(gains), "runs": rows}, indent=2
        )
    )
    print()
    print(text)
    print(f"demo: wrote {out_dir / f'program_{name}.md'} and .json")
    return 0
