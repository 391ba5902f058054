"""Faults and bad input with real processes: the graph holds safely, says why, keeps running.

Each test starts the whole graph (runner + launch file) on its own ROS domain and injects a
fault from the test process: a killed card driver, a stopped allocation service, malformed
messages on every input topic, a flood, an e-stop followed by a reset.
"""

import math
import signal
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from hybrid_mt_bringup.monitor import start_lockstep_run
from hybrid_mt_bringup.runner import Graph, default_launch_file, parse_launch
from hybrid_mt_control.graph_interface import (
    LOOP_QOS,
    OBSERVER_QOS,
    SERVICE_ESTOP,
    SERVICE_RESET,
    STREAM_QOS,
    TOPIC_AXIS_COMMAND,
    TOPIC_CONTROLLER_STATE,
    TOPIC_ESTOP,
    TOPIC_JOINT_STATES,
    TOPIC_MOTION_COMMAND,
    TOPIC_REFERENCE,
    vector_to_array,
)
from hybrid_mt_msgs.msg import AxisCommand, ControllerState, MotionCommand, TaskSpaceReference

pytestmark = pytest.mark.graph
PERIOD_S = 0.02
#: The probe's loop-topic subscriptions: the loop's own profile (volatile) with a queue deeper than
#: a whole run. In lockstep without the allocation service the graph outruns a Python probe on a
#: loaded host, and a 100-sample queue then drops samples the graph did send (seen in CI: 39
#: AxisCommand steps "missed" that the sim driver, which advances only on each, had received).
PROBE_QOS = QoSProfile(
    history=LOOP_QOS.history,
    depth=2000,
    reliability=LOOP_QOS.reliability,
    durability=LOOP_QOS.durability,
)


@pytest.fixture
def domain(isolated_domain):
    rclpy.init(args=[])
    yield isolated_domain
    rclpy.try_shutdown()


class Probe(Node):
    """Records what the graph says, with wall-clock arrival times."""

    def __init__(self):
        super().__init__("hmt_fault_probe")
        self.states, self.motion, self.axis, self.readings, self.diagnostics = [], [], [], [], {}
        now = time.monotonic
        self.create_subscription(
            ControllerState,
            TOPIC_CONTROLLER_STATE,
            lambda m: self.states.append((now(), m)),
            OBSERVER_QOS,
        )
        self.create_subscription(
            MotionCommand,
            TOPIC_MOTION_COMMAND,
            lambda m: self.motion.append((now(), m)),
            PROBE_QOS,
        )
        self.create_subscription(
            AxisCommand, TOPIC_AXIS_COMMAND, lambda m: self.axis.append((now(), m)), PROBE_QOS
        )
        self.create_subscription(
            JointState, TOPIC_JOINT_STATES, lambda m: self.readings.append((now(), m)), PROBE_QOS
        )
        self.create_subscription(DiagnosticArray, "/diagnostics", self.on_diag, 50)

    def on_diag(self, msg):
        for status in msg.status:
            self.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}

    def spin_until(self, predicate, timeout_s: float, graph=None):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            rclpy.spin_once(self, timeout_sec=0.01)
            if predicate():
                return True
            if graph is not None:
                assert not graph.dead(), f"node died: {graph.dead()}"
        return False

    def mode(self):
        return self.states[-1][1].mode if self.states else None

    def start_lockstep(self, timeout_s: float) -> bool:
        """Start a graph launched with lockstep_autostart:=false once this probe has found the
        publishers it records, so it sees the run from its first step."""
        executor = rclpy.get_global_executor()  # the one rclpy.spin_once(self) uses
        executor.add_node(self)
        try:
            return start_lockstep_run(self, executor, timeout_s)
        finally:
            executor.remove_node(self)


def start(env, tmp_path, **arguments):
    _, nodes = parse_launch(default_launch_file(), {k: str(v) for k, v in arguments.items()})
    return Graph(nodes, env=env, log_dir=tmp_path / "logs").start()


