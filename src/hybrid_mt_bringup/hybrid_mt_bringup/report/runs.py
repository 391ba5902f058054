"""Runs of the report and their indices: what a run is (RunSpec, RunData), the gains it runs
with (the offline tuning's, never re-tuned here), one run of the in-process simulator, and
``run_metrics``, the one function that computes every index from a run's per-sample series,
whether they came from a bag or from the simulator."""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hybrid_mt_bringup.report.paper import (
    LEVEL_ORDER,
    NEGLIGIBLE,
    ONLINE_BUDGET_MS,
    STRATEGY_ORDER,
)


class ReportError(RuntimeError):
    """A report that cannot be made as asked (no data, bad bag)."""


@dataclass(frozen=True, order=True)
class RunSpec:
    trajectory: str
    level: str
    strategy: str

    @property
    def key(self) -> str:
        return f"{self.trajectory}/{self.level}/{self.strategy}"

    @property
    def bag_name(self) -> str:
        return f"{self.trajectory}_{self.level}_{self.strategy}"


def needed_runs(trajectories, levels=LEVEL_ORDER, strategies=STRATEGY_ORDER) -> list[RunSpec]:
    """Every level without allocation, and CCPM with each allocation strategy."""
    specs = []
    for trajectory in trajectories:
        for level in levels:
            if "fixed" in strategies or level != "CCPM":
                specs.append(RunSpec(trajectory, level, "fixed"))
        if "CCPM" in levels:
            specs += [RunSpec(trajectory, "CCPM", s) for s in strategies if s != "fixed"]
    return list(dict.fromkeys(specs))


@dataclass
class RunData:
    """One closed-loop run as per-sample series (N samples; M = N - 1 commanded steps)."""

    spec: RunSpec
    source: str  # "simulator" or "bag:<path>"
    gains: dict  # kc/ke/kv lists at the run's level
    period_s: float
    reference: np.ndarray  # [N, 6] mm, rad
    tool: np.ndarray  # [N, 6] mm, rad
    platform: np.ndarray  # [N, 6] mm, rad (forward kinematics)
    eps_position: np.ndarray  # [N] |E_r| mm
    eps_orientation: np.ndarray  # [N] |E_or| rad
    mu: np.ndarray  # [M, 2]
    increment: np.ndarray  # [M, 6] planned step the allocation saw (Eq. 8)
    mu_platform: np.ndarray  # [M, 6] platform pose the allocation saw
    diverged_at: int = -1
    timing: dict = field(default_factory=dict)  # wall times, solver times: not reproducible
    notes: list = field(default_factory=list)

    @property
    def n_samples(self) -> int:
        return int(self.eps_position.shape[0])

    @property
    def time_s(self) -> np.ndarray:
        return np.arange(self.n_samples) * self.period_s


def _fluctuation(series: np.ndarray) -> tuple[float, float]:
    """(mean |change| per sample, the same relative to the mean): how "dynamic" an error is."""
    if series.size < 2:
        return 0.0, 0.0
    step = float(np.mean(np.abs(np.diff(series))))
    mean = float(np.mean(series))
    return step, (step / mean if mean > NEGLIGIBLE else 0.0)


