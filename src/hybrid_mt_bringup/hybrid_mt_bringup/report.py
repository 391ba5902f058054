"""`report`: the paper's tables, claims and figures, from bags of graph runs and/or the simulator.

    report --out out                          # bags in out/bags where present, simulator for the rest
    report --out out --simulate               # the in-process simulator only
    report --out out --from-bags-only         # recorded bags only (no simulator at all)
    report --out out --record-graph           # first record the missing graph runs into out/bags
    report --out out --bags DIR [DIR ...]     # bags from elsewhere (directories are searched)

Writes ``<out>/report/``: ``report.md`` (Tables 3, 5, 7 and 9, 10, 11 beside the paper's
published values; the paper's qualitative claims checked one by one with a verdict), ``report.json``
(every number of the tables, per trajectory, level and strategy) and ``figures/*.png`` (in the
manner of Figs. 12, 14, 16-26).

Runs: for each trajectory, US, CCS and CCPM without allocation (mu = (1, 1), strategy "fixed"),
and CCPM with the paper's online GA allocation ("ga") and with the exact optimum ("exact").
Gains: the offline-tuned gains of out/tuning/tuning_<trajectory>.json, else
docs/results/tuning_<trajectory>.json (``tune_offline --paper-tables``), else the shipped
config/gains_<trajectory>.yaml; the report never tunes. A bag carries the gains it ran with
(custom_data ``hmt.gains``), so a report from bags alone needs nothing else; the tuning's
evaluations and wall times are read from the tuning JSON when there is one.

A lockstep graph run equals the simulator (test/test_graph_lockstep.py), so a report from bags of
lockstep runs and one from the simulator with the same gains agree to round-off; every index here
is computed by the same function from the same per-sample series in both cases.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

TRAJECTORIES = ("one", "two", "three")
LEVEL_ORDER = ("US", "CCS", "CCPM")
STRATEGY_ORDER = ("fixed", "ga", "exact")
STRATEGY_LABEL = {"fixed": "CCPM (mu = 1, 1)", "ga": "CCPM (GA)", "exact": "CCPM (exact)"}
STRATEGY_SHORT = {"fixed": "without allocation (mu = 1, 1)", "ga": "GA allocation (Table 8)",
                  "exact": "exact optimum"}
AXES = ("x", "y", "z", "alpha", "beta", "gamma")
#: Axes the paper's tables list per trajectory.
TABLE_AXES = {"one": ("x", "y", "z"), "two": ("alpha", "beta", "gamma"),
              "three": ("x", "y", "z", "alpha", "beta", "gamma")}
#: What each trajectory moves: the quantities whose contour error the paper reports.
MOVES = {"one": ("position",), "two": ("orientation",), "three": ("position", "orientation")}
TABLE_OF = {"one": "Table 3", "two": "Table 5", "three": "Table 7"}
ONLINE_BUDGET_MS = 20.0
DEFAULT_DURATION_S = 10.0
#: Numbers below this are round-off (orientation errors of a trajectory without rotation).
NEGLIGIBLE = 1e-9

# ---------------------------------------------------------------------------------------------
# PAPER DATA: the values published in Chin & Chen (2007), copied from its Tables 3, 5, 7, 9, 10,
# 11. They are the reference the measurements are compared with, not measurements of this stack.
# The paper states no units for its gains (command units of its own card) nor for IAE / Er,max
# (read here as mm for position and rad for orientation).
# ---------------------------------------------------------------------------------------------
PAPER_LEVELS = {
    "one": {  # Table 3
        "US": {"kv": {"x": 0, "y": 0, "z": 0}, "ke": {"x": 0, "y": 0, "z": 0},
               "kc": {"x": 0.0004, "y": 0.0001, "z": 0.0001},
               "iae_position": 7.0059, "er_max_position": 15.0577},
        "CCS": {"kv": {"x": 0, "y": 0, "z": 0}, "ke": {"x": 1.9197, "y": 1.9286, "z": 1.8181},
                "kc": {"x": 0.0004, "y": 0.0001, "z": 0.0001},
                "iae_position": 0.1085, "er_max_position": 0.3994},
        "CCPM": {"kv": {"x": 1967, "y": 1700.2, "z": 1237.9}, "ke": {"x": 1.9197, "y": 1.9286, "z": 1.8181},
                 "kc": {"x": 0.0004, "y": 0.0001, "z": 0.0001},
                 "iae_position": 0.0972, "er_max_position": 0.3737},
    },
    "two": {  # Table 5
        "US": {"kv": {"alpha": 0, "beta": 0, "gamma": 0}, "ke": {"alpha": 0, "beta": 0, "gamma": 0},
               "kc": {"alpha": 0.5, "beta": 0.595, "gamma": 0},
               "iae_orientation": 0.0231, "er_max_orientation": 0.0444},
        "CCS": {"kv": {"alpha": 0, "beta": 0, "gamma": 0}, "ke": {"alpha": 1.9928, "beta": 1.8912, "gamma": 0},
                "kc": {"alpha": 0.5, "beta": 0.595, "gamma": 0},
                "iae_orientation": 0.0082, "er_max_orientation": 0.0193},
        "CCPM": {"kv": {"alpha": 39.583, "beta": 39.991, "gamma": 0},
                 "ke": {"alpha": 1.9928, "beta": 1.8912, "gamma": 0},
                 "kc": {"alpha": 0.5, "beta": 0.595, "gamma": 0},
                 "iae_orientation": 0.0014, "er_max_orientation": 0.006},
    },
    "three": {  # Table 7
        "US": {"kv": dict.fromkeys(AXES, 0), "ke": dict.fromkeys(AXES, 0),
               "kc": {"x": 0.000498, "y": 0.000473, "z": 0.000130, "alpha": 1.9996, "beta": 0.2905, "gamma": 0},
               "iae_position": 2.8384, "er_max_position": 6.9873,
               "iae_orientation": 0.0355, "er_max_orientation": 0.099},
        "CCS": {"kv": dict.fromkeys(AXES, 0),
                "ke": {"x": 1.9701, "y": 1.6925, "z": 1.7192, "alpha": 0.0071, "beta": 0.0194, "gamma": 0},
                "kc": {"x": 0.000498, "y": 0.000473, "z": 0.000130, "alpha": 1.9996, "beta": 0.2905, "gamma": 0},
                "iae_position": 0.0839, "er_max_position": 0.3345,
                "iae_orientation": 0.0355, "er_max_orientation": 0.093},
        "CCPM": {"kv": {"x": 954.8721, "y": 802.3184, "z": 760.4721, "alpha": 2.3056, "beta": 3.8527, "gamma": 0},
                 "ke": {"x": 1.9701, "y": 1.6925, "z": 1.7192, "alpha": 0.0071, "beta": 0.0194, "gamma": 0},
                 "kc": {"x": 0.000498, "y": 0.000473, "z": 0.000130, "alpha": 1.9996, "beta": 0.2905, "gamma": 0},
                 "iae_position": 0.0788, "er_max_position": 0.4247,
                 "iae_orientation": 0.0154, "er_max_orientation": 0.0704},
    },
}
PAPER_ALLOCATION = {
    "one": {"table": "Table 9",  # position contour error
            "fixed": {"iae_position": 0.0972, "er_max_position": 0.3737},
            "ga": {"iae_position": 0.11, "er_max_position": 0.264}},
    "three": {"table": "Tables 10 and 11",
              "fixed": {"iae_position": 0.0788, "er_max_position": 0.4247,
                        "iae_orientation": 0.0154, "er_max_orientation": 0.0704},
              "ga": {"iae_position": 0.0903, "er_max_position": 0.2343,
                     "iae_orientation": 0.0154, "er_max_orientation": 0.0704}},
}
PAPER_NOTE = ("Paper values: Chin & Chen (2007), copied as published. Its gains are in its own, "
              "unstated command units and cannot be compared with ours in absolute value (ours: card "
              "command units per mm or rad, docs/control-law.md); its IAE and Er,max units are not "
              "stated either (read as mm and rad). What should reproduce is the ordering and the "
              "direction of each effect.")


class ReportError(RuntimeError):
    """A report that cannot be made as asked (no data, bad bag)."""


# ---------------------------------------------------------------------------------------------
# Runs and their indices
# ---------------------------------------------------------------------------------------------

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
    source: str                    # "simulator" or "bag:<path>"
    gains: dict                    # kc/ke/kv lists at the run's level
    period_s: float
    reference: np.ndarray          # [N, 6] mm, rad
    tool: np.ndarray               # [N, 6] mm, rad
    platform: np.ndarray           # [N, 6] mm, rad (forward kinematics)
    eps_position: np.ndarray       # [N] |E_r| mm
    eps_orientation: np.ndarray    # [N] |E_or| rad
    mu: np.ndarray                 # [M, 2]
    increment: np.ndarray          # [M, 6] planned step the allocation saw (Eq. 8)
    mu_platform: np.ndarray        # [M, 6] platform pose the allocation saw
    diverged_at: int = -1
    timing: dict = field(default_factory=dict)   # wall times, solver times: not reproducible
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

    out = {"n_samples": run.n_samples, "duration_s": (run.n_samples - 1) * run.period_s,
           "diverged_at": int(run.diverged_at)}
    if run.diverged_at >= 0:
        out.update(iae_position_mm=math.inf, er_max_position_mm=math.inf,
                   iae_orientation_rad=math.inf, er_max_orientation_rad=math.inf)
        return out
    out["iae_position_mm"] = float(np.mean(run.eps_position))
    out["er_max_position_mm"] = float(np.max(run.eps_position))
    out["iae_orientation_rad"] = float(np.mean(run.eps_orientation))
    out["er_max_orientation_rad"] = float(np.max(run.eps_orientation))
    out["fluctuation_position_mm"], out["fluctuation_position_rel"] = _fluctuation(run.eps_position)
    out["fluctuation_orientation_rad"], out["fluctuation_orientation_rel"] = _fluctuation(run.eps_orientation)
    err = run.reference - run.tool
    out["final_position_error_mm"] = float(np.linalg.norm(err[-1, :3]))
    # Allocation: the mu history and the leg motion (Eq. 14) it produced, with f evaluated by the
    # allocation module's exact-IK objective at the states the allocation saw.
    mu = run.mu
    relevant = (np.abs(run.increment[:, 0]) > XY_STEP_THRESHOLD_MM) | (np.abs(run.increment[:, 1]) > XY_STEP_THRESHOLD_MM)
    off_one = np.any(np.abs(mu - 1.0) > 1e-9, axis=1)
    out["mu"] = {"mean": mu.mean(axis=0).tolist() if len(mu) else [1.0, 1.0],
                 "min": mu.min(axis=0).tolist() if len(mu) else [1.0, 1.0],
                 "relevant_steps": int(relevant.sum()),
                 "steps_off_one": int(off_one.sum()),
                 "fraction_off_one": float(off_one[relevant].mean()) if relevant.any() else 0.0}
    if relevant.any():
        inc, pose = run.increment[relevant], run.mu_platform[relevant]
        f_mu = np.array([allocation_objective(d, p, m) for d, p, m in zip(inc, pose, mu[relevant])])
        f_11 = np.array([allocation_objective(d, p, np.ones(2)) for d, p in zip(inc, pose)])
        out["leg_motion"] = {"sum_f_mm2": float(f_mu.sum()), "sum_f_at_one_mm2": float(f_11.sum()),
                             "ratio_to_at_one": float(f_mu.sum() / f_11.sum()) if f_11.sum() > 0 else 1.0}
        if run.spec.strategy == "ga":
            best = np.array([exact_mu(d, p) for d, p in zip(inc, pose)])
            f_best = np.array([allocation_objective(d, p, m) for d, p, m in zip(inc, pose, best)])
            out["ga_vs_exact"] = {"mean_abs_mu_difference": np.abs(mu[relevant] - best).mean(axis=0).tolist(),
                                  "sum_f_ga_over_sum_f_exact": float(f_mu.sum() / f_best.sum())
                                  if f_best.sum() > 0 else 1.0}
    return out


# ---------------------------------------------------------------------------------------------
# Gains: the offline tuning's results (never re-tuned here)
# ---------------------------------------------------------------------------------------------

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
    gains: dict                     # level -> Gains (at level)
    stats: dict                     # level -> {evaluations, wall_time_s, best_cost, gains_on_bound}


def load_tuning(trajectory: str, out_dir: Path, extra_dirs=()) -> TuningSource | None:
    from hybrid_mt_control.control_law import LEVELS, Gains

    candidates = [out_dir / "tuning" / f"tuning_{trajectory}.json"]
    candidates += [Path(d) / f"tuning_{trajectory}.json" for d in extra_dirs]
    candidates += [root / "docs" / "results" / f"tuning_{trajectory}.json" for root in repository_roots()]
    for path in candidates:
        if not path.is_file():
            continue
        document = json.loads(path.read_text())
        gains, stats = {}, {}
        for level in document.get("levels", []):
            name = level["level"]
            gains[name] = Gains.from_dict(level["gains"]).at_level(LEVELS[name])
            stats[name] = {k: level.get(k) for k in ("evaluations", "wall_time_s", "best_cost",
                                                      "gains_on_bound", "stop_reason")}
        if gains:
            # Loop-wise tuning: a level the file lacks takes the highest tuned level's gains.
            top = gains[max(gains, key=LEVEL_ORDER.index)]
            for name in LEVEL_ORDER:
                gains.setdefault(name, top.at_level(LEVELS[name]))
            return TuningSource(trajectory, str(path), gains, stats)
    try:
        import yaml
        from ament_index_python.packages import get_package_share_directory
        path = Path(get_package_share_directory("hybrid_mt_bringup")) / "config" / f"gains_{trajectory}.yaml"
        params = yaml.safe_load(path.read_text())["ccpm_controller"]["ros__parameters"]
        top = Gains(np.array(params["kc"], float), np.array(params["ke"], float), np.array(params["kv"], float))
        return TuningSource(trajectory, str(path), {n: top.at_level(LEVELS[n]) for n in LEVEL_ORDER}, {})
    except Exception:
        return None


def gains_lists(gains) -> dict:
    return {"kc": [float(v) for v in gains.kc], "ke": [float(v) for v in gains.ke],
            "kv": [float(v) for v in gains.kv]}


def write_gains_yaml(path: Path, gains, level: str, comment: str) -> Path:
    import yaml

    document = {"ccpm_controller": {"ros__parameters": {"control_level": level, **gains_lists(gains)}}}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(f"# {line}\n" for line in comment.splitlines()) + yaml.safe_dump(document, sort_keys=False))
    return path


# ---------------------------------------------------------------------------------------------
# The simulator
# ---------------------------------------------------------------------------------------------

def simulate_run(spec: RunSpec, gains, duration_s: float, seed: int) -> RunData:
    """One run of the in-process simulator (closed_loop.simulate) with the allocator the graph's
    mu_allocator uses (allocation.allocate, per step, seed and step index)."""
    from hybrid_mt_control.trajectories import paper_trajectory
    from hybrid_mt_ga.allocation import allocate
    from hybrid_mt_ga.closed_loop import MachineModel, simulate

    trajectory = paper_trajectory(spec.trajectory, duration_s=duration_s)
    machine = MachineModel()
    solve_s, evaluations = [], []

    def allocator(step_index, increment, platform_pose):
        out = np.ones((platform_pose.shape[0], 2))
        for k, pose in enumerate(np.asarray(platform_pose)):
            result = allocate(spec.strategy, increment, pose, machine.geometry, seed=seed, step_index=step_index)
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
    timing = {"wall_time_s": wall, "speed_vs_realtime": (n - 1) * trajectory.period_s / wall if wall > 0 else 0.0}
    if solve_s and spec.strategy != "fixed":
        ms = np.array(solve_s) * 1e3
        timing["allocation"] = {"requests": len(ms), "solve_time_median_ms": float(np.median(ms)),
                                "solve_time_p99_ms": float(np.percentile(ms, 99)),
                                "solve_time_max_ms": float(ms.max()),
                                "over_budget": int(np.sum(ms > ONLINE_BUDGET_MS)),
                                "evaluations_per_request": float(np.mean(evaluations)),
                                "evaluations_total": int(np.sum(evaluations)),
                                "source": "allocation.allocate timed in the simulator"}
    last = n if diverged < 0 else diverged
    return RunData(
        spec=spec, source="simulator", gains=gains_lists(gains), period_s=trajectory.period_s,
        reference=trajectory.pose[:last].copy(), tool=result.tool_pose[0, :last],
        platform=result.platform_pose[0, :last],
        eps_position=np.linalg.norm(result.position_contour_error[0, :last], axis=-1),
        eps_orientation=np.linalg.norm(result.orientation_contour_error[0, :last], axis=-1),
        mu=result.mu[0, :max(0, last - 1)], increment=trajectory.increments[:max(0, last - 1)].copy(),
        mu_platform=result.platform_pose[0, :max(0, last - 1)], diverged_at=diverged, timing=timing,
        notes=[result.reason[0]] if diverged >= 0 else [])


# ---------------------------------------------------------------------------------------------
# Bags
# ---------------------------------------------------------------------------------------------

def _normalise_type(name: str) -> str:
    parts = name.strip().split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name.strip()


def types_from_definition(root: str, text: str) -> dict:
    """rosbags type definitions from a complete ros2msg definition (root, then "MSG:" sections)."""
    from rosbags.typesys import get_types_from_msg

    delimiter = "\n" + "=" * 80 + "\n"
    sections = text.split(delimiter)
    types = dict(get_types_from_msg(sections[0], root))
    for section in sections[1:]:
        header, _, body = section.partition("\n")
        if not header.startswith("MSG: "):
            continue
        types.update(get_types_from_msg(body, _normalise_type(header[len("MSG: "):])))
    return types


def bag_typestore(connections):
    """A typestore built from the bag's own message definitions (a bag is self-describing); the
    project's installed definitions when a bag lacks them."""
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.typesys import Stores, get_typestore

    try:
        store = get_typestore(Stores.EMPTY)
        types = {}
        for c in connections:
            if c.msgdef.format == MessageDefinitionFormat.MSG and c.msgdef.data:
                types.update(types_from_definition(c.msgtype, c.msgdef.data))
        store.register(types)
        for c in connections:
            store.hash_rihs01(c.msgtype)  # every type resolvable
        return store
    except Exception:
        from hybrid_mt_bringup.recorder_node import project_typestore
        return project_typestore()


