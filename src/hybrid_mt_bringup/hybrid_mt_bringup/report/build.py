"""Putting the report together: the runs from bags and/or the simulator, their indices, the
tables, claims and figures, written as report.json and report.md."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from hybrid_mt_bringup.report.bags import find_bags, read_bag, record_graph_runs
from hybrid_mt_bringup.report.claims import check_claims
from hybrid_mt_bringup.report.figures import make_figures
from hybrid_mt_bringup.report.markdown import markdown
from hybrid_mt_bringup.report.paper import (
    LEVEL_ORDER,
    PAPER_ALLOCATION,
    PAPER_LEVELS,
    PAPER_NOTE,
    STRATEGY_ORDER,
)
from hybrid_mt_bringup.report.runs import (
    ReportError,
    RunData,
    RunSpec,
    card_timing_diagnostic,
    constant_mu_diagnostic,
    gains_lists,
    load_tuning,
    needed_runs,
    run_metrics,
    series_difference,
    simulate_run,
    workspace_band_diagnostic,
)


def _json_safe(value):
    if isinstance(value, float):
        return value if math.isfinite(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        return _json_safe(value.item())
    return value


def certificate_row(gains, trajectory: str) -> dict:
    """The stability certificate of a level's gains on its trajectory (docs/stability.md): proven
    or why not, the worst spectral radius, and the smallest classical margins over the axes."""
    from hybrid_mt_control.machine import load_machine
    from hybrid_mt_control.stability import LoopModel, certify
    from hybrid_mt_control.trajectories import paper_trajectory

    certificate = certify(
        gains, LoopModel.from_config(load_machine()), paper_trajectory(trajectory)
    )
    return {
        "proven": certificate.proven,
        "refusal": certificate.refusal,
        "spectral_radius": certificate.worst_radius,
        "gain_margin": min(m.gain_margin for m in certificate.margins),
        "phase_margin_deg": min(m.phase_margin_deg for m in certificate.margins),
        "delay_margin_s": min(m.delay_margin_s for m in certificate.margins),
    }


def machine_scene_figure(bag_paths: dict, out_dir: Path, warnings: list):
    """The scene of one recorded run (a CCPM run of the last trajectory if there is one) at the
    start, the middle and the end (bag_view's scenes, scene_plot's drawing)."""
    from hybrid_mt_bringup.bag_view import BagViewError, write_view
    from hybrid_mt_bringup.scene_plot import render_scenes

    key = max((k for k in bag_paths if "CCPM" in k), default=max(bag_paths))
    try:
        scenes = write_view(bag_paths[key], None)
    except BagViewError as error:
        warnings.append(f"no machine picture: {error}")
        return None
    picked = [scenes[round(t * (len(scenes) - 1))] for t in (0.0, 0.5, 1.0)]
    return render_scenes(picked, out_dir / "machine_scene.png")


def build_report(args) -> dict:
    out_dir = Path(args.out)
    report_dir = out_dir / "report"
    trajectories = tuple(args.trajectories)
    specs = needed_runs(trajectories, tuple(args.levels), tuple(args.strategies))
    tuning = {
        t: src
        for t in trajectories
        if (src := load_tuning(t, out_dir, args.tuning_dir)) is not None
    }
    use_bags = not args.simulate
    use_sim = not args.from_bags_only
    expected_n = int(round(args.duration / 0.02)) + 1

    bag_dirs = list(args.bags or [])
    if use_bags and not bag_dirs and (out_dir / "bags").is_dir():
        bag_dirs = [out_dir / "bags"]
    if args.record_graph:
        missing = [t for t in trajectories if t not in tuning]
        if missing:
            raise ReportError(f"no tuned gains for trajectories {missing}; run tune_offline first")
        record_dir = Path(args.bags[0]) if args.bags else out_dir / "bags"
        record_graph_runs(
            specs,
            record_dir,
            tuning,
            args.duration,
            args.seed,
            args.timeout,
            force=args.force_record,
        )
        bag_dirs = list(dict.fromkeys([*bag_dirs, record_dir]))

    bag_runs: dict[str, RunData] = {}
    bag_paths: dict[str, Path] = {}
    warnings = []
    if use_bags:
        wanted = {s.key for s in specs}
        for path in sorted(find_bags(bag_dirs), key=lambda p: p.stat().st_mtime):
            try:
                run = read_bag(path)
            except Exception as exc:  # a broken or foreign bag: say so, go on
                warnings.append(f"skipped bag {path}: {exc}")
                continue
            if run.spec.key in wanted and run.n_samples == expected_n:
                if run.spec.key in bag_runs:
                    warnings.append(f"{run.spec.key}: using the newer bag {path}")
                bag_runs[run.spec.key] = run  # newest last
                bag_paths[run.spec.key] = path
    for key, run in bag_runs.items():
        source = tuning.get(run.spec.trajectory)
        if (
            source is not None
            and run.gains
            and run.gains != gains_lists(source.gains[run.spec.level])
        ):
            warnings.append(
                f"{key}: the bag ran with other gains than {source.path} (the tables show the "
                "bag's)"
            )
    runs: dict[str, RunData] = {}
    sim_runs: dict[str, RunData] = {}
    for spec in specs:
        if spec.key in bag_runs:
            runs[spec.key] = bag_runs[spec.key]
        if use_sim and spec.trajectory in tuning:  # also beside a bag: the agreement check
            sim_runs[spec.key] = simulate_run(
                spec, tuning[spec.trajectory].gains[spec.level], args.duration, args.seed
            )
            runs.setdefault(spec.key, sim_runs[spec.key])
    if not runs:
        raise ReportError(
            "no runs: no matching bags"
            + ("" if use_sim else " (--from-bags-only)")
            + (" and no tuned gains" if use_sim else "")
        )
    missing = [s.key for s in specs if s.key not in runs]
    if missing:
        warnings.append(f"runs missing: {', '.join(missing)}")

    metrics = {}
    for key, run in runs.items():
        m = run_metrics(run)
        m["timing"] = run.timing
        m["source"] = run.source
        m["gains"] = run.gains
        if run.notes:
            m["notes"] = run.notes
        metrics[key] = m

    tables = {"levels": {}, "allocation": {}}
    for traj in trajectories:
        rows = {}
        for level in LEVEL_ORDER:
            m = metrics.get(RunSpec(traj, level, "fixed").key)
            if m is None:
                continue
            row = {
                k: m[k]
                for k in (
                    "iae_position_mm",
                    "er_max_position_mm",
                    "iae_orientation_rad",
                    "er_max_orientation_rad",
                )
            }
            row["gains"] = m["gains"]
            stats = (tuning.get(traj).stats.get(level) if traj in tuning else None) or {}
            row["tuning"] = {**stats, "source": tuning[traj].path if traj in tuning else None}
            row["paper"] = PAPER_LEVELS[traj][level]
            if traj in tuning and level in tuning[traj].gains:
                row["certificate"] = certificate_row(tuning[traj].gains[level], traj)
            rows[level] = row
        tables["levels"][traj] = rows
        alloc = {}
        for strategy in STRATEGY_ORDER:
            m = metrics.get(RunSpec(traj, "CCPM", strategy).key)
            if m is None:
                continue
            alloc[strategy] = {
                k: m[k]
                for k in (
                    "iae_position_mm",
                    "er_max_position_mm",
                    "iae_orientation_rad",
                    "er_max_orientation_rad",
                )
            }
            for k in (
                "mu",
                "leg_motion",
                "ga_vs_exact",
                "fluctuation_position_mm",
                "fluctuation_orientation_rad",
            ):
                if k in m:
                    alloc[strategy][k] = m[k]
            alloc[strategy]["allocation_timing"] = m["timing"].get("allocation")
            alloc[strategy]["paper"] = PAPER_ALLOCATION.get(traj, {}).get(strategy)
        if alloc:
            tables["allocation"][traj] = alloc

    report_dir.mkdir(parents=True, exist_ok=True)
    figures = make_figures(runs, trajectories, report_dir / "figures")
    if bag_paths:  # the machine itself, as the live view draws it, from a recorded run
        picture = machine_scene_figure(bag_paths, report_dir / "figures", warnings)
        if picture is not None:
            figures.append(str(picture))
    mode = (
        "simulator only (--simulate)"
        if args.simulate
        else "bags only (--from-bags-only)"
        if args.from_bags_only
        else "bags where recorded, simulator for the rest"
    )
    report = {
        "generated_by": "hybrid_mt_bringup.report",
        "mode": mode,
        "report_dir": str(report_dir),
        "settings": {
            "trajectories": list(trajectories),
            "levels": list(args.levels),
            "strategies": list(args.strategies),
            "duration_s": args.duration,
            "seed": args.seed,
        },
        "gains_sources": {t: src.path for t, src in tuning.items()},
        "paper": {"levels": PAPER_LEVELS, "allocation": PAPER_ALLOCATION, "note": PAPER_NOTE},
        "tables": tables,
        "runs": metrics,
        "claims": check_claims(metrics, trajectories),
        "figures": figures,
        "warnings": warnings,
    }
    if use_sim and use_bags:
        agreement = {
            k: series_difference(bag_runs[k], sim_runs[k]) for k in bag_runs if k in sim_runs
        }
        if agreement:
            report["agreement"] = agreement
    if use_sim:
        report["diagnostics"] = {
            "constant_mu": constant_mu_diagnostic(tuning, trajectories, args.duration),
            "card_timing": card_timing_diagnostic(tuning, trajectories, args.duration),
            "workspace_band": workspace_band_diagnostic(tuning),
        }
    (report_dir / "report.json").write_text(json.dumps(_json_safe(report), indent=2) + "\n")
    (report_dir / "report.md").write_text(markdown(report, runs))
    return report