def run_metrics(run: RunData) -> dict:
    """Every reproducible index of a run (the same function for bags and for the simulator)."""
    from hybrid_mt_ga.allocation import XY_STEP_THRESHOLD_MM, allocation_objective, exact_mu

    out = {
        "n_samples": run.n_samples,
        "duration_s": (run.n_samples - 1) * run.period_s,
        "diverged_at": int(run.diverged_at),
    }
    if run.diverged_at >= 0:
        out.update(
            iae_position_mm=math.inf,
            er_max_position_mm=math.inf,
            iae_orientation_rad=math.inf,
            er_max_orientation_rad=math.inf,
        )
        return out
    out["iae_position_mm"] = float(np.mean(run.eps_position))
    out["er_max_position_mm"] = float(np.max(run.eps_position))
    out["iae_orientation_rad"] = float(np.mean(run.eps_orientation))
    out["er_max_orientation_rad"] = float(np.max(run.eps_orientation))
    out["fluctuation_position_mm"], out["fluctuation_position_rel"] = _fluctuation(
        run.eps_position
    )
    out["fluctuation_orientation_rad"], out["fluctuation_orientation_rel"] = _fluctuation(
        run.eps_orientation
    )
    err = run.reference - run.tool
    out["final_position_error_mm"] = float(np.linalg.norm(err[-1, :3]))
    # Allocation: the mu history and the leg motion (Eq. 14) it produced, with f evaluated by the
    # allocation module's exact-IK objective at the states the allocation saw.
    mu = run.mu
    relevant = (np.abs(run.increment[:, 0]) > XY_STEP_THRESHOLD_MM) | (
        np.abs(run.increment[:, 1]) > XY_STEP_THRESHOLD_MM
    )
    off_one = np.any(np.abs(mu - 1.0) > 1e-9, axis=1)
    out["mu"] = {
        "mean": mu.mean(axis=0).tolist() if len(mu) else [1.0, 1.0],
        "min": mu.min(axis=0).tolist() if len(mu) else [1.0, 1.0],
        "relevant_steps": int(relevant.sum()),
        "steps_off_one": int(off_one.sum()),
        "fraction_off_one": float(off_one[relevant].mean()) if relevant.any() else 0.0,
    }
    if relevant.any():
        inc, pose = run.increment[relevant], run.mu_platform[relevant]
        f_mu = np.array(
            [allocation_objective(d, p, m) for d, p, m in zip(inc, pose, mu[relevant])]
        )
        f_11 = np.array([allocation_objective(d, p, np.ones(2)) for d, p in zip(inc, pose)])
        out["leg_motion"] = {
            "sum_f_mm2": float(f_mu.sum()),
            "sum_f_at_one_mm2": float(f_11.sum()),
            "ratio_to_at_one": float(f_mu.sum() / f_11.sum()) if f_11.sum() > 0 else 1.0,
        }
        if run.spec.strategy == "ga":
            best = np.array([exact_mu(d, p) for d, p in zip(inc, pose)])
            f_best = np.array([allocation_objective(d, p, m) for d, p, m in zip(inc, pose, best)])
            out["ga_vs_exact"] = {
                "mean_abs_mu_difference": np.abs(mu[relevant] - best).mean(axis=0).tolist(),
                "sum_f_ga_over_sum_f_exact": float(f_mu.sum() / f_best.sum())
                if f_best.sum() > 0
                else 1.0,
            }
    return out


def repository_roots() -> list[Path]:
    """Candidate roots holding docs/results: the working directory and its parents, and the
    source tree of this module (a symlink install resolves there)."""
    roots = []
    for start in (Path.cwd(), Path(__file__).resolve().parent):
        for parent in (start, *start.parents):
            if (parent / "docs" / "results").is_dir():
                roots.append(parent)
                break
    return list(dict.fromkeys(roots))


@dataclass
class TuningSource:
    trajectory: str
    path: str
    gains: dict  # level -> Gains (at level)
    stats: dict  # level -> {evaluations, wall_time_s, best_cost, gains_on_bound}


def load_tuning(trajectory: str, out_dir: Path, extra_dirs=()) -> TuningSource | None:
    from hybrid_mt_control.control_law import LEVELS, Gains

    candidates = [out_dir / "tuning" / f"tuning_{trajectory}.json"]
    candidates += [Path(d) / f"tuning_{trajectory}.json" for d in extra_dirs]
    candidates += [
        root / "docs" / "results" / f"tuning_{trajectory}.json" for root in repository_roots()
    ]
    for path in candidates:
        if not path.is_file():
            continue
        document = json.loads(path.read_text())
        gains, stats = {}, {}
        for level in document.get("levels", []):
            name = level["level"]
            gains[name] = Gains.from_dict(level["gains"]).at_level(LEVELS[name])
            stats[name] = {
                k: level.get(k)
                for k in (
                    "evaluations",
                    "wall_time_s",
                    "best_cost",
                    "gains_on_bound",
                    "stop_reason",
                )
            }
        if gains:
            # Loop-wise tuning: a level the file lacks takes the highest tuned level's gains.
            top = gains[max(gains, key=LEVEL_ORDER.index)]
            for name in LEVEL_ORDER:
                gains.setdefault(name, top.at_level(LEVELS[name]))
            return TuningSource(trajectory, str(path), gains, stats)
    from hybrid_mt_ga.gains_file import GainsFileError, read_gains_file

    try:
        from ament_index_python.packages import get_package_share_directory

        path = (
            Path(get_package_share_directory("hybrid_mt_bringup"))
            / "config"
            / f"gains_{trajectory}.yaml"
        )
        top = read_gains_file(path).gains  # the file's level is ignored: each level is a run
    except (ImportError, LookupError, GainsFileError):  # not installed, or no usable file
        return None
    return TuningSource(
        trajectory, str(path), {n: top.at_level(LEVELS[n]) for n in LEVEL_ORDER}, {}
    )