def find_bags(dirs) -> list[Path]:
    """Bag directories (holding metadata.yaml) under ``dirs``."""
    found = []
    for d in dirs:
        d = Path(d)
        if (d / "metadata.yaml").is_file():
            found.append(d)
        elif d.is_dir():
            found += sorted(p.parent for p in d.rglob("metadata.yaml"))
    return list(dict.fromkeys(found))


def _vec(v) -> list[float]:
    return [v.x, v.y, v.z, v.alpha, v.beta, v.gamma]


def read_bag(path: Path) -> RunData:
    """The run recorded in bag ``path`` (deduplicated by step: the lockstep graph re-sends)."""
    from rosbags.rosbag2 import Reader

    from hybrid_mt_control.control_law import LEVELS, LEVEL_NAMES, Gains

    wanted = {"/hmt/controller_state", "/hmt/motion_command", "/hmt/axis_command", "/hmt/reference",
              "/diagnostics"}
    states, motion, axis = {}, {}, {}
    trajectory_name, diag = None, {}
    with Reader(path) as reader:
        custom = _bag_custom(path)
        connections = [c for c in reader.connections if c.topic in wanted]
        store = bag_typestore(reader.connections)
        for conn, _stamp, raw in reader.messages(connections=connections):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == "/hmt/controller_state":
                states.setdefault(int(msg.step_index), msg)
            elif conn.topic == "/hmt/motion_command":
                motion.setdefault(int(msg.step_index), msg)
            elif conn.topic == "/hmt/axis_command":
                axis.setdefault(int(msg.step_index), msg)
            elif conn.topic == "/hmt/reference":
                trajectory_name = trajectory_name or msg.trajectory
            else:
                for status in msg.status:
                    if status.hardware_id == "mu_allocator":
                        diag = {kv.key: kv.value for kv in status.values}
    if not states:
        raise ReportError(f"{path}: no /hmt/controller_state messages")
    steps = sorted(states)
    n = len(steps)
    if steps != list(range(n)):
        raise ReportError(f"{path}: controller states are not contiguous from step 0 (got {steps[0]}..{steps[-1]}, {n})")
    if states[steps[-1]].mode != 3:  # ControllerState.MODE_FINISHED
        raise ReportError(f"{path}: the run did not finish (last mode {states[steps[-1]].mode}, "
                          f"hold reason {states[steps[-1]].hold_reason!r})")
    commanded = [s for s in range(n - 1) if s in motion and s in axis]
    if len(commanded) != n - 1:
        raise ReportError(f"{path}: motion/axis commands missing for {n - 1 - len(commanded)} steps")
    trajectory = custom.get("hmt.trajectory") or trajectory_name or "?"
    ran = LEVEL_NAMES.get(int(motion[0].control_level), "?")  # the level the controller applied
    level = custom.get("hmt.control_level") or ran
    if level != ran:
        raise ReportError(f"{path}: recorded as level {level} but the controller ran {ran} "
                          "(its gains file's control_level won over the launch argument)")
    mu = np.array([[axis[s].mu_x, axis[s].mu_y] for s in commanded])
    strategy = custom.get("hmt.allocation_strategy") or ("fixed" if np.all(mu == 1.0) else "unknown")
    if "hmt.gains" in custom:
        stored = json.loads(custom["hmt.gains"])
        gains = Gains(np.array(stored["kc"], float), np.array(stored["ke"], float), np.array(stored["kv"], float))
        gains = gains.at_level(LEVELS[level]) if level in LEVELS else gains
        gains = gains_lists(gains)
    else:
        gains = {}
    stamps = [states[s].header.stamp.sec * 1_000_000_000 + states[s].header.stamp.nanosec for s in steps[:2]]
    period_s = (stamps[1] - stamps[0]) * 1e-9 if n > 1 else 0.02
    period_s = round(period_s, 9)
    timing = {}
    counts = path / "counts.json"
    if counts.is_file():
        try:
            timing["wall_time_s"] = float(json.loads(counts.read_text())["wall_duration_s"])
            timing["wall_time_note"] = "recorder lifetime (graph start-up included)"
        except (ValueError, KeyError):
            pass
    if diag:
        timing["allocation"] = {k: diag[k] for k in ("requests_served", "solve_time_median_ms", "solve_time_max_ms")
                                if k in diag}
        timing["allocation"]["source"] = "mu_allocator /diagnostics (last message in the bag)"
    final = states[steps[-1]]
    run = RunData(
        spec=RunSpec(trajectory, level, strategy), source=f"bag:{path}", gains=gains, period_s=period_s,
        reference=np.array([_vec(states[s].reference_pose) for s in steps]),
        tool=np.array([_vec(states[s].actual_pose) for s in steps]),
        platform=np.array([_vec(states[s].platform_pose) for s in steps]),
        eps_position=np.array([states[s].position_contour_error_mm for s in steps]),
        eps_orientation=np.array([states[s].orientation_contour_error_rad for s in steps]),
        mu=mu, increment=np.array([_vec(motion[s].reference_increment) for s in commanded]).reshape(-1, 6),
        mu_platform=np.array([_vec(motion[s].platform_pose) for s in commanded]).reshape(-1, 6),
        timing=timing)
    # The controller's own running indices must agree with the series (a consistency check).
    if abs(final.iae_position_mm - float(np.mean(run.eps_position))) > 1e-9:
        run.notes.append(f"controller's running IAE {final.iae_position_mm} differs from the series mean")
    return run