def test_killed_driver_holds_within_three_periods_and_commands_stop(domain, tmp_path):
    graph = start(
        domain, tmp_path, trajectory="one", clock_mode="realtime", allocation_strategy="fixed"
    )
    probe = Probe()
    try:
        # The watchdog arms once 100 periods have run (start-up gaps are not a fault).
        assert probe.spin_until(lambda: len(probe.states) > 130, 60, graph), "graph did not start"
        graph.processes["pci8134_sim"].send_signal(signal.SIGKILL)
        assert probe.spin_until(lambda: probe.mode() == ControllerState.MODE_HOLD, 10), "no HOLD"
        hold_at, hold = next(
            (t, m) for t, m in probe.states if m.mode == ControllerState.MODE_HOLD
        )
        assert "feedback lost" in hold.hold_reason
        # The controller measured how long the scales had been silent when it held: more than 3
        # periods, and at most 3 periods plus one check period, plus scheduling slack on a
        # shared 2-core machine running six ROS processes.
        silent_ms = float(hold.hold_reason.split("no scale reading for ")[1].split(" ms")[0])
        assert 3 * PERIOD_S * 1e3 <= silent_ms <= (4 * PERIOD_S + 0.04) * 1e3, hold.hold_reason
        probe.spin_until(lambda: False, 0.5)
        after = [m for t, m in probe.motion if t > hold_at]
        assert all(vector_to_array(m.delta_pose).any() == 0 for m in after), "motion after HOLD"
        assert not after or all(not vector_to_array(m.delta_pose).any() for m in after)
    finally:
        probe.destroy_node()
        graph.stop()


def test_stopped_allocation_service_falls_back_without_missing_a_cycle(domain, tmp_path):
    graph = start(
        domain, tmp_path, trajectory="three", allocation_strategy="ga", lockstep_autostart="false"
    )
    probe = Probe()
    try:
        assert probe.start_lockstep(120), "graph did not start"
        assert probe.spin_until(lambda: len(probe.axis) > 100, 60, graph), "graph did not run"
        graph.processes["mu_allocator"].send_signal(signal.SIGKILL)
        killed_step = max(m.step_index for _, m in probe.axis)
        assert probe.spin_until(lambda: probe.mode() == ControllerState.MODE_FINISHED, 180), (
            f"did not finish: {probe.states[-1][1] if probe.states else None}"
        )
        probe.spin_until(lambda: False, 0.3)
        steps = sorted({m.step_index for _, m in probe.axis})
        assert steps == list(range(500)), "a cycle was missed"
        # Steps well after the kill (a few may still have been answered on their way): all
        # fallback.
        late = [m for _, m in probe.axis if m.step_index > killed_step + 20]
        assert late and all(
            m.allocation_source == AxisCommand.ALLOCATION_FALLBACK
            and (m.mu_x, m.mu_y) == (1.0, 1.0)
            for m in late
        )
        assert probe.spin_until(
            lambda: (
                int(probe.diagnostics.get("hmt: ik_splitter", {}).get("allocation_fallbacks", "0"))
                > 0
            ),
            3,
        )
    finally:
        probe.destroy_node()
        graph.stop()


def _bad_reference(kind: str) -> TaskSpaceReference:
    msg = TaskSpaceReference(step_index=3, total_steps=501, trajectory="bad")
    msg.pose.z = 280.0
    if kind == "nan":
        msg.pose.x = math.nan
    elif kind == "range":
        msg.pose.z = 1000.0
    elif kind == "step":
        msg.step_index = 9999
    return msg