def gains_lists(gains) -> dict:
    """kc/ke/kv as lists of floats, as gains files and bags hold them."""
    from hybrid_mt_ga.gains_file import gain_lists

    return gain_lists(gains)


def simulate_run(spec: RunSpec, gains, duration_s: float, seed: int) -> RunData:
    """One run of the in-process simulator (closed_loop.simulate) with the allocator the graph's
    mu_allocator uses (allocation.allocate, per step, seed and step index), the GA being the
    paper's (the defaults of allocate: mu_allocator's profile paper), as Tables 9-11 are."""
    from hybrid_mt_control.trajectories import paper_trajectory
    from hybrid_mt_ga.allocation import allocate
    from hybrid_mt_ga.closed_loop import MachineModel, simulate

    trajectory = paper_trajectory(spec.trajectory, duration_s=duration_s)
    machine = MachineModel()
    solve_s, evaluations = [], []

    def allocator(step_index, increment, platform_pose):
        out = np.ones((platform_pose.shape[0], 2))
        steps = np.broadcast_to(increment, np.shape(platform_pose))  # [6]: the reference's
        for k, pose in enumerate(np.asarray(platform_pose)):
            result = allocate(
                spec.strategy, steps[k], pose, machine.geometry, seed=seed, step_index=step_index
            )
            out[k] = (result.mu_x, result.mu_y)
            if result.relevant:
                solve_s.append(result.solve_time_s)
                evaluations.append(result.evaluations)
        return out

    started = time.perf_counter()
    result = simulate(trajectory, gains, machine, allocator)
    wall = time.perf_counter() - started
    n = trajectory.n_samples
    diverged = int(result.diverged_at[0])
    timing = {
        "wall_time_s": wall,
        "speed_vs_realtime": (n - 1) * trajectory.period_s / wall if wall > 0 else 0.0,
    }
    if solve_s and spec.strategy != "fixed":
        ms = np.array(solve_s) * 1e3
        timing["allocation"] = {
            "requests": len(ms),
            "solve_time_median_ms": float(np.median(ms)),
            "solve_time_p99_ms": float(np.percentile(ms, 99)),
            "solve_time_max_ms": float(ms.max()),
            "over_budget": int(np.sum(ms > ONLINE_BUDGET_MS)),
            "evaluations_per_request": float(np.mean(evaluations)),
            "evaluations_total": int(np.sum(evaluations)),
            "source": "allocation.allocate timed in the simulator",
        }
    last = n if diverged < 0 else diverged
    return RunData(
        spec=spec,
        source="simulator",
        gains=gains_lists(gains),
        period_s=trajectory.period_s,
        reference=trajectory.pose[:last].copy(),
        tool=result.tool_pose[0, :last],
        platform=result.platform_pose[0, :last],
        eps_position=np.linalg.norm(result.position_contour_error[0, :last], axis=-1),
        eps_orientation=np.linalg.norm(result.orientation_contour_error[0, :last], axis=-1),
        mu=result.mu[0, : max(0, last - 1)],
        increment=trajectory.increments[: max(0, last - 1)].copy(),
        mu_platform=result.platform_pose[0, : max(0, last - 1)],
        diverged_at=diverged,
        timing=timing,
        notes=[result.reason[0]] if diverged >= 0 else [],
    )


def series_difference(a: RunData, b: RunData) -> float:
    if a.n_samples != b.n_samples or len(a.mu) != len(b.mu):
        return math.inf
    return float(
        max(
            np.max(np.abs(a.tool - b.tool)),
            np.max(np.abs(a.platform - b.platform)),
            np.max(np.abs(a.eps_position - b.eps_position)),
            np.max(np.abs(a.eps_orientation - b.eps_orientation)),
            np.max(np.abs(a.mu - b.mu)) if len(a.mu) else 0.0,
        )
    )