# ---------------------------------------------------------------------------------------------
# Recording graph runs for the report
# ---------------------------------------------------------------------------------------------

def _bag_complete(path: Path) -> bool:
    return (path / "metadata.yaml").is_file()


def _bag_custom(path: Path) -> dict:
    import yaml
    try:
        info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        return dict(info.get("custom_data") or {})
    except (OSError, KeyError, TypeError, ValueError):
        return {}


def wait_for_subscribers(topics, timeout_s: float = 30.0, dead=None) -> bool:
    """Spin a probe node until every topic in ``topics`` has a subscriber in the graph (the
    recorder is up and announced), or the timeout; ``dead()`` -> dict stops early."""
    import rclpy
    from rclpy.node import Node

    own = not rclpy.ok()
    if own:
        rclpy.init(args=[])
    node = Node("hmt_report_probe")
    try:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(node.count_subscribers(t) > 0 for t in topics):
                return True
            if dead is not None and dead():
                return False
            rclpy.spin_once(node, timeout_sec=0.05)
        return False
    finally:
        node.destroy_node()
        if own:
            rclpy.try_shutdown()


def run_recorded_graph(nodes, env: dict, log_dir: Path, timeout_s: float):
    """Start the recorder of ``nodes`` alone, wait until it has subscribed, then the rest of the
    graph; wait until the controller finishes; stop the graph, then the recorder (so it drains the
    last messages). Returns (monitor record, exit codes). Starting the recorder first and waiting
    makes the bag complete even on a loaded machine, where discovery can take longer than the 100
    samples the streams keep for a late joiner."""
    from hybrid_mt_bringup.monitor import wait_until_finished
    from hybrid_mt_bringup.recorder_node import DEFAULT_TOPICS
    from hybrid_mt_bringup.runner import Graph

    recorder = [n for n in nodes if n.name == "recorder"]
    others = [n for n in nodes if n.name != "recorder"]
    rec_graph = Graph(recorder, env=env, log_dir=log_dir).start()
    graph = None
    codes = {}
    try:
        if recorder and not wait_for_subscribers(DEFAULT_TOPICS, 30.0, rec_graph.dead):
            raise ReportError(f"the recorder did not come up: {rec_graph.dead() or 'no subscriptions after 30 s'} "
                              f"(log in {log_dir})")
        graph = Graph(others, env=env, log_dir=log_dir)
        # The monitor subscribes first, then starts the graph (monitor.py's start hook).
        record = wait_until_finished(graph, timeout_s, start=graph.start)
    finally:
        if graph is not None:
            codes.update(graph.stop())
        codes.update(rec_graph.stop())
    return record, codes