def _bad_joint_state(kind: str) -> JointState:
    msg = JointState(name=[f"leg_{i}" for i in range(1, 7)] + ["base_x", "base_y"])
    msg.position = [0.28] * 6 + [0.0, 0.0]
    if kind == "nan":
        msg.position[2] = math.nan
    elif kind == "length":
        msg.position = [0.28] * 5
    elif kind == "range":
        msg.position[0] = 0.5
    elif kind == "names":
        msg.name = ["a"] * 8
    msg.header.stamp.sec = 0
    msg.header.stamp.nanosec = 20_000_000 * 5
    return msg


def _bad_motion(kind: str) -> MotionCommand:
    msg = MotionCommand(step_index=7)
    msg.platform_pose.z = 265.0
    if kind == "nan":
        msg.delta_pose.x = math.nan
    elif kind == "range":
        msg.delta_pose.alpha = 1e9
    return msg


def _bad_axis(kind: str) -> AxisCommand:
    msg = AxisCommand(step_index=7)
    if kind == "nan":
        msg.leg_command[3] = math.inf
    elif kind == "range":
        msg.base_command[1] = 1e7
    return msg


def test_malformed_messages_on_every_input_are_rejected_and_the_graph_keeps_running(
    domain, tmp_path
):
    graph = start(
        domain, tmp_path, trajectory="one", clock_mode="realtime", allocation_strategy="fixed"
    )
    probe = Probe()
    pubs = {
        "reference": probe.create_publisher(TaskSpaceReference, TOPIC_REFERENCE, STREAM_QOS),
        "joint_states": probe.create_publisher(JointState, TOPIC_JOINT_STATES, STREAM_QOS),
        "motion": probe.create_publisher(MotionCommand, TOPIC_MOTION_COMMAND, STREAM_QOS),
        "axis": probe.create_publisher(AxisCommand, TOPIC_AXIS_COMMAND, STREAM_QOS),
    }
    try:
        assert probe.spin_until(lambda: len(probe.states) > 20, 60, graph), "graph did not start"
        bad = (
            [("reference", _bad_reference(k)) for k in ("nan", "range", "step")]
            + [("joint_states", _bad_joint_state(k)) for k in ("nan", "length", "range", "names")]
            + [("motion", _bad_motion(k)) for k in ("nan", "range")]
            + [("axis", _bad_axis(k)) for k in ("nan", "range")]
        )
        for topic, msg in bad:
            pubs[topic].publish(msg)
            rclpy.spin_once(probe, timeout_sec=0.02)
        n_before = len(probe.states)
        assert probe.spin_until(lambda: len(probe.states) > n_before + 50, 30, graph)
        assert probe.mode() == ControllerState.MODE_RUNNING
        assert probe.spin_until(
            lambda: (
                int(probe.diagnostics.get("hmt: ccpm_controller", {}).get("inputs_rejected", "0"))
                >= 7
                and int(probe.diagnostics.get("hmt: ik_splitter", {}).get("commands_refused", "0"))
                >= 2
                and int(
                    probe.diagnostics.get("hmt: pci8134_sim", {}).get("commands_rejected", "0")
                )
                >= 2
            ),
            5,
        ), probe.diagnostics
        # No axis command the graph sent exceeded the splitter's limits, none is non-finite
        # (the probe also hears its own injected messages: those carry a zero stamp).
        for _, m in probe.axis:
            if m.header.stamp.sec == 0:
                continue
            values = list(m.leg_command) + list(m.base_command)
            assert all(math.isfinite(v) and abs(v) <= 5000.0 for v in values)
        # The scales never left the stroke.
        for _, m in probe.readings:
            if m.header.stamp.sec == 0:
                continue
            assert all(0.258 <= p <= 0.308 for p in m.position[:6])
    finally:
        probe.destroy_node()
        graph.stop()


