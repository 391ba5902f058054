"""Bags: reading the runs recorded in rosbag2 bags (with rosbags, from the bags' own message
definitions), and recording the graph runs the report needs (the lockstep graph with
``record:=true``, one bag per run)."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from hybrid_mt_bringup.report.paper import DEFAULT_DURATION_S, STRATEGY_SHORT
from hybrid_mt_bringup.report.runs import ReportError, RunData, RunSpec, gains_lists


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
        types.update(get_types_from_msg(body, _normalise_type(header[len("MSG: ") :])))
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

    from hybrid_mt_control.control_law import LEVEL_NAMES, LEVELS
    from hybrid_mt_ga.gains_file import gains_from_parameters

    wanted = {
        "/hmt/controller_state",
        "/hmt/motion_command",
        "/hmt/axis_command",
        "/hmt/reference",
        "/diagnostics",
    }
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
        raise ReportError(
            f"{path}: controller states are not contiguous from step 0 (got "
            f"{steps[0]}..{steps[-1]}, {n})"
        )
    if states[steps[-1]].mode != 3:  # ControllerState.MODE_FINISHED
        raise ReportError(
            f"{path}: the run did not finish (last mode {states[steps[-1]].mode}, "
            f"hold reason {states[steps[-1]].hold_reason!r})"
        )
    commanded = [s for s in range(n - 1) if s in motion and s in axis]
    if len(commanded) != n - 1:
        raise ReportError(
            f"{path}: motion/axis commands missing for {n - 1 - len(commanded)} steps"
        )
    trajectory = custom.get("hmt.trajectory") or trajectory_name or "?"
    ran = LEVEL_NAMES.get(int(motion[0].control_level), "?")  # the level the controller applied
    level = custom.get("hmt.control_level") or ran
    if level != ran:
        raise ReportError(
            f"{path}: recorded as level {level} but the controller ran {ran} "
            "(its gains file's control_level won over the launch argument)"
        )
    mu = np.array([[axis[s].mu_x, axis[s].mu_y] for s in commanded])
    strategy = custom.get("hmt.allocation_strategy") or (
        "fixed" if np.all(mu == 1.0) else "unknown"
    )
    if strategy == "ga":
        _check_papers_ga(path, custom)
    if "hmt.gains" in custom:
        # The recorder's copy of the run's gains file (recorder_node.gains_from_file).
        gains = gains_from_parameters(
            json.loads(custom["hmt.gains"]), f"{path}: custom_data hmt.gains"
        ).gains
        gains = gains.at_level(LEVELS[level]) if level in LEVELS else gains
        gains = gains_lists(gains)
    else:
        gains = {}
    stamps = [
        states[s].header.stamp.sec * 1_000_000_000 + states[s].header.stamp.nanosec
        for s in steps[:2]
    ]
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
        timing["allocation"] = {
            k: diag[k]
            for k in ("requests_served", "solve_time_median_ms", "solve_time_max_ms")
            if k in diag
        }
        timing["allocation"]["source"] = "mu_allocator /diagnostics (last message in the bag)"
    final = states[steps[-1]]
    run = RunData(
        spec=RunSpec(trajectory, level, strategy),
        source=f"bag:{path}",
        gains=gains,
        period_s=period_s,
        reference=np.array([_vec(states[s].reference_pose) for s in steps]),
        tool=np.array([_vec(states[s].actual_pose) for s in steps]),
        platform=np.array([_vec(states[s].platform_pose) for s in steps]),
        eps_position=np.array([states[s].position_contour_error_mm for s in steps]),
        eps_orientation=np.array([states[s].orientation_contour_error_rad for s in steps]),
        mu=mu,
        increment=np.array([_vec(motion[s].reference_increment) for s in commanded]).reshape(
            -1, 6
        ),
        mu_platform=np.array([_vec(motion[s].platform_pose) for s in commanded]).reshape(-1, 6),
        timing=timing,
    )
    # The controller's own running indices must agree with the series (a consistency check).
    if abs(final.iae_position_mm - float(np.mean(run.eps_position))) > 1e-9:
        run.notes.append(
            f"controller's running IAE {final.iae_position_mm} differs from the series mean"
        )
    return run


def _check_papers_ga(path: Path, custom: dict) -> None:
    """The report's GA runs are the paper's (Tables 9-11): a bag whose GA ran other options
    (the graph's default, allocation_profile recommended, among them) is refused. A bag from
    before allocation_profile ran the warm_start / change_weight it records (off by default)."""
    from hybrid_mt_ga.allocation import PAPER_GA_OPTIONS, ga_options_for_profile

    profile = custom.get("hmt.allocation_profile", "custom")
    try:
        options = ga_options_for_profile(
            profile,
            custom.get("hmt.allocation_warm_start", "false").lower() == "true",
            float(custom.get("hmt.allocation_change_weight", "0.0")),
        )
    except ValueError as error:
        raise ReportError(f"{path}: custom_data: {error}") from None
    if options != PAPER_GA_OPTIONS:
        raise ReportError(
            f"{path}: its GA ran allocation_profile {profile} ({options.describe()}); the "
            "report's Tables 9-11 are the paper's GA (allocation_profile paper)"
        )


# -- recording graph runs for the report ----------------------------------------------------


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
            raise ReportError(
                "the recorder did not come up: "
                f"{rec_graph.dead() or 'no subscriptions after 30 s'} "
                f"(log in {log_dir})"
            )
        graph = Graph(others, env=env, log_dir=log_dir)
        # The monitor subscribes first, then starts the graph (monitor.py's start hook).
        record = wait_until_finished(graph, timeout_s, start=graph.start)
    finally:
        if graph is not None:
            codes.update(graph.stop())
        codes.update(rec_graph.stop())
    return record, codes


def record_graph_runs(
    specs,
    bags_dir: Path,
    tuning: dict,
    duration_s: float = DEFAULT_DURATION_S,
    seed: int = 1,
    timeout_s: float = 300.0,
    env: dict | None = None,
    force: bool = False,
    log=print,
    work_dir: Path | None = None,
) -> list[Path]:
    """Run the lockstep graph (launch file, record:=true) once per run spec and keep its bag in
    ``bags_dir/<trajectory>_<level>_<strategy>[_<duration>s]``. An existing complete bag that ran
    with the same gains is kept (unless ``force``). ``tuning``: trajectory -> TuningSource.
    ``bags_dir`` holds bags only: the gains files of the runs go to ``work_dir/gains`` and the
    nodes' logs to ``work_dir/logs/record_<bag>`` (``work_dir`` default: ``bags_dir``'s parent,
    the report's OUT).

    The monitor of this process joins the same ROS domain as the graph: ROS_DOMAIN_ID of ``env``
    (default: this process's environment; if unset there, a domain derived from the process id,
    so the graph does not mix with another graph on the default domain 0).
    """
    from hybrid_mt_bringup.runner import default_launch_file, parse_launch
    from hybrid_mt_ga.gains_file import write_gains_file

    env = dict(os.environ if env is None else env)
    env.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    saved = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = env["ROS_AUTOMATIC_DISCOVERY_RANGE"]
    bags_dir = Path(bags_dir)
    work_dir = bags_dir.parent if work_dir is None else Path(work_dir)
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
            gains_file = write_gains_file(
                work_dir / "gains" / f"gains_{spec.trajectory}_{spec.level}.yaml",
                gains,
                spec.level,
                f"{spec.level} gains of trajectory {spec.trajectory} for the report's graph runs, "
                "from "
                f"{source.path}.",
            )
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

                why = (
                    "incomplete"
                    if not _bag_complete(bag)
                    else "other gains"
                    if not same
                    else "forced"
                )
                log(f"report: replacing {bag} ({why})")
                shutil.rmtree(bag)
            _, nodes = parse_launch(
                default_launch_file(),
                {
                    "trajectory": spec.trajectory,
                    "control_level": spec.level,
                    "allocation_strategy": spec.strategy,
                    "allocation_profile": "paper",  # Tables 9-11: the paper's GA
                    "clock_mode": "lockstep",
                    "gains_file": str(gains_file.resolve()),
                    "allocation_seed": str(seed),
                    "record": "true",
                    "bag_path": str(bag.resolve()),
                },
            )
            for node in nodes:
                if node.name == "trajectory_generator" and suffix:
                    node.params.append(("duration_s", f"{float(duration_s)!r}"))
                if node.name == "recorder":
                    node.params.append(("metadata.duration_s", f"{float(duration_s)!r}"))
                    node.params.append(("metadata.tuning_source", source.path))
            log(
                f"report: recording the graph: trajectory {spec.trajectory}, {spec.level}, "
                f"{STRATEGY_SHORT[spec.strategy]} -> {bag}",
            )
            log_dir = work_dir / "logs" / f"record_{spec.bag_name}{suffix}"
            for attempt in (1, 2):
                started = time.monotonic()
                record, codes = run_recorded_graph(nodes, env, log_dir, timeout_s)
                if not record.finished:
                    raise ReportError(
                        f"graph run {spec.key} did not finish: {record.summary()} "
                        f"(logs in {log_dir})"
                    )
                if codes.get("recorder") != 0 or not _bag_complete(bag):
                    raise ReportError(
                        f"recorder of {spec.key} exited with {codes.get('recorder')}; "
                        f"bag {bag} incomplete"
                    )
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