def constant_mu_diagnostic(tuning: dict, trajectories, duration_s: float) -> list[dict]:
    """CCPM gains of each tuned trajectory under constant mu = 1, 0.5, 0, with the ideal 20 ms
    card and with every command one step late (tune_offline's robustness runs,
    tuning_report.robustness)."""
    from types import SimpleNamespace

    from hybrid_mt_control.trajectories import paper_trajectory
    from hybrid_mt_ga.closed_loop import MachineModel
    from hybrid_mt_ga.tuning_report import robustness

    rows = []
    for traj in trajectories:
        if traj not in tuning or "CCPM" not in tuning[traj].gains:
            continue
        trajectory = paper_trajectory(traj, duration_s=duration_s)
        gains = SimpleNamespace(gains=tuning[traj].gains["CCPM"])
        for row in robustness(gains, trajectory, MachineModel()):
            rows.append({"trajectory": traj, **row})
    return rows


def card_timing_diagnostic(tuning: dict, trajectories, duration_s: float) -> list[dict]:
    """Every tuned level with the PCI-8134's 50 ms latch and with an ideal 20 ms card, same gains
    (tuned with the 50 ms card), mu = 1."""
    from hybrid_mt_control.trajectories import paper_trajectory
    from hybrid_mt_ga.closed_loop import MachineModel, simulate
    from hybrid_mt_ga.machine_variants import machine_variant

    cards = (("50 ms (PCI-8134)", MachineModel()), ("20 ms (ideal)", None))
    rows = []
    for traj in trajectories:
        if traj not in tuning:
            continue
        trajectory = paper_trajectory(traj, duration_s=duration_s)
        for level, gains in tuning[traj].gains.items():
            row: dict = {"trajectory": traj, "level": level}
            for label, machine in cards:
                machine = machine or machine_variant("card_20ms")
                r = simulate(trajectory, gains, machine)
                row[label] = {
                    "iae_position_mm": float(r.iae_position[0]),
                    "er_max_position_mm": float(r.er_max_position[0]),
                    "iae_orientation_rad": float(r.iae_orientation[0]),
                    "stopped": r.reason[0] or None,
                }
            rows.append(row)
    return rows


def workspace_band_diagnostic(tuning: dict) -> list[dict]:
    """Trajectory three's CCPM gains on two straight segments not in the paper, the allocation
    on, with the platform's workspace band off and on: a constant 5 deg tilt (150 mm along x;
    the base's travel widened to 200 mm for it, machine.yaml has +/-100 mm) and a tilting one
    (beta at 0.01 rad/s, 50 mm; a 1 mm band, so that it binds within the segment)."""
    import math

    from hybrid_mt_control.trajectories import paper_trajectory, parametric_trajectory
    from hybrid_mt_ga.allocation import RECOMMENDED_GA_OPTIONS, make_allocator
    from hybrid_mt_ga.closed_loop import MachineModel, simulate

    if "three" not in tuning or "CCPM" not in tuning["three"].gains:
        return []
    gains = tuning["three"].gains["CCPM"]
    start = paper_trajectory("three").pose[0]

    def segment(speed_mm_s, beta_rad, beta_rate_rad_s):
        def pose(t):
            p = np.tile(start, (t.size, 1))
            p[:, 0] += speed_mm_s * t
            p[:, 4] = beta_rad + beta_rate_rad_s * t
            return p

        return pose

    cases = (
        (
            "150 mm along x at a constant 5 deg tilt",
            parametric_trajectory("tilted", segment(10.0, math.radians(5.0), 0.0), 15.0),
            10.0,
        ),
        (
            "50 mm along x while tilting 0.01 rad/s",
            parametric_trajectory("tilting", segment(5.0, 0.0, -0.01), 10.0),
            1.0,
        ),
    )
    allocators = (
        ("exact", lambda: make_allocator("exact")),
        (
            "GA, allocation_profile recommended",
            lambda: make_allocator("ga", seed=1, ga_options=RECOMMENDED_GA_OPTIONS),
        ),
    )
    rows = []
    for label, trajectory, band in cases:
        for name, allocator in allocators:
            for band_mm in (math.inf, band):
                machine = MachineModel(platform_xy_band_mm=band_mm, base_travel_mm=200.0)
                r = simulate(trajectory, gains, machine, allocator())
                rows.append(
                    {
                        "segment": label,
                        "allocation": name,
                        "band_mm": band_mm,
                        "max_platform_xy_mm": float(np.nanmax(np.abs(r.platform_pose[0, :, :2]))),
                        "er_max_position_mm": float(r.er_max_position[0]),
                        "stop_commands": int(r.stop_commands[0]),
                        "stopped": r.reason[0] or None,
                    }
                )
    return rows