def record_graph_runs(specs, bags_dir: Path, tuning: dict, duration_s: float = DEFAULT_DURATION_S,
                      seed: int = 1, timeout_s: float = 300.0, env: dict | None = None,
                      force: bool = False, log=print) -> list[Path]:
    """Run the lockstep graph (launch file, record:=true) once per run spec and keep its bag in
    ``bags_dir/<trajectory>_<level>_<strategy>[_<duration>s]``. An existing complete bag that ran
    with the same gains is kept (unless ``force``). ``tuning``: trajectory -> TuningSource.

    The monitor of this process joins the same ROS domain as the graph: ROS_DOMAIN_ID of ``env``
    (default: this process's environment; if unset there, a domain derived from the process id,
    so the graph does not mix with another graph on the default domain 0).
    """
    from hybrid_mt_bringup.runner import default_launch_file, parse_launch

    env = dict(os.environ if env is None else env)
    env.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    saved = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = env["ROS_AUTOMATIC_DISCOVERY_RANGE"]
    bags_dir = Path(bags_dir)
    suffix = "" if abs(duration_s - DEFAULT_DURATION_S) < 1e-12 else f"_{duration_s:g}s"
    written = []
    try:
        for spec in specs:
            source = tuning.get(spec.trajectory)
            if source is None:
                raise ReportError(f"no tuned gains for trajectory {spec.trajectory}")
            # One file per level, with the level inside: the runner passes a -p control_level after
            # two --params-file, and this rcl lets the second file's value win over the -p.
            gains = source.gains[spec.level]
            gains_file = write_gains_yaml(
                bags_dir / "gains" / f"gains_{spec.trajectory}_{spec.level}.yaml", gains, spec.level,
                f"{spec.level} gains of trajectory {spec.trajectory} for the report's graph runs, from "
                f"{source.path}.")
            expected = {"control_level": spec.level, **gains_lists(gains)}
            bag = bags_dir / (spec.bag_name + suffix)
            if bag.exists():
                stored = _bag_custom(bag).get("hmt.gains")
                same = stored is not None and json.loads(stored) == expected
                if _bag_complete(bag) and same and not force:
                    log(f"report: keeping {bag} (same gains; --force-record to record again)")
                    written.append(bag)
                    continue
                import shutil
                log(f"report: replacing {bag} ({'incomplete' if not _bag_complete(bag) else 'other gains' if not same else 'forced'})")
                shutil.rmtree(bag)
            _, nodes = parse_launch(default_launch_file(), {
                "trajectory": spec.trajectory, "control_level": spec.level,
                "allocation_strategy": spec.strategy, "clock_mode": "lockstep",
                "gains_file": str(gains_file.resolve()), "allocation_seed": str(seed),
                "record": "true", "bag_path": str(bag.resolve())})
            for node in nodes:
                if node.name == "trajectory_generator" and suffix:
                    node.params.append(("duration_s", f"{float(duration_s)!r}"))
                if node.name == "recorder":
                    node.params.append(("metadata.duration_s", f"{float(duration_s)!r}"))
                    node.params.append(("metadata.tuning_source", source.path))
            log(f"report: recording the graph: trajectory {spec.trajectory}, {spec.level}, "
                f"{STRATEGY_SHORT[spec.strategy]} -> {bag}", )
            for attempt in (1, 2):
                started = time.monotonic()
                record, codes = run_recorded_graph(nodes, env, bags_dir / "logs" / (spec.bag_name + suffix),
                                                   timeout_s)
                if not record.finished:
                    raise ReportError(f"graph run {spec.key} did not finish: {record.summary()} "
                                      f"(logs in {bags_dir / 'logs'})")
                if codes.get("recorder") != 0 or not _bag_complete(bag):
                    raise ReportError(f"recorder of {spec.key} exited with {codes.get('recorder')}; "
                                      f"bag {bag} incomplete")
                try:
                    read_bag(bag)  # every step recorded?
                    break
                except ReportError as exc:
                    if attempt == 2:
                        raise
                    import shutil
                    log(f"report:   bag incomplete ({exc}); recording once more")
                    shutil.rmtree(bag)
            log(f"report:   {record.summary()} ({time.monotonic() - started:.1f} s)")
            written.append(bag)
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    return written


# ---------------------------------------------------------------------------------------------
# Claims
# ---------------------------------------------------------------------------------------------

HOLDS, FAILS, PARTLY, NOT_EVALUATED = "holds", "does not hold", "partly", "not evaluated"


def _pct(new: float, old: float) -> str:
    if not (math.isfinite(new) and math.isfinite(old)) or old == 0:
        return "n/a"
    return f"{100.0 * (new - old) / old:+.0f}%"


def _combine(verdicts: list[str]) -> str:
    verdicts = [v for v in verdicts if v != NOT_EVALUATED]
    if not verdicts:
        return NOT_EVALUATED
    if all(v == HOLDS for v in verdicts):
        return HOLDS
    if all(v == FAILS for v in verdicts):
        return FAILS
    return PARTLY


QUANTITY = {"position": ("iae_position_mm", "er_max_position_mm", "mm", 4),
            "orientation": ("iae_orientation_rad", "er_max_orientation_rad", "rad", 5)}


def _fmt(value: float, digits: int) -> str:
    if value is None:
        return "—"
    if not math.isfinite(value):
        return "diverged"
    return f"{value:.{digits}f}"