def test_flooding_an_input_at_ten_times_its_rate_neither_crashes_nor_backs_up(domain, tmp_path):
    graph = start(
        domain, tmp_path, trajectory="one", clock_mode="realtime", allocation_strategy="fixed"
    )
    probe = Probe()
    flood = probe.create_publisher(TaskSpaceReference, TOPIC_REFERENCE, STREAM_QOS)
    try:
        assert probe.spin_until(lambda: len(probe.states) > 20, 60, graph), "graph did not start"
        sent, start_t = 0, time.monotonic()
        for tick in range(150):  # 10 messages per 20 ms period: 10 x the reference's rate, 3 s
            for _ in range(10):
                flood.publish(_bad_reference("range"))
                sent += 1
            while time.monotonic() < start_t + (tick + 1) * PERIOD_S:
                rclpy.spin_once(probe, timeout_sec=0.002)
        rate_hz = sent / (time.monotonic() - start_t)
        n_states = len(probe.states)
        assert probe.spin_until(lambda: len(probe.states) > n_states + 25, 10, graph)
        lag = time.monotonic() - probe.states[-1][0]
        assert lag < 0.5, "the controller fell behind"
        assert probe.mode() == ControllerState.MODE_RUNNING, probe.states[-1][1].hold_reason
        assert rate_hz >= 400.0, rate_hz  # ~500 Hz unless the machine stalls the test itself
    finally:
        probe.destroy_node()
        graph.stop()


def test_estop_holds_and_reset_resumes_from_the_actual_pose_without_a_jump(domain, tmp_path):
    graph = start(
        domain, tmp_path, trajectory="one", clock_mode="realtime", allocation_strategy="fixed"
    )
    probe = Probe()
    estop = probe.create_client(Trigger, SERVICE_ESTOP)
    reset = probe.create_client(Trigger, SERVICE_RESET)
    estop_topic = probe.create_publisher(Bool, TOPIC_ESTOP, LOOP_QOS)

    def call(client):
        assert client.wait_for_service(timeout_sec=10)
        future = client.call_async(Trigger.Request())
        assert probe.spin_until(future.done, 10)
        return future.result()

    try:
        # States may arrive as transient-local history; wait for live motion commands too.
        assert probe.spin_until(
            lambda: len(probe.states) > 60 and len(probe.motion) > 40, 60, graph
        ), "graph did not start"
        not_held = call(reset)
        assert not not_held.success and "not in HOLD" in not_held.message
        assert call(estop).success
        assert probe.spin_until(lambda: probe.mode() == ControllerState.MODE_HOLD, 5)
        held_at = time.monotonic()
        assert probe.states[-1][1].hold_reason == "e-stop (service)"
        probe.spin_until(lambda: False, 1.0)  # held for a second while the path's time runs on
        moving = [
            m for t, m in probe.motion if t > held_at + 0.1 and vector_to_array(m.delta_pose).any()
        ]
        assert not moving, "motion commands while held"
        before = probe.states[-1][1]
        resumed = call(reset)
        assert resumed.success, resumed.message
        resumed_at = time.monotonic()
        assert probe.spin_until(
            lambda: len([1 for t, _ in probe.states if t > resumed_at]) > 75, 10, graph
        )
        after = [m for t, m in probe.states if t > resumed_at]
        assert all(m.mode == ControllerState.MODE_RUNNING for m in after)
        # No jump: the first commands after the reset are of the size of those while tracking.
        tracking = [
            np.abs(vector_to_array(m.delta_pose)).max()
            for t, m in probe.motion
            if t < held_at - 0.1
        ][-50:]
        first = [
            np.abs(vector_to_array(m.delta_pose)).max() for t, m in probe.motion if t > resumed_at
        ][:10]
        assert max(first) <= 3 * max(tracking) + 1.0, (max(first), max(tracking))
        # The reference picks up where the machine is: the first error after the reset is small.
        first_state = after[0]
        error = (
            vector_to_array(first_state.reference_pose)[:3]
            - vector_to_array(first_state.actual_pose)[:3]
        )
        assert np.linalg.norm(error) < 0.5, error
        assert vector_to_array(first_state.actual_pose)[2] == pytest.approx(
            vector_to_array(before.actual_pose)[2], abs=1.0
        )
        # The e-stop topic holds too.
        estop_topic.publish(Bool(data=True))
        assert probe.spin_until(lambda: probe.mode() == ControllerState.MODE_HOLD, 5)
        assert probe.states[-1][1].hold_reason == "e-stop (topic)"
    finally:
        probe.destroy_node()
        graph.stop()


