"""The node graph in real processes over Fast DDS, against the in-process simulator.

In lockstep mode the graph must reproduce `closed_loop.simulate` for the same gains, allocation
strategy and seed sample by sample: this ties the node shells to the core (no second
implementation of any law).
"""

import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.node import Node

from hybrid_mt_bringup.monitor import RunRecord, wait_until_finished
from hybrid_mt_bringup.runner import Graph, default_launch_file, parse_launch
from hybrid_mt_control.graph_interface import (
    TOPIC_AXIS_COMMAND,
    TOPIC_CONTROLLER_STATE,
    TOPIC_JOINT_STATES,
    TOPIC_MOTION_COMMAND,
    TOPIC_PLANNED_PATH,
    TOPIC_PLATFORM_POSE,
    TOPIC_REFERENCE,
)
from hybrid_mt_control.trajectories import paper_trajectory
from hybrid_mt_control.trajectory_loading import load_trajectory
from hybrid_mt_ga.allocation import PAPER_GA_OPTIONS, ga_options_for_profile, make_allocator
from hybrid_mt_ga.closed_loop import MachineModel, simulate
from hybrid_mt_ga.gains_file import read_gains_file
from hybrid_mt_msgs.msg import ControllerState

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
EXPECTED_TOPICS = {
    TOPIC_REFERENCE: "hybrid_mt_msgs/msg/TaskSpaceReference",
    TOPIC_PLANNED_PATH: "nav_msgs/msg/Path",
    TOPIC_JOINT_STATES: "sensor_msgs/msg/JointState",
    TOPIC_MOTION_COMMAND: "hybrid_mt_msgs/msg/MotionCommand",
    TOPIC_AXIS_COMMAND: "hybrid_mt_msgs/msg/AxisCommand",
    TOPIC_CONTROLLER_STATE: "hybrid_mt_msgs/msg/ControllerState",
    TOPIC_PLATFORM_POSE: "geometry_msgs/msg/PoseStamped",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


def run_graph(env, tmp_path, expect="finished", **arguments) -> tuple[dict, RunRecord, dict]:
    arguments = {"lockstep_autostart": "false", **{k: str(v) for k, v in arguments.items()}}
    variables, nodes = parse_launch(default_launch_file(), arguments)
    graph = Graph(nodes, env=env, log_dir=tmp_path / "logs")
    topics = {}
    try:
        record = wait_until_finished(graph, timeout_s=240, start=graph.start, start_lockstep=True)
        topics = graph_topics()
    finally:
        codes = graph.stop()
    logs = {p.name: p.read_text()[-2000:] for p in (tmp_path / "logs").glob("*.log")}
    assert getattr(record, expect), f"{record.summary()}\n{logs}"
    bad = {name: code for name, code in codes.items() if code != 0}
    # The exit codes first and whole (a node that hangs past SIGINT shows as -15 or -9).
    assert not bad, f"nodes did not exit cleanly: {bad}\n{logs}"
    return variables, record, topics


def graph_topics() -> dict:
    """Topic -> (types, publisher count, reliable?) as `ros2 topic list -t` / `info -v` show
    them."""
    rclpy.init(args=[])
    node = Node("hmt_graph_probe")
    try:
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            if all(node.count_publishers(t) > 0 for t in EXPECTED_TOPICS):
                break
            rclpy.spin_once(node, timeout_sec=0.1)
        out = {}
        for name, types in node.get_topic_names_and_types():
            pubs = node.get_publishers_info_by_topic(name)
            out[name] = (types, len(pubs), [p.qos_profile for p in pubs])
        return out
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


#: The paper's GA (Table 8) as a launch argument; without it the graph runs its default,
#: allocation_profile recommended.
PAPER = {"allocation_profile": "paper"}
#: The loop's nodes in one process (composed_graph) instead of five.
COMPOSED = {"composed": "true"}


@pytest.mark.parametrize(
    "trajectory, strategy, options",
    [
        ("one", "ga", PAPER),
        ("two", "ga", PAPER),
        ("three", "ga", PAPER),
        ("three", "fixed", {}),
        ("three", "ga", {}),
        ("three", "ga", {"allocation_profile": "custom", "allocation_change_weight": "30.0"}),
        # The same graph composed: one process, one executor (composed:=true).
        ("one", "ga", {**PAPER, **COMPOSED}),
        ("three", "ga", COMPOSED),
    ],
    ids=[
        "one-paper",
        "two-paper",
        "three-paper",
        "three-fixed",
        "three-default",
        "three-custom",
        "one-paper-composed",
        "three-default-composed",
    ],
)
def test_lockstep_graph_reproduces_the_in_process_simulator(
    trajectory, strategy, options, isolated_domain, tmp_path
):
    """Sample by sample, to the end of the run: the final sample, or the controller's HOLD where
    the simulator stops the run too (trajectory three with the GA allocation and the shipped
    gains holds on following error; without allocation it finishes)."""
    gains_file = ROOT / "src/hybrid_mt_bringup/config" / f"gains_{trajectory}.yaml"
    gains = read_gains_file(gains_file).applied()
    seed = 1  # the launch file's allocation_seed default, checked below
    profile = options.get("allocation_profile", "recommended")  # the default, checked below
    ga_options = ga_options_for_profile(
        profile,
        options.get("allocation_warm_start", "false") == "true",
        float(options.get("allocation_change_weight", "0.0")),
    )
    expected = simulate(
        paper_trajectory(trajectory),
        gains,
        MachineModel(),
        make_allocator(strategy, seed=seed, ga_options=ga_options),
    )
    held_at = int(expected.diverged_at[0])
    variables, record, topics = run_graph(
        isolated_domain,
        tmp_path,
        expect="held" if held_at >= 0 else "finished",
        trajectory=trajectory,
        allocation_strategy=strategy,
        gains_file=gains_file,
        **options,
    )
    assert int(variables["allocation_seed"]) == seed
    assert variables["allocation_profile"] == profile
    n = paper_trajectory(trajectory).n_samples
    if held_at >= 0:
        assert expected.reason[0].startswith("following error"), expected.reason
        assert record.last.step_index == held_at and "following error" in record.hold_reason
        assert sorted(record.states) == list(range(held_at + 1))  # the HOLD state is held_at's
        end = held_at  # samples with a command
    else:
        assert sorted(record.states) == list(range(n))
        end = n - 1  # no motion command after the final sample
        last = record.last
        assert abs(last.iae_position_mm - expected.iae_position[0]) <= 1e-9
        assert abs(last.er_max_orientation_rad - expected.er_max_orientation[0]) <= 1e-9
    samples = held_at if held_at >= 0 else n
    np.testing.assert_allclose(
        record.tool_pose()[:samples], expected.tool_pose[0, :samples], rtol=0, atol=1e-9
    )
    np.testing.assert_allclose(
        record.platform_pose()[:samples], expected.platform_pose[0, :samples], rtol=0, atol=1e-9
    )
    pos, ori = record.contour_errors()
    assert len(pos) == end
    np.testing.assert_allclose(pos, expected.position_contour_error[0, :end], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ori, expected.orientation_contour_error[0, :end], rtol=0, atol=1e-9)
    np.testing.assert_allclose(record.mu(), expected.mu[0, :end], rtol=0, atol=0)
    # Every node says how its process is scheduled (graph_interface.apply_process_scheduling).
    statuses = {n: v for n, (_, _, v) in record.diagnostics.items() if n.startswith("hmt: ")}
    assert statuses, "no /diagnostics from the graph's nodes"
    for name, values in statuses.items():
        assert values.get("scheduling") == "SCHED_OTHER nice 0" and values.get("cpus"), (
            name,
            values,
        )
    # The graph's topics and types as documented (docs/graph.md), seen through the graph API.
    for topic, kind in EXPECTED_TOPICS.items():
        assert topic in topics and kind in topics[topic][0], (topic, topics.get(topic))
        assert topics[topic][1] >= 1, f"{topic} has no publisher"


def test_lockstep_graph_equals_the_simulator_where_the_splitters_limit_binds_and_it_holds(
    isolated_domain, tmp_path, machine_variant
):
    """A machine file with a tighter leg limit (100 units a period), given to the graph and to
    the simulator alike: the splitter turns the periods beyond it into stops and the run ends in
    the controller's following-error HOLD, at the same sample in both."""
    machine_file, machine = machine_variant(("max_leg_command: 300.0", "max_leg_command: 100.0"))
    assert machine.max_leg_command == 100.0
    gains_file = ROOT / "src/hybrid_mt_bringup/config" / "gains_three.yaml"
    variables, record, _topics = run_graph(
        isolated_domain,
        tmp_path,
        expect="held",
        trajectory="three",
        allocation_strategy="ga",
        gains_file=gains_file,
        machine_file=machine_file,
        **PAPER,
    )
    expected = simulate(
        paper_trajectory("three"),
        read_gains_file(gains_file).applied(),
        MachineModel.from_config(machine),
        make_allocator("ga", seed=int(variables["allocation_seed"]), ga_options=PAPER_GA_OPTIONS),
    )
    held_at = int(expected.diverged_at[0])
    assert expected.reason[0].startswith("following error") and held_at > 0, expected.reason
    stops = [n for n, cmd in record.axis.items() if cmd.stop]
    assert expected.stop_commands[0] >= 5 and len(stops) == expected.stop_commands[0], (
        stops,
        expected.stop_commands,
    )
    assert "following error" in record.hold_reason and record.last.step_index == held_at, (
        record.summary()
    )
    assert sorted(record.states) == list(range(held_at + 1))  # the HOLD state is at held_at
    np.testing.assert_allclose(
        record.tool_pose()[:held_at], expected.tool_pose[0, :held_at], rtol=0, atol=1e-9
    )
    commands = np.array(
        [
            list(record.axis[n].leg_command) + list(record.axis[n].base_command)
            for n in range(held_at)
        ]
    )
    np.testing.assert_allclose(commands, expected.axis_command[0, :held_at], rtol=0, atol=1e-9)
    assert all(not np.any(commands[n]) for n in stops)


def test_lockstep_graph_equals_the_simulator_where_the_platform_band_binds(
    isolated_domain, tmp_path, machine_variant
):
    """A long straight segment with a steady tilting walks the platform under the exact
    allocation; a machine file with a 1 mm band, given to the graph and the simulator alike,
    holds it there: the same mu (raised at the edge) and poses, sample by sample."""
    start = paper_trajectory("three").pose[0]
    t = np.arange(0, 501) * 0.02
    pose = np.tile(start, (t.size, 1))
    pose[:, 0] += 5.0 * t
    pose[:, 4] = -0.01 * t
    csv = tmp_path / "tilted_line.csv"
    rows = ["t_s,x_mm,y_mm,z_mm,alpha_rad,beta_rad,gamma_rad"]
    rows += [",".join(repr(float(v)) for v in (ti, *p)) for ti, p in zip(t, pose)]
    csv.write_text("\n".join(rows) + "\n")
    machine_file, machine = machine_variant(
        ("platform_xy_band_mm: 10.0", "platform_xy_band_mm: 1.0")
    )
    assert machine.platform_xy_band_mm == 1.0
    gains_file = ROOT / "src/hybrid_mt_bringup/config" / "gains_three.yaml"
    trajectory = load_trajectory(str(csv))
    expected = simulate(
        trajectory,
        read_gains_file(gains_file).applied(),
        MachineModel.from_config(machine),
        make_allocator("exact"),
    )
    assert expected.diverged_at[0] < 0 and expected.stop_commands[0] == 0
    assert 0.9 < np.abs(expected.platform_pose[0, :, 0]).max() < 1.05  # the band binds
    _variables, record, _topics = run_graph(
        isolated_domain,
        tmp_path,
        trajectory=csv,
        allocation_strategy="exact",
        gains_file=gains_file,
        machine_file=machine_file,
    )
    n = trajectory.n_samples
    assert sorted(record.states) == list(range(n))
    np.testing.assert_allclose(record.mu(), expected.mu[0, : n - 1], rtol=0, atol=0)
    np.testing.assert_allclose(record.tool_pose(), expected.tool_pose[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(
        record.platform_pose(), expected.platform_pose[0], rtol=0, atol=1e-9
    )


def test_lockstep_graph_equals_the_simulator_with_the_other_reading(
    isolated_domain, tmp_path, machine_variant
):
    """The allocation asked for the reference increment and the platform's share in card units
    (machine.yaml allocation_input: reference, split: literal: the reading of Eq. 8 and 24-26 as
    written), in the graph and the simulator alike: the same mu, poses and axis commands."""
    machine_file, machine = machine_variant(
        ("allocation_input: command ", "allocation_input: reference "),
        ("split: plant_normalised ", "split: literal "),
    )
    assert (machine.allocation_input, machine.split) == ("reference", "literal")
    gains_file = ROOT / "src/hybrid_mt_bringup/config" / "gains_three.yaml"
    variables, record, _topics = run_graph(
        isolated_domain,
        tmp_path,
        trajectory="three",
        allocation_strategy="ga",
        gains_file=gains_file,
        machine_file=machine_file,
        **PAPER,
    )
    expected = simulate(
        paper_trajectory("three"),
        read_gains_file(gains_file).applied(),
        MachineModel.from_config(machine),
        make_allocator("ga", seed=int(variables["allocation_seed"]), ga_options=PAPER_GA_OPTIONS),
    )
    assert expected.diverged_at[0] < 0
    n = paper_trajectory("three").n_samples
    assert sorted(record.states) == list(range(n))
    np.testing.assert_allclose(record.mu(), expected.mu[0, : n - 1], rtol=0, atol=0)
    np.testing.assert_allclose(record.tool_pose(), expected.tool_pose[0], rtol=0, atol=1e-9)
    commands = np.array(
        [
            list(record.axis[k].leg_command) + list(record.axis[k].base_command)
            for k in range(n - 1)
        ]
    )
    np.testing.assert_allclose(commands, expected.axis_command[0, : n - 1], rtol=0, atol=1e-9)


def _rate_hz(stamps: list[float]) -> float:
    return (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 1 else 0.0


def test_realtime_graph_runs_at_the_control_period(isolated_domain, tmp_path):
    """The graph in realtime mode, observed from a program of its own (a fresh process)."""
    import json
    import sys

    run = subprocess.run(
        [sys.executable, str(ROOT / "test/programs/realtime_probe.py"), str(tmp_path / "logs")],
        env=isolated_domain,
        capture_output=True,
        text=True,
        timeout=180,
    )
    lines = [line for line in run.stdout.splitlines() if line.startswith("{")]
    assert run.returncode == 0 and lines, run.stderr[-3000:]
    result = json.loads(lines[-1])
    assert not result["dead"], result
    assert result["states"] >= 150, result
    for topic, value in result["rates_hz"].items():
        assert 40.0 <= value <= 60.0, (topic, value)  # 50 Hz, generous: shared CI machines
    # Tracking quality in realtime depends on the machine's load (a command that misses its
    # window acts a card cycle late); make bench reports it. Here: the loop runs and is finite,
    # and a HOLD is only the safety layer's answer to a late host: a following-error HOLD with
    # commands the card driver counted late, overrun or timed out (the tuned gains track with
    # every command one step late, test_shipped_gains; a zeroed or much later one they need not).
    late = sum(result["driver_timing"].values())
    assert result["mode"] == ControllerState.MODE_RUNNING or (
        result["mode"] == ControllerState.MODE_HOLD
        and result["hold_reason"].startswith("following error")
        and late > 0
    ), result
    assert np.isfinite(result["iae_position_mm"])


def test_example_script_starts_the_graph_with_ros2_run(isolated_domain, tmp_path):
    """The shipped run_graph.sh, with a `ros2 run` stand-in resolving executables as ros2run
    does."""
    from ament_index_python.packages import get_package_share_directory

    script = Path(get_package_share_directory("hybrid_mt_bringup")) / "scripts" / "run_graph.sh"
    env = dict(isolated_domain)
    env["PATH"] = f"{ROOT / 'test/programs/bin'}{os.pathsep}{env['PATH']}"
    log = open(tmp_path / "run_graph.log", "w")

    class ScriptGraph:
        process = None

        def start(self):
            self.process = subprocess.Popen(
                # lockstep_autostart false: the monitor starts the run once it sees the graph
                ["bash", str(script), "trajectory:=two", "allocation_strategy:=exact"]
                + ["lockstep_autostart:=false"],
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )

        def dead(self):
            code = self.process.poll()
            return {} if code is None else {"run_graph.sh": code}

    script_graph = ScriptGraph()
    try:
        record = wait_until_finished(
            script_graph, timeout_s=120, start=script_graph.start, start_lockstep=True
        )
        process = script_graph.process
    finally:
        process = script_graph.process
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            raise
    text = (tmp_path / "run_graph.log").read_text()
    assert record.finished, f"{record.summary()}\n{text[-3000:]}"
    assert "started 5 processes" in text
    assert len(record.states) == paper_trajectory("two").n_samples
    # Every node the script started is gone after its SIGINT.
    leftover = subprocess.run(["pgrep", "-s", str(process.pid)], capture_output=True, text=True)
    assert leftover.stdout.strip() == "", leftover.stdout


def test_launch_arguments_override_values_of_the_gains_file(isolated_domain, tmp_path):
    """control_level:=US must win over the gains file's control_level (as with ros2 launch)."""
    from rcl_interfaces.srv import GetParameters

    _, nodes = parse_launch(default_launch_file(), {"control_level": "US"})
    spec = next(n for n in nodes if n.name == "ccpm_controller")
    graph = Graph([spec], env=isolated_domain, log_dir=tmp_path / "logs").start()
    rclpy.init(args=[])
    node = Node("hmt_param_probe")
    try:
        client = node.create_client(GetParameters, "/ccpm_controller/get_parameters")
        assert client.wait_for_service(timeout_sec=60)
        # Retried: Fast DDS can match the request path before the response path, and then
        # drops the first answer ("failed to send response (timeout)", seen under load).
        for _ in range(5):
            future = client.call_async(GetParameters.Request(names=["control_level", "kc"]))
            rclpy.spin_until_future_complete(node, future, timeout_sec=5)
            if future.done():
                break
        assert future.done(), "/ccpm_controller/get_parameters never answered"
        level, kc = future.result().values
        assert level.string_value == "US"
        assert len(kc.double_array_value) == 6 and any(
            kc.double_array_value
        )  # from the gains file
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        graph.stop()


@pytest.mark.parametrize(
    "name, mode",
    [("pocket", COMPOSED), ("helix", {}), ("five_axis", {})],
    ids=["pocket-composed", "helix", "five_axis"],
)
def test_an_example_part_program_through_the_lockstep_graph_equals_the_simulator(
    name, mode, isolated_domain, tmp_path
):
    """The example programs (a pocket with sharp and rounded corners, a helix of full circles,
    lines and arcs with A and B): the generator and the sim driver plan each from the file
    (trajectory:=<name>.ngc) as the simulator's load_trajectory does, and the graph reproduces
    the simulator sample by sample, with the paper's GA allocation (#18)."""
    program = ROOT / "examples" / "programs" / f"{name}.ngc"
    gains_file = ROOT / "src/hybrid_mt_bringup/config" / "gains_one.yaml"
    trajectory = load_trajectory(program)
    expected = simulate(
        trajectory,
        read_gains_file(gains_file).applied(),
        MachineModel(),
        make_allocator("ga", seed=1, ga_options=PAPER_GA_OPTIONS),
    )
    assert int(expected.diverged_at[0]) < 0, expected.reason  # the simulator finishes
    variables, record, _ = run_graph(
        isolated_domain,
        tmp_path,
        trajectory=program,
        allocation_strategy="ga",
        gains_file=gains_file,
        **PAPER,
        **mode,
    )
    assert int(variables["allocation_seed"]) == 1
    n = trajectory.n_samples
    assert sorted(record.states) == list(range(n))
    np.testing.assert_allclose(record.tool_pose(), expected.tool_pose[0, :n], rtol=0, atol=1e-9)
    pos, _ = record.contour_errors()
    np.testing.assert_allclose(pos, expected.position_contour_error[0, : n - 1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(record.mu(), expected.mu[0, : n - 1], rtol=0, atol=0)
    assert abs(record.last.iae_position_mm - expected.iae_position[0]) <= 1e-9