def check_claims(metrics: dict[str, dict], trajectories) -> list[dict]:
    """The paper's qualitative claims, one by one, with the measured numbers and a verdict."""
    claims = []

    def get(traj, level, strategy="fixed"):
        return metrics.get(RunSpec(traj, level, strategy).key)

    def add(cid, claim, ref, criterion, parts, note=""):
        verdict = _combine([p[1] for p in parts]) if parts else NOT_EVALUATED
        claims.append({"id": cid, "claim": claim, "paper": ref, "criterion": criterion,
                       "measured": "; ".join(p[0] for p in parts) if parts else "runs missing",
                       "verdict": verdict, "note": note})

    # 1. Ordering of the three levels.
    parts = []
    for traj in trajectories:
        runs = [get(traj, lv) for lv in LEVEL_ORDER]
        if None in runs:
            continue
        for q in MOVES[traj]:
            key, _, unit, d = QUANTITY[q]
            v = [r[key] for r in runs]
            ok = v[0] > v[1] > v[2]
            parts.append((f"{traj} {q}: {_fmt(v[0], d)} > {_fmt(v[1], d)} > {_fmt(v[2], d)} {unit}: "
                          f"{'yes' if ok else 'no'}", HOLDS if ok else FAILS))
    add("C1", "IAE(US) > IAE(CCS) > IAE(CCPM) on every trajectory",
        "Tables 3, 5, 7; Figs. 12, 14, 16, 17", "strict order of the IAE of what the trajectory moves",
        parts, "The paper's own Table 7 has US = CCS = 0.0355 for the orientation IAE of trajectory three.")

    # 2. US has the greatest errors.
    parts = []
    for traj in trajectories:
        runs = {lv: get(traj, lv) for lv in LEVEL_ORDER}
        if None in runs.values():
            continue
        for q in MOVES[traj]:
            key_iae, key_max, unit, d = QUANTITY[q]
            ok_iae = runs["US"][key_iae] > max(runs["CCS"][key_iae], runs["CCPM"][key_iae])
            ok_max = runs["US"][key_max] > max(runs["CCS"][key_max], runs["CCPM"][key_max])
            parts.append((f"{traj} {q}: Er,max US {_fmt(runs['US'][key_max], d)} vs CCS "
                          f"{_fmt(runs['CCS'][key_max], d)}, CCPM {_fmt(runs['CCPM'][key_max], d)} {unit}",
                          HOLDS if ok_iae and ok_max else (PARTLY if ok_iae or ok_max else FAILS)))
    add("C2", "US (no cross-coupling) produces the greatest contour errors", "Secs. 4.4.1-4.4.3",
        "US has the largest IAE and the largest Er,max of the three levels", parts)

    # 3. Trajectory one: CCS and CCPM comparable, CCPM slightly better.
    parts = []
    ccs, ccpm = get("one", "CCS"), get("one", "CCPM")
    if ccs and ccpm and "one" in trajectories:
        for key, name in (("iae_position_mm", "IAE"), ("er_max_position_mm", "Er,max")):
            parts.append((f"{name} {_fmt(ccs[key], 4)} -> {_fmt(ccpm[key], 4)} mm ({_pct(ccpm[key], ccs[key])}; "
                          f"paper {_pct(PAPER_LEVELS['one']['CCPM'][key[:-3]], PAPER_LEVELS['one']['CCS'][key[:-3]])})",
                          HOLDS if ccpm[key] < ccs[key] else FAILS))
    add("C3", "Trajectory one: CCPM slightly better than CCS", "Sec. 4.4.1, Table 3, Fig. 12",
        "CCPM has lower position IAE and Er,max than CCS", parts)

    # 4. Trajectory two: CCPM best.
    parts = []
    runs = {lv: get("two", lv) for lv in LEVEL_ORDER}
    if "two" in trajectories and None not in runs.values():
        for key, name in (("iae_orientation_rad", "IAE"), ("er_max_orientation_rad", "Er,max")):
            best = min(LEVEL_ORDER, key=lambda lv: runs[lv][key])
            parts.append((f"orientation {name}: " + ", ".join(f"{lv} {_fmt(runs[lv][key], 5)}" for lv in LEVEL_ORDER)
                          + " rad", HOLDS if best == "CCPM" else FAILS))
    add("C4", "Trajectory two: CCPM gives the best contour precision", "Sec. 4.4.2, Table 5, Fig. 14",
        "CCPM has the lowest orientation IAE and Er,max", parts)

    # 5. Trajectory three: CCPM slightly lower IAE for both position and orientation than CCS.
    parts = []
    ccs, ccpm = get("three", "CCS"), get("three", "CCPM")
    if ccs and ccpm and "three" in trajectories:
        for q in ("position", "orientation"):
            key, _, unit, d = QUANTITY[q]
            parts.append((f"{q} IAE {_fmt(ccs[key], d)} -> {_fmt(ccpm[key], d)} {unit} ({_pct(ccpm[key], ccs[key])}; "
                          f"paper {_pct(PAPER_LEVELS['three']['CCPM'][key.rsplit('_', 1)[0]], PAPER_LEVELS['three']['CCS'][key.rsplit('_', 1)[0]])})",
                          HOLDS if ccpm[key] < ccs[key] else FAILS))
    add("C5", "Trajectory three: CCPM has slightly lower IAE than CCS, for position and orientation",
        "Sec. 4.4.3, Table 7", "CCPM IAE < CCS IAE for both", parts)

    # 6. Trajectory three: Er,max lower with CCPM only for the orientation.
    parts = []
    if ccs and ccpm and "three" in trajectories:
        ko = "er_max_orientation_rad"
        parts.append((f"orientation Er,max {_fmt(ccs[ko], 5)} -> {_fmt(ccpm[ko], 5)} rad ({_pct(ccpm[ko], ccs[ko])}; paper -8%)",
                      HOLDS if ccpm[ko] < ccs[ko] else FAILS))
        kp = "er_max_position_mm"
        parts.append((f"position Er,max {_fmt(ccs[kp], 4)} -> {_fmt(ccpm[kp], 4)} mm ({_pct(ccpm[kp], ccs[kp])}; "
                      f"paper +27%, i.e. not lower)", HOLDS if ccpm[kp] >= ccs[kp] else FAILS))
    add("C6", "Trajectory three: CCPM has a (slightly) lower Er,max than CCS for the orientation only",
        "Sec. 4.4.3, Table 7", "orientation Er,max lower with CCPM; position Er,max not lower (as in the paper)",
        parts, "Here CCPM lowers the position Er,max as well, where the paper's CCPM raised it.")

    # 7-9. Allocation (Tables 9, 10, 11).
    lower_max, raise_iae, ori_effect, fluct = [], [], [], []
    for traj in ("one", "three"):
        if traj not in trajectories:
            continue
        base = get(traj, "CCPM", "fixed")
        for strategy in ("ga", "exact"):
            run = get(traj, "CCPM", strategy)
            if not (base and run):
                continue
            tag = f"{traj} {strategy}"
            k = "er_max_position_mm"
            lower_max.append((f"{tag}: Er,max {_fmt(base[k], 4)} -> {_fmt(run[k], 4)} mm ({_pct(run[k], base[k])})",
                              HOLDS if run[k] < base[k] else FAILS))
            k = "iae_position_mm"
            rel = (run[k] - base[k]) / base[k] if base[k] > 0 and math.isfinite(run[k]) else math.inf
            raise_iae.append((f"{tag}: IAE {_fmt(base[k], 4)} -> {_fmt(run[k], 4)} mm ({_pct(run[k], base[k])})",
                              HOLDS if 0 < rel <= 0.3 else (PARTLY if rel > 0.3 else FAILS)))
            if traj == "three":
                for k, name in (("iae_orientation_rad", "IAE"), ("er_max_orientation_rad", "Er,max")):
                    rel = abs(run[k] - base[k]) / base[k] if base[k] > 0 else 0.0
                    ori_effect.append((f"{tag}: orientation {name} {_fmt(base[k], 5)} -> {_fmt(run[k], 5)} rad "
                                       f"({_pct(run[k], base[k])})", HOLDS if rel < 0.01 else FAILS))
            if "fluctuation_position_mm" in run and "fluctuation_position_mm" in base:
                k = "fluctuation_position_mm"
                fluct.append((f"{tag}: mean |change| of |E_r| per sample {base[k] * 1e3:.2f} -> {run[k] * 1e3:.2f} um",
                              HOLDS if run[k] < base[k] else FAILS))
    note_alloc = ("The gains were tuned with mu = (1, 1) (the base takes all x-y motion). The leg-motion-minimising "
                  "allocation moves x-y motion to the platform, up to mu = 0 on some steps, so the x-y loops run "
                  "through the legs' plants with gains tuned for the base's; see 'Why allocation raises Er,max here'.")
    add("C7", "Motion allocation lowers the maximum contour error Er,max", "Tables 9, 10; Sec. 4.5; conclusion 4",
        "Er,max with allocation < without (GA: the paper's method; exact: its optimum)", lower_max, note_alloc)
    add("C8", "Motion allocation slightly raises the IAE (about +13% / +15%)", "Tables 9, 10; Sec. 4.5.3",
        "IAE higher with allocation by at most 30% (more: partly; lower: does not hold)", raise_iae)
    add("C9", "Motion allocation in x, y has no effect on the orientation", "Table 11; Fig. 23",
        "orientation IAE and Er,max change by less than 1%", ori_effect,
        "Allocation changes the platform's pose history (it moves in x-y), which couples into the orientation "
        "loops through the leg Jacobian, so the orientation indices move a little.")
    add("C10", "Allocation gives smaller error fluctuation (smoother tracking)", "Figs. 18, 22; conclusion 4",
        "mean |change| of the position contour error per sample lower with allocation", fluct)

    # 11. mu does not coincide with (1, 1).
    parts = []
    for traj in ("one", "three"):
        if traj not in trajectories:
            continue
        for strategy in ("ga", "exact"):
            run = get(traj, "CCPM", strategy)
            if not run or "mu" not in run:
                continue
            m = run["mu"]
            frac = m["fraction_off_one"]
            parts.append((f"{traj} {strategy}: mu != (1, 1) on {100 * frac:.0f}% of {m['relevant_steps']} steps, "
                          f"mean ({m['mean'][0]:.3f}, {m['mean'][1]:.3f})", HOLDS if frac > 0.5 else FAILS))
    add("C11", "The optimum allocation does not coincide with mu = (1, 1)", "Figs. 19, 24; conclusion 3",
        "mu differs from (1, 1) on more than half of the steps with an x-y part", parts,
        "Trajectory one is a pure translation of a centred platform: by symmetry the exact optimum is mu = (1, 1) "
        "on every step (docs/allocation.md); the GA's departures from it there are search noise in an objective "
        "that is nearly flat in mu (C12: its leg motion equals the optimum's to 0.1%), yet they change the "
        "contour error (C7).")

    # 12. GA vs the exact optimum (asked by the system notes, not a claim of the paper).
    parts = []
    for traj in ("one", "three"):
        run = get(traj, "CCPM", "ga")
        if traj in trajectories and run and "ga_vs_exact" in run:
            g = run["ga_vs_exact"]
            ratio = g["sum_f_ga_over_sum_f_exact"]
            parts.append((f"{traj}: mean |mu_GA - mu_exact| ({g['mean_abs_mu_difference'][0]:.3f}, "
                          f"{g['mean_abs_mu_difference'][1]:.3f}), sum f(GA) / sum f(exact) = {ratio:.4f}",
                          HOLDS if ratio <= 1.01 else FAILS))
    add("C12", "(check) The online GA finds the optimum allocation", "Sec. 3.3, Table 8; system notes",
        "GA's summed leg motion within 1% of the exact optimum's at the same states", parts,
        "Not a claim the paper quantifies: it shows no optimum to compare with.")

    # 13. Trajectory two: allocation irrelevant.
    parts = []
    base = get("two", "CCPM", "fixed")
    if "two" in trajectories and base:
        for strategy in ("ga", "exact"):
            run = get("two", "CCPM", strategy)
            if not run:
                continue
            same = all(abs(run[k] - base[k]) <= 1e-12 for k in ("iae_position_mm", "er_max_position_mm",
                                                                  "iae_orientation_rad", "er_max_orientation_rad"))
            parts.append((f"{strategy}: mu = (1, 1) on all {run['n_samples'] - 1} steps: "
                          f"{'yes' if run['mu']['steps_off_one'] == 0 else 'no'}, indices equal to without: "
                          f"{'yes' if same else 'no'}", HOLDS if same and run['mu']['steps_off_one'] == 0 else FAILS))
    add("C13", "Trajectory two (no x-y motion): the allocation is irrelevant", "Sec. 4.5.2",
        "mu stays (1, 1) and the indices equal those without allocation", parts)

    # 14. Online GA within the 20 ms period.
    parts = []
    for traj in trajectories:
        run = metrics.get(RunSpec(traj, "CCPM", "ga").key)
        alloc = (run or {}).get("timing", {}).get("allocation")
        if not alloc or "solve_time_max_ms" not in alloc:
            continue
        worst = float(alloc["solve_time_max_ms"])
        p99 = float(alloc.get("solve_time_p99_ms", worst))
        over = alloc.get("over_budget")
        parts.append((f"{traj}: median {float(alloc['solve_time_median_ms']):.2f} ms, "
                      + (f"p99 {p99:.2f} ms, " if "solve_time_p99_ms" in alloc else "")
                      + f"max {worst:.2f} ms" + (f", {over} of {alloc['requests']} over 20 ms" if over is not None else "")
                      + f" ({alloc.get('source', '')})",
                      HOLDS if worst < ONLINE_BUDGET_MS else (PARTLY if p99 < ONLINE_BUDGET_MS else FAILS)))
    add("C14", "The online GA allocation fits the 20 ms control period", "conclusion 2; Table 8",
        "every request < 20 ms: holds; 99% of them: partly (wall times depend on the machine and its load)",
        parts, "Single slow requests are the host's scheduling (other processes, garbage collection), not the "
        "GA's work, which is fixed (population 20, 10 generations).")

    # 15. Error dynamics: CCS errors fluctuate more than US (relative).
    parts = []
    for traj in trajectories:
        us, ccs_ = get(traj, "US"), get(traj, "CCS")
        if not (us and ccs_):
            continue
        for q in MOVES[traj]:
            k = f"fluctuation_{q}_rel"
            if k in us and k in ccs_:
                parts.append((f"{traj} {q}: relative fluctuation US {us[k]:.3f}, CCS {ccs_[k]:.3f}",
                              HOLDS if ccs_[k] > us[k] else FAILS))
    add("C15", "Cross-coupling (CCS) lowers the errors but they fluctuate more than with US",
        "Secs. 4.4.1-4.4.3; Figs. 12, 14, 16", "mean |change| per sample relative to the mean error: CCS > US",
        parts, "The paper's Fig. 17 (trajectory three, orientation) reports the reverse: US most dynamic.")
    return claims