def test_the_card_driver_enforces_its_own_soft_limits(domain, tmp_path):
    """Commands that would drive the legs past the stroke end are stopped by the driver itself,
    with no splitter in between (as a card would)."""
    from hybrid_mt_bringup.runner import NodeSpec
    from hybrid_mt_control.kinematics import PlatformGeometry, inverse_kinematics

    geometry = PlatformGeometry()
    pose = geometry.home_pose()
    pose[2] += 25.0  # legs start about 2 mm below the 308 mm stroke end
    start_legs = inverse_kinematics(pose, geometry)
    assert 305.0 < start_legs.max() < 307.0
    spec = NodeSpec(
        "hybrid_mt_sim",
        "pci8134_sim",
        "pci8134_sim",
        params=[
            ("clock_mode", "lockstep"),
            ("start_trajectory", "''"),
            ("initial_platform_pose", "[" + ",".join(f"{v:.9f}" for v in pose) + "]"),
        ],
    )
    graph = Graph([spec], env=domain, log_dir=tmp_path / "logs").start()
    probe = Probe()
    pub = probe.create_publisher(AxisCommand, TOPIC_AXIS_COMMAND, STREAM_QOS)
    try:
        for step in range(60):
            assert probe.spin_until(
                lambda: any(
                    m.header.stamp.nanosec + m.header.stamp.sec * 10**9 == step * 20_000_000
                    for _, m in probe.readings[-3:]
                ),
                30,
                graph,
            ), f"no readings for step {step}"
            cmd = AxisCommand(step_index=step, leg_command=[300.0] * 6, base_command=[0.0, 0.0])
            cmd.header.frame_id = "hmt_base"
            pub.publish(cmd)
        probe.spin_until(lambda: False, 0.3)
        legs_mm = np.array([m.position[:6] for _, m in probe.readings]) * 1e3
        assert legs_mm.max() <= geometry.stroke_max_mm, legs_mm.max()
        assert legs_mm.max() > start_legs.max()  # it did move outward until the limit
        assert probe.spin_until(
            lambda: (
                int(probe.diagnostics.get("hmt: pci8134_sim", {}).get("soft_limit_stops", "0")) > 0
            ),
            3,
        )
    finally:
        probe.destroy_node()
        graph.stop()