# ---------------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------------

LEVEL_COLOR = {"US": "tab:red", "CCS": "tab:blue", "CCPM": "tab:green"}
STRATEGY_COLOR = {"fixed": "tab:green", "ga": "tab:orange", "exact": "tab:purple"}


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _significant(run: RunData, quantity: str, threshold: float = NEGLIGIBLE) -> bool:
    series = run.eps_position if quantity == "position" else run.eps_orientation
    return bool(series.size and np.max(series) > threshold)


def _quantities(traj: str, runs: list) -> list[str]:
    """What a figure shows: what the trajectory moves, plus a quantity it holds still whose error is
    not round-off in every run (trajectory two's position stands still but has a real error)."""
    return [q for q in ("position", "orientation")
            if q in MOVES[traj] or (runs and all(_significant(r, q, 1e-6) for r in runs))]


def _unit(quantity: str) -> str:
    return "mm" if quantity == "position" else "mrad"


def figure_levels(traj: str, runs: dict, path: Path) -> Path | None:
    plt = _plt()
    level_runs = [runs.get(RunSpec(traj, lv, "fixed").key) for lv in LEVEL_ORDER]
    level_runs = [r for r in level_runs if r is not None]
    if not level_runs:
        return None
    quantities = _quantities(traj, level_runs)
    fig, axes = plt.subplots(len(quantities), 1, figsize=(9, 3.4 * len(quantities)), squeeze=False)
    figs = {"one": {"position": "Fig. 12"}, "two": {"orientation": "Fig. 14"},
            "three": {"position": "Fig. 16", "orientation": "Fig. 17"}}
    for ax, q in zip(axes[:, 0], quantities):
        for run in level_runs:
            series = run.eps_position if q == "position" else run.eps_orientation * 1e3
            ax.plot(run.time_s, series, color=LEVEL_COLOR[run.spec.level], lw=1.0,
                    label=f"{run.spec.level} (IAE {np.mean(series):.4g} {_unit(q)}, "
                          f"Er,max {np.max(series):.4g} {_unit(q)})")
        ref = figs[traj].get(q, "not in the paper: this trajectory holds it still")
        ax.set_title(f"Trajectory {traj}: {q} contour error by control level ({ref})")
        ax.set_xlabel("time t (s)")
        ax.set_ylabel("|E_r| (mm)" if q == "position" else "|E_or| (mrad)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_allocation_errors(traj: str, runs: dict, path: Path) -> Path | None:
    plt = _plt()
    alloc = [runs.get(RunSpec(traj, "CCPM", s).key) for s in STRATEGY_ORDER]
    alloc = [r for r in alloc if r is not None]
    if len(alloc) < 2:
        return None
    quantities = _quantities(traj, alloc)
    fig, axes = plt.subplots(len(quantities), len(alloc), figsize=(4.2 * len(alloc), 3.2 * len(quantities)),
                             squeeze=False, sharey="row")
    refs = {"one": "Fig. 18", "two": "no x-y motion: allocation irrelevant", "three": "Figs. 22, 23"}
    for i, q in enumerate(quantities):
        for j, run in enumerate(alloc):
            ax = axes[i, j]
            series = run.eps_position if q == "position" else run.eps_orientation * 1e3
            ax.plot(run.time_s, series, color=STRATEGY_COLOR[run.spec.strategy], lw=0.9,
                    label=f"IAE {np.mean(series):.4g} {_unit(q)}, Er,max {np.max(series):.4g} {_unit(q)}")
            ax.set_title(f"{STRATEGY_SHORT[run.spec.strategy]}", fontsize=9)
            ax.set_xlabel("time t (s)")
            if j == 0:
                ax.set_ylabel(("position |E_r| (mm)" if q == "position" else "orientation |E_or| (mrad)"))
            ax.grid(True, alpha=0.3)
            ax.legend(loc="upper left", fontsize=8)
    fig.suptitle(f"Trajectory {traj}, CCPM: contour errors without and with motion allocation ({refs[traj]})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_mu(traj: str, runs: dict, path: Path) -> Path | None:
    plt = _plt()
    alloc = [runs.get(RunSpec(traj, "CCPM", s).key) for s in ("ga", "exact")]
    alloc = [r for r in alloc if r is not None]
    if not alloc:
        return None
    fig, axes = plt.subplots(2, 1, figsize=(11.5, 6), sharex=True)
    refs = {"one": "Fig. 19", "two": "no x-y motion", "three": "Fig. 24"}
    for k, (ax, name) in enumerate(zip(axes, ("mu_x", "mu_y"))):
        for run in alloc:
            t = run.time_s[:len(run.mu)]
            style = dict(marker=".", ms=2.5, lw=0.0) if run.spec.strategy == "ga" else dict(lw=1.2)
            ax.plot(t, run.mu[:, k], color=STRATEGY_COLOR[run.spec.strategy],
                    label=f"{STRATEGY_SHORT[run.spec.strategy]} (mean {run.mu[:, k].mean():.3f})", **style)
        ax.axhline(1.0, color="0.4", ls="--", lw=0.8, label="without allocation (mu = 1)")
        ax.set_ylim(-0.05, 1.1)
        ax.set_ylabel(f"{name} (base share of the {name[-1]} step, 1)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8)
    axes[0].set_title(f"Trajectory {traj}: on-line motion allocation mu_x(t), mu_y(t) ({refs[traj]})")
    axes[1].set_xlabel("time t (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_spatial(traj: str, runs: dict, path: Path) -> Path | None:
    plt = _plt()
    alloc = [runs.get(RunSpec(traj, "CCPM", s).key) for s in STRATEGY_ORDER]
    alloc = [r for r in alloc if r is not None]
    if not alloc:
        return None
    fig = plt.figure(figsize=(5.0 * len(alloc), 5.6))
    refs = {"one": "Figs. 20, 21", "three": "Fig. 25"}
    for j, run in enumerate(alloc):
        ax = fig.add_subplot(1, len(alloc), j + 1, projection="3d")
        ax.plot(*run.reference[:, :3].T, color="k", ls="--", lw=1.0, label="reference P_f")
        ax.plot(*run.tool[:, :3].T, color=STRATEGY_COLOR[run.spec.strategy], lw=1.0, label="actual tool P_a")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_zlabel("z (mm)")
        ax.set_title(f"{STRATEGY_SHORT[run.spec.strategy]}\nEr,max {np.max(run.eps_position):.3f} mm", fontsize=9)
        ax.legend(loc="upper left", fontsize=8)
    fig.suptitle(f"Trajectory {traj}, CCPM: spatial trajectory, reference vs actual ({refs.get(traj, '')})")
    fig.tight_layout(rect=(0, 0, 1, 0.92))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_orientation(traj: str, runs: dict, path: Path) -> Path | None:
    plt = _plt()
    alloc = [runs.get(RunSpec(traj, "CCPM", s).key) for s in STRATEGY_ORDER]
    alloc = [r for r in alloc if r is not None and _significant(r, "orientation")]
    if not alloc:
        return None
    fig, axes = plt.subplots(1, len(alloc), figsize=(4.6 * len(alloc), 4.4), squeeze=False, sharey=True)
    deg = 180.0 / np.pi
    for ax, run in zip(axes[0], alloc):
        ax.plot(run.reference[:, 3] * deg, run.reference[:, 4] * deg, color="k", ls="--", lw=1.0, label="reference")
        ax.plot(run.tool[:, 3] * deg, run.tool[:, 4] * deg, color=STRATEGY_COLOR[run.spec.strategy], lw=1.0,
                label="actual")
        ax.set_xlabel("alpha (deg)")
        ax.set_ylabel("beta (deg)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{STRATEGY_SHORT[run.spec.strategy]}\nEr,max {np.max(run.eps_orientation) * 1e3:.3f} mrad",
                     fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
    fig.suptitle(f"Trajectory {traj}, CCPM: orientation trajectory without and with allocation (cf. Fig. 26)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def make_figures(runs: dict, trajectories, fig_dir: Path) -> list[str]:
    fig_dir.mkdir(parents=True, exist_ok=True)
    made = []
    for traj in trajectories:
        for make, name in ((figure_levels, "levels"), (figure_allocation_errors, "allocation_errors"),
                           (figure_mu, "mu"), (figure_spatial, "spatial"), (figure_orientation, "orientation")):
            if name == "spatial" and traj == "two":
                continue  # the tool stands still in x-y-z
            if name == "mu" and traj == "two":
                continue  # mu is (1, 1) throughout (claim C13)
            if name == "orientation" and traj != "three":
                continue  # Fig. 26: the trajectory that moves both and where allocation is relevant
            path = make(traj, runs, fig_dir / f"{name}_{traj}.png")
            if path is not None:
                made.append(str(path))
    return made


# ---------------------------------------------------------------------------------------------
# Markdown
# ---------------------------------------------------------------------------------------------

def _g(value) -> str:
    if value is None:
        return "—"
    return "0" if value == 0 else f"{value:.4g}"


def levels_table(traj: str, tables: dict) -> list[str]:
    lines = [f"### Trajectory {traj} (form of {TABLE_OF[traj]})", "",
             "Gains: ours (card command units per mm or rad) | paper's (unstated units: not comparable in "
             "absolute value). Indices: ours | paper's.", "",
             "| level | axis | Kv | Ke | Kc | paper Kv | paper Ke | paper Kc | IAE pos (mm) | paper | "
             "Er,max pos (mm) | paper | IAE ori (rad) | paper | Er,max ori (rad) | paper |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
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
                for key, pkey, d in (("iae_position_mm", "iae_position", 4), ("er_max_position_mm", "er_max_position", 4),
                                     ("iae_orientation_rad", "iae_orientation", 5),
                                     ("er_max_orientation_rad", "er_max_orientation", 5)):
                    idx += [_fmt(row.get(key), d), _g(paper.get(pkey))]
                lines.append(f"| {level} | {axis} | " + " | ".join(ours + theirs + idx) + " |")
            else:
                lines.append(f"|  | {axis} | " + " | ".join(ours + theirs) + " | | | | | | | | |")
    lines.append("")
    stats = [f"{lv}: {tables[lv]['tuning']['evaluations']} evaluations, {tables[lv]['tuning']['wall_time_s']:.1f} s"
             for lv in LEVEL_ORDER if lv in tables and (tables[lv].get("tuning") or {}).get("evaluations") is not None]
    if stats:
        lines += ["GA tuning (offline, loop-wise, Tables 2/4/6 settings): " + "; ".join(stats) + ".", ""]
    return lines


def allocation_table(traj: str, rows: dict) -> list[str]:
    paper = PAPER_ALLOCATION.get(traj, {})
    title = {"one": "Table 9 (position)", "two": "no table in the paper: Sec. 4.5.2, allocation irrelevant",
             "three": "Tables 10 (position) and 11 (orientation)"}[traj]
    lines = [f"### Trajectory {traj}: without vs with allocation ({title})", "",
             "| run | IAE pos (mm) | paper | Er,max pos (mm) | paper | IAE ori (rad) | paper | Er,max ori (rad) | paper "
             "| mean mu | mu != 1 | leg motion f / f(1,1) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for strategy in STRATEGY_ORDER:
        row = rows.get(strategy)
        if row is None:
            continue
        p = paper.get(strategy, {})
        mu = row.get("mu", {})
        leg = row.get("leg_motion", {})
        cells = [_fmt(row["iae_position_mm"], 4), _g(p.get("iae_position")),
                 _fmt(row["er_max_position_mm"], 4), _g(p.get("er_max_position")),
                 _fmt(row["iae_orientation_rad"], 5), _g(p.get("iae_orientation")),
                 _fmt(row["er_max_orientation_rad"], 5), _g(p.get("er_max_orientation")),
                 f"({mu['mean'][0]:.3f}, {mu['mean'][1]:.3f})" if mu else "—",
                 f"{100 * mu.get('fraction_off_one', 0):.0f}%" if mu else "—",
                 f"{leg['ratio_to_at_one']:.4f}" if leg else "—"]
        lines.append(f"| {STRATEGY_LABEL[strategy]} | " + " | ".join(cells) + " |")
    lines.append("")
    return lines


def markdown(report: dict, runs: dict) -> str:
    s = report["settings"]
    lines = ["# Report: Chin & Chen (2007) reproduced on the simulated hybrid machine", "",
             f"Generated by `report` ({report['mode']}). Trajectories: {', '.join(s['trajectories'])}; "
             f"duration {s['duration_s']:g} s per run; allocation seed {s['seed']}.", "",
             "Sources of the runs:", ""]
    for key, run in report["runs"].items():
        lines.append(f"- `{key}`: {run['source']}")
    lines += ["", "Gains (never re-tuned by the report): a bag's run shows the gains the bag ran with (its "
              "custom_data `hmt.gains`); the simulator and the GA tuning statistics use:", ""]
    for traj, src in report["gains_sources"].items():
        lines.append(f"- trajectory {traj}: {src}")
    for warning in report.get("warnings", []):
        lines.append(f"- warning: {warning}")
    lines += ["", PAPER_NOTE, "",
              "Contour error: the Koren-style estimate at the reference point, IAE = mean |E|, "
              "Er,max = max |E| over the run (docs/control-law.md). Levels without allocation run with mu = (1, 1).",
              "", "## Tuned gains and tracking results (Tables 3, 5, 7)", ""]
    for traj in s["trajectories"]:
        lines += levels_table(traj, report["tables"]["levels"].get(traj, {}))
    lines += ["## Motion allocation (Tables 9, 10, 11)", "",
              "Without allocation mu = (1, 1); GA = the paper's online GA (Table 8: 2 x 10 bits, population 20, "
              "10 generations); exact = the true minimiser of the leg motion (Eq. 14) at the same state. "
              "'mu != 1': share of the steps with an x-y part where mu differs from (1, 1); 'leg motion': "
              "summed f(mu) over summed f(1, 1) at the states of the run.", ""]
    for traj in s["trajectories"]:
        rows = report["tables"]["allocation"].get(traj, {})
        if rows:
            lines += allocation_table(traj, rows)
    lines += ["## The paper's claims, checked", "",
              "| # | claim | paper | criterion | measured | verdict |", "|---|---|---|---|---|---|"]
    for c in report["claims"]:
        lines.append(f"| {c['id']} | {c['claim']} | {c['paper']} | {c['criterion']} | {c['measured']} | **{c['verdict']}** |")
    notes = [c for c in report["claims"] if c.get("note")]
    if notes:
        lines += ["", "Notes:", ""]
        lines += [f"- {c['id']}: {c['note']}" for c in notes]
    diag = report.get("diagnostics", {}).get("constant_mu")
    lines += ["", "## Why allocation raises Er,max here", "",
              "The gains were tuned loop-wise with mu = (1, 1): the x-y loops were tuned through the base's plants "
              "(Eq. 16-17). Whatever share 1 - mu of the x-y command the allocation gives the platform is executed "
              "by the legs (Eq. 26; leg plant Eq. 15, a different integrator gain and the same 50 ms card hold), so "
              "the x-y loop gain changes with mu. The allocation of Eq. 14 minimises leg motion step by step, "
              "not the contour error; on trajectory three it takes mu down to 0 on some steps, where the loops "
              "tuned for mu = 1 are close to their stability limit."]
    if diag:
        lines += ["", "Diagnostic (simulator only, not part of the bag/simulator comparison): CCPM with a constant "
                  "mu, same gains:", "", "| trajectory | mu | IAE pos (mm) | Er,max pos (mm) | IAE ori (rad) | Er,max ori (rad) |",
                  "|---|---|---|---|---|---|"]
        for row in diag:
            lines.append(f"| {row['trajectory']} | ({row['mu'][0]:g}, {row['mu'][1]:g}) | {_fmt(row['iae_position_mm'], 4)} | "
                         f"{_fmt(row['er_max_position_mm'], 4)} | {_fmt(row['iae_orientation_rad'], 5)} | "
                         f"{_fmt(row['er_max_orientation_rad'], 5)} |")
        lines += ["", "A small constant platform share can lower Er,max (as the paper reports); a large one "
                  "destabilises loops tuned for mu = 1 ('diverged'). Re-tuning the gains with the allocation in the "
                  "loop would be the consistent procedure; the paper does not say whether it did."]
    agreement = report.get("agreement")
    if agreement:
        lines += ["", "## Graph (bags) vs in-process simulator", "",
                  "Same gains, same seed; largest absolute difference of any per-sample series or index:", "",
                  "| run | max difference |", "|---|---|"]
        lines += [f"| `{k}` | {v:.3g} |" for k, v in agreement.items()]
    lines += ["", "## Figures", ""]
    for fig in report["figures"]:
        rel = os.path.relpath(fig, report["report_dir"])
        lines.append(f"![{Path(fig).stem}]({rel})")
        lines.append("")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# Putting it together
# ---------------------------------------------------------------------------------------------

def _series_difference(a: RunData, b: RunData) -> float:
    if a.n_samples != b.n_samples or len(a.mu) != len(b.mu):
        return math.inf
    return float(max(np.max(np.abs(a.tool - b.tool)), np.max(np.abs(a.platform - b.platform)),
                     np.max(np.abs(a.eps_position - b.eps_position)),
                     np.max(np.abs(a.eps_orientation - b.eps_orientation)),
                     np.max(np.abs(a.mu - b.mu)) if len(a.mu) else 0.0))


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


def constant_mu_diagnostic(tuning: dict, trajectories, duration_s: float) -> list[dict]:
    from hybrid_mt_control.trajectories import paper_trajectory
    from hybrid_mt_ga.closed_loop import MachineModel, fixed_allocator, simulate

    rows = []
    for traj in ("one", "three"):
        if traj not in trajectories or traj not in tuning:
            continue
        trajectory = paper_trajectory(traj, duration_s=duration_s)
        for mu in ((0.9, 0.9), (0.75, 0.75), (0.5, 0.5)):
            r = simulate(trajectory, tuning[traj].gains["CCPM"], MachineModel(), fixed_allocator(*mu))
            rows.append({"trajectory": traj, "mu": list(mu), "iae_position_mm": float(r.iae_position[0]),
                         "er_max_position_mm": float(r.er_max_position[0]),
                         "iae_orientation_rad": float(r.iae_orientation[0]),
                         "er_max_orientation_rad": float(r.er_max_orientation[0])})
    return rows


def build_report(args) -> dict:
    out_dir = Path(args.out)
    report_dir = out_dir / "report"
    trajectories = tuple(args.trajectories)
    specs = needed_runs(trajectories, tuple(args.levels), tuple(args.strategies))
    tuning = {t: src for t in trajectories if (src := load_tuning(t, out_dir, args.tuning_dir)) is not None}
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
        record_graph_runs(specs, record_dir, tuning, args.duration, args.seed, args.timeout,
                          force=args.force_record)
        bag_dirs = list(dict.fromkeys([*bag_dirs, record_dir]))

    bag_runs: dict[str, RunData] = {}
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
    for key, run in bag_runs.items():
        source = tuning.get(run.spec.trajectory)
        if source is not None and run.gains and run.gains != gains_lists(source.gains[run.spec.level]):
            warnings.append(f"{key}: the bag ran with other gains than {source.path} (the tables show the bag's)")
    runs: dict[str, RunData] = {}
    sim_runs: dict[str, RunData] = {}
    for spec in specs:
        if spec.key in bag_runs:
            runs[spec.key] = bag_runs[spec.key]
        if use_sim and spec.trajectory in tuning:  # also beside a bag: the agreement check
            sim_runs[spec.key] = simulate_run(spec, tuning[spec.trajectory].gains[spec.level], args.duration, args.seed)
            runs.setdefault(spec.key, sim_runs[spec.key])
    if not runs:
        raise ReportError("no runs: no matching bags" + ("" if use_sim else " (--from-bags-only)")
                          + (" and no tuned gains" if use_sim else ""))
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
            row = {k: m[k] for k in ("iae_position_mm", "er_max_position_mm", "iae_orientation_rad",
                                     "er_max_orientation_rad")}
            row["gains"] = m["gains"]
            stats = (tuning.get(traj).stats.get(level) if traj in tuning else None) or {}
            row["tuning"] = {**stats, "source": tuning[traj].path if traj in tuning else None}
            row["paper"] = PAPER_LEVELS[traj][level]
            rows[level] = row
        tables["levels"][traj] = rows
        alloc = {}
        for strategy in STRATEGY_ORDER:
            m = metrics.get(RunSpec(traj, "CCPM", strategy).key)
            if m is None:
                continue
            alloc[strategy] = {k: m[k] for k in ("iae_position_mm", "er_max_position_mm", "iae_orientation_rad",
                                                 "er_max_orientation_rad") }
            for k in ("mu", "leg_motion", "ga_vs_exact", "fluctuation_position_mm", "fluctuation_orientation_rad"):
                if k in m:
                    alloc[strategy][k] = m[k]
            alloc[strategy]["allocation_timing"] = m["timing"].get("allocation")
            alloc[strategy]["paper"] = PAPER_ALLOCATION.get(traj, {}).get(strategy)
        if alloc:
            tables["allocation"][traj] = alloc

    report_dir.mkdir(parents=True, exist_ok=True)
    figures = make_figures(runs, trajectories, report_dir / "figures")
    mode = ("simulator only (--simulate)" if args.simulate else "bags only (--from-bags-only)"
            if args.from_bags_only else "bags where recorded, simulator for the rest")
    report = {
        "generated_by": "hybrid_mt_bringup.report", "mode": mode, "report_dir": str(report_dir),
        "settings": {"trajectories": list(trajectories), "levels": list(args.levels),
                     "strategies": list(args.strategies), "duration_s": args.duration, "seed": args.seed},
        "gains_sources": {t: src.path for t, src in tuning.items()},
        "paper": {"levels": PAPER_LEVELS, "allocation": PAPER_ALLOCATION, "note": PAPER_NOTE},
        "tables": tables,
        "runs": metrics,
        "claims": check_claims(metrics, trajectories),
        "figures": figures,
        "warnings": warnings,
    }
    if use_sim and use_bags:
        agreement = {k: _series_difference(bag_runs[k], sim_runs[k]) for k in bag_runs if k in sim_runs}
        if agreement:
            report["agreement"] = agreement
    if use_sim:
        report["diagnostics"] = {"constant_mu": constant_mu_diagnostic(tuning, trajectories, args.duration)}
    (report_dir / "report.json").write_text(json.dumps(_json_safe(report), indent=2) + "\n")
    (report_dir / "report.md").write_text(markdown(report, runs))
    return report


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="report", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out"), help="output root; the report goes to OUT/report")
    parser.add_argument("--bags", type=Path, nargs="+", help="bag directories or folders of bags (default OUT/bags)")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--simulate", action="store_true", help="the in-process simulator only (ignore bags)")
    source.add_argument("--from-bags-only", action="store_true", help="recorded bags only (no simulator)")
    parser.add_argument("--record-graph", action="store_true",
                        help="first run the lockstep graph with record:=true for every run without a bag")
    parser.add_argument("--force-record", action="store_true", help="with --record-graph: record again even if a bag exists")
    parser.add_argument("--trajectories", nargs="+", default=list(TRAJECTORIES), choices=TRAJECTORIES)
    parser.add_argument("--levels", nargs="+", default=list(LEVEL_ORDER), choices=LEVEL_ORDER)
    parser.add_argument("--strategies", nargs="+", default=list(STRATEGY_ORDER), choices=STRATEGY_ORDER)
    parser.add_argument("--duration", type=float, default=DEFAULT_DURATION_S,
                        help="seconds of each paper trajectory (default 10, the paper's)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the online GA allocation")
    parser.add_argument("--tuning-dir", type=Path, nargs="*", default=[],
                        help="more folders with tuning_<trajectory>.json (after OUT/tuning)")
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds per graph run (--record-graph)")
    args = parser.parse_args(argv)
    if args.record_graph and args.simulate:
        parser.error("--record-graph records bags; it cannot go with --simulate")
    try:
        report = build_report(args)
    except ReportError as exc:
        print(f"report: error: {exc}", file=sys.stderr)
        return 1
    for warning in report["warnings"]:
        print(f"report: warning: {warning}", file=sys.stderr)
    counts = {}
    for c in report["claims"]:
        counts[c["verdict"]] = counts.get(c["verdict"], 0) + 1
    print(f"report: {len(report['runs'])} runs ({report['mode']}), {len(report['figures'])} figures, claims: "
          + ", ".join(f"{v} {k}" for k, v in counts.items()))
    print(f"report: wrote {Path(report['report_dir']) / 'report.md'} and report.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