def test_a_command_beyond_the_splitters_limits_becomes_a_stop_not_silence(domain, tmp_path):
    """A motion command the splitter must refuse (beyond its per-period speed limit) is not
    sent, and neither is nothing: that period's axis command stops every axis, marked ``stop``,
    so the card does not go on with the previous command; commands within the limits pass."""
    from hybrid_mt_bringup.runner import NodeSpec
    from hybrid_mt_control.graph_interface import FRAME_BASE, array_to_vector
    from hybrid_mt_control.kinematics import PlatformGeometry

    spec = NodeSpec(
        "hybrid_mt_control",
        "ik_splitter",
        "ik_splitter",
        params=[("use_allocation", "false"), ("max_base_command", "600.0")],
    )
    graph = Graph([spec], env=domain, log_dir=tmp_path / "logs").start()
    probe = Probe()
    pub = probe.create_publisher(MotionCommand, TOPIC_MOTION_COMMAND, STREAM_QOS)
    home = PlatformGeometry().home_pose()

    def command(step: int, dx_mm: float) -> MotionCommand:
        # A wound-up controller: the planned increment is small, the command is not.
        msg = MotionCommand(
            step_index=step,
            delta_pose=array_to_vector([dx_mm, 0, 0, 0, 0, 0]),
            reference_increment=array_to_vector([0.05, 0, 0, 0, 0, 0]),
            platform_pose=array_to_vector(home),
        )
        msg.header.frame_id = FRAME_BASE
        msg.header.stamp.nanosec = step * 20_000_000  # each period after the last
        return msg

    try:
        assert probe.spin_until(
            lambda: (
                pub.get_subscription_count() > 0 and probe.count_publishers(TOPIC_AXIS_COMMAND) > 0
            ),
            30,
            graph,
        ), "no splitter"
        sent = {
            0: 0.05,
            1: 1000.0,
            2: 0.05,
        }  # mm in a period (with mu = 1, base units); 1000 > 600
        for step, dx in sent.items():
            # Re-sent until answered (the splitter answers a repeat with what it sent), so a
            # sample lost while the probe's subscription is still matching does not matter.
            assert probe.spin_until(
                lambda: (
                    pub.publish(command(step, dx))
                    or any(m.step_index == step for _, m in probe.axis)
                ),
                10,
                graph,
            ), f"no axis command for step {step}"
        axis = {m.step_index: m for _, m in probe.axis}
        assert not axis[0].stop and not axis[2].stop
        assert abs(axis[0].base_command[0]) > 0.0  # with mu = (1, 1) the base takes x
        assert axis[1].stop
        assert list(axis[1].leg_command) == [0.0] * 6 and list(axis[1].base_command) == [0.0, 0.0]
        assert probe.spin_until(
            lambda: (
                int(probe.diagnostics.get("hmt: ik_splitter", {}).get("stop_commands", "0")) == 1
            ),
            3,
        ), probe.diagnostics
        assert "beyond limit" in (tmp_path / "logs" / "ik_splitter.log").read_text()
    finally:
        probe.destroy_node()
        graph.stop()


def test_the_sim_driver_counts_instants_whose_command_missed_the_period(domain, tmp_path):
    """Realtime: an instant whose command has not come by the next instant's readings is an
    overrun (``commands_overrun``, and late too); answered instants are not."""
    from hybrid_mt_bringup.runner import NodeSpec

    spec = NodeSpec(
        "hybrid_mt_sim", "pci8134_sim", "pci8134_sim", params=[("clock_mode", "realtime")]
    )
    graph = Graph([spec], env=domain, log_dir=tmp_path / "logs").start()
    probe = Probe()
    pub = probe.create_publisher(AxisCommand, TOPIC_AXIS_COMMAND, STREAM_QOS)
    answered: set = set()

    def counters():
        d = probe.diagnostics.get("hmt: pci8134_sim", {})
        return int(d.get("commands_overrun", "-1")), int(d.get("commands_late", "-1"))

    def answer_latest() -> bool:  # the zero command computed from the latest readings
        if probe.readings:
            stamp = probe.readings[-1][1].header.stamp
            key = (stamp.sec, stamp.nanosec)
            if key not in answered:
                answered.add(key)
                cmd = AxisCommand(leg_command=[0.0] * 6, base_command=[0.0] * 2)
                cmd.header.stamp = stamp
                cmd.header.frame_id = "hmt_base"
                pub.publish(cmd)
        return False

    try:
        assert probe.spin_until(
            lambda: pub.get_subscription_count() > 0 and len(probe.readings) > 5, 30, graph
        )
        probe.spin_until(answer_latest, 1.5)  # answering every instant
        assert probe.spin_until(lambda: counters()[0] >= 0, 3), probe.diagnostics
        before = probe.diagnostics["hmt: pci8134_sim"]
        probe.spin_until(lambda: False, 0.2)  # ten instants unanswered
        probe.spin_until(answer_latest, 2.5)  # answering again, long enough for a new status
        overruns, late = counters()
        assert overruns >= int(before["commands_overrun"]) + 7, (before, probe.diagnostics)
        assert late >= int(before["commands_late"]) + 7
    finally:
        probe.destroy_node()
        graph.stop()
