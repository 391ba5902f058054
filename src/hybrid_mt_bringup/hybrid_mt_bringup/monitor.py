"""Watch a running graph: collect the controller's states, motion and axis commands per step,
and wait until the controller reports FINISHED (or HOLD, or a node dies).

Used by the runner (--until-finished), the demo and the graph tests. The collected histories are
arrays indexed by step, so a run of the graph can be compared with the in-process simulator.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node

from hybrid_mt_control.graph_interface import (
    OBSERVER_QOS,
    TOPIC_AXIS_COMMAND,
    TOPIC_CONTROLLER_STATE,
    TOPIC_MOTION_COMMAND,
    make_executor,
    vector_to_array,
)
from hybrid_mt_msgs.msg import AxisCommand, ControllerState, MotionCommand

MODE_NAMES = {
    ControllerState.MODE_IDLE: "IDLE",
    ControllerState.MODE_RUNNING: "RUNNING",
    ControllerState.MODE_HOLD: "HOLD",
    ControllerState.MODE_FINISHED: "FINISHED",
}


@dataclass
class RunRecord:
    """What the monitor saw, by step index."""

    states: dict[int, ControllerState] = field(default_factory=dict)
    motion: dict[int, MotionCommand] = field(default_factory=dict)
    axis: dict[int, AxisCommand] = field(default_factory=dict)
    finished: bool = False
    held: bool = False
    hold_reason: str = ""
    dead: dict = field(default_factory=dict)
    wall_time_s: float = 0.0
    #: Wall times (monotonic, s) at which the first and the last controller state arrived.
    first_state_at: float = 0.0
    last_state_at: float = 0.0
    #: The latest /diagnostics status of each node: name -> (level, message, key -> value),
    #: and when it arrived (monotonic, s).
    diagnostics: dict[str, tuple[int, str, dict[str, str]]] = field(default_factory=dict)
    diagnostics_at: dict[str, float] = field(default_factory=dict)

    def speed_vs_realtime(self, period_s: float = 0.02) -> float:
        """Machine time covered per wall second between the first and the last state."""
        span = self.last_state_at - self.first_state_at
        return (
            (len(self.states) - 1) * period_s / span if span > 0 and len(self.states) > 1 else 0.0
        )

    @property
    def last(self) -> ControllerState | None:
        return self.states[max(self.states)] if self.states else None

    def tool_pose(self) -> np.ndarray:
        return np.array([vector_to_array(self.states[n].actual_pose) for n in sorted(self.states)])

    def platform_pose(self) -> np.ndarray:
        return np.array(
            [vector_to_array(self.states[n].platform_pose) for n in sorted(self.states)]
        )

    def contour_errors(self) -> tuple[np.ndarray, np.ndarray]:
        steps = sorted(self.motion)
        pos = np.array(
            [
                [
                    self.motion[n].position_contour_error.x,
                    self.motion[n].position_contour_error.y,
                    self.motion[n].position_contour_error.z,
                ]
                for n in steps
            ]
        )
        ori = np.array(
            [
                [
                    self.motion[n].orientation_contour_error.x,
                    self.motion[n].orientation_contour_error.y,
                    self.motion[n].orientation_contour_error.z,
                ]
                for n in steps
            ]
        )
        return pos, ori

    def mu(self) -> np.ndarray:
        return np.array([[self.axis[n].mu_x, self.axis[n].mu_y] for n in sorted(self.axis)])

    def summary(self) -> str:
        last = self.last
        if last is None:
            return "no controller state received" + (f"; dead: {self.dead}" if self.dead else "")
        outcome = (
            "FINISHED"
            if self.finished
            else ("HOLD: " + self.hold_reason if self.held else MODE_NAMES.get(last.mode, "?"))
        )
        text = (
            f"{outcome} at step {last.step_index} after {self.wall_time_s:.2f} s "
            f"({self.speed_vs_realtime():.1f}x real time once running): "
            f"IAE {last.iae_position_mm:.4f} mm / {last.iae_orientation_rad:.5f} rad, "
            f"Er,max {last.er_max_position_mm:.4f} mm / {last.er_max_orientation_rad:.5f} rad"
        )
        return text + (f"; dead: {self.dead}" if self.dead else "")


def _count(values: dict[str, str], key: str) -> int:
    try:
        return int(values.get(key, "0"))
    except ValueError:
        return 0


def run_summary(record: RunRecord) -> list[str]:
    """What went wrong in a run, a line per node, from the nodes' last /diagnostics: HOLDs and
    their reasons, refused and limit-stopped commands, late and overrun commands, allocation
    fallbacks, rejected inputs. Empty when no node reported."""
    lines = []
    diag = {name.removeprefix("hmt: "): entry for name, entry in record.diagnostics.items()}
    if "ccpm_controller" in diag:
        _, message, values = diag["ccpm_controller"]
        holds = _count(values, "holds")
        text = f"controller: {holds} HOLD(s)"
        if record.held and record.hold_reason:
            text += f" (last: {record.hold_reason})"
        text += f", {_count(values, 'inputs_rejected')} input(s) rejected"
        lines.append(text)
    if "ik_splitter" in diag:
        _, message, values = diag["ik_splitter"]
        text = (
            f"splitter: {_count(values, 'commands_refused')} command(s) refused, "
            f"{_count(values, 'stop_commands')} stop(s), "
            f"{_count(values, 'allocation_fallbacks')} allocation fallback(s), "
            f"{_count(values, 'breaker_trips')} breaker trip(s)"
        )
        if _count(values, "commands_refused") and message != "ok":
            text += f" (last: {message})"
        lines.append(text)
    driver = [name for name in diag if name not in ("ccpm_controller", "ik_splitter")]
    for name in driver:
        _, message, values = diag[name]
        if "commands_late" not in values:
            continue
        text = (
            f"driver {name}: {_count(values, 'commands_late')} late, "
            f"{_count(values, 'commands_overrun')} overrun, "
            f"{_count(values, 'command_timeouts')} timed out, "
            f"{_count(values, 'soft_limit_stops')} soft-limit stop(s), "
            f"{_count(values, 'commands_rejected')} rejected"
        )
        reasons = [
            r for r in (values.get("last_soft_limit_stop"), values.get("last_rejection")) if r
        ]
        if reasons:
            text += f" (last: {'; '.join(reasons)})"
        lines.append(text)
    return lines


class GraphMonitor(Node):
    """Subscribes the controller's states and, with ``record_commands``, the motion and axis
    commands (contour errors, mu). Without them the monitor is a lighter observer: two fewer
    subscribers on the loop's critical topics, and one message a step to take instead of three
    (what a speed measurement wants; the full monitor cost the graph about 0.3x in lockstep)."""

    def __init__(self, record: RunRecord, record_commands: bool = True):
        super().__init__("hmt_monitor")
        self.record = record
        self.create_subscription(
            ControllerState, TOPIC_CONTROLLER_STATE, self.on_state, OBSERVER_QOS
        )
        if record_commands:
            self.create_subscription(
                MotionCommand,
                TOPIC_MOTION_COMMAND,
                lambda m: record.motion.__setitem__(m.step_index, m),
                OBSERVER_QOS,
            )
            self.create_subscription(
                AxisCommand,
                TOPIC_AXIS_COMMAND,
                lambda m: record.axis.__setitem__(m.step_index, m),
                OBSERVER_QOS,
            )
        self.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, 50)

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        now = time.monotonic()
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            self.record.diagnostics[status.name] = (status.level[0], status.message, values)
            self.record.diagnostics_at[status.name] = now

    def on_state(self, msg: ControllerState) -> None:
        now = time.monotonic()
        if not self.record.states:
            self.record.first_state_at = now
        self.record.last_state_at = now
        self.record.states[msg.step_index] = msg
        if msg.mode == ControllerState.MODE_FINISHED:
            self.record.finished = True
        elif msg.mode == ControllerState.MODE_HOLD:
            self.record.held = True
            self.record.hold_reason = msg.hold_reason


#: How long wait_until_finished waits at the end for the nodes' last /diagnostics, s.
DIAGNOSTICS_SETTLE_S = 1.2

#: How long start_lockstep_run waits for the driver's answer before it asks again, s.
START_RETRY_S = 1.0


def start_lockstep_run(node, executor, timeout_s: float = 60.0, abort=None) -> bool:
    """Once ``node`` (spun by ``executor``) has found the publishers it records, call the
    driver's /hmt/start; True when the driver answered that the run started. ``abort``: a
    callable, checked every spin; a true answer gives up at once (the runner's graph.dead)."""
    from std_srvs.srv import Trigger

    from hybrid_mt_control.graph_interface import SERVICE_START

    client = node.create_client(Trigger, SERVICE_START)
    deadline = time.monotonic() + timeout_s
    topics = (TOPIC_CONTROLLER_STATE, TOPIC_MOTION_COMMAND, TOPIC_AXIS_COMMAND)
    try:
        while time.monotonic() < deadline and not (
            client.service_is_ready() and all(node.count_publishers(t) > 0 for t in topics)
        ):
            executor.spin_once(timeout_sec=0.05)
            if abort is not None and abort():
                return False
        # Asked again every START_RETRY_S until answered: Fast DDS drops a service's answer
        # whose response path is not matched yet (the splitter retries for the same reason), and
        # /hmt/start is idempotent (an answer to a repeat says "already running", success true).
        # A single call once waited out its whole timeout here (seen in a fresh-clone run).
        future = None
        while time.monotonic() < deadline:
            if future is not None:
                client.remove_pending_request(future)
            future = client.call_async(Trigger.Request())
            asked_at = time.monotonic()
            while time.monotonic() < min(deadline, asked_at + START_RETRY_S):
                executor.spin_once(timeout_sec=0.05)
                if abort is not None and abort():
                    return False
                if future.done():
                    result = future.result()
                    return result is not None and result.success
        return False
    finally:
        node.destroy_client(client)


def wait_until_finished(
    graph,
    timeout_s: float,
    stop: dict | None = None,
    start=None,
    start_lockstep: bool = False,
    record_commands: bool = True,
    await_diagnostics: bool = False,
) -> RunRecord:
    """Spin a monitor until the controller finishes or holds, a node dies, or time runs out.

    ``graph`` needs a ``dead()`` method (runner.Graph). Pass ``start`` (e.g. ``graph.start``) to
    have the graph started once the monitor's subscriptions exist, so that it sees a lockstep
    run from its first sample; a graph started earlier is still seen from up to 100 samples back
    (the streams are transient-local). With ``start_lockstep`` (a lockstep graph launched with
    lockstep_autostart:=false) the monitor starts the run itself through /hmt/start once it has
    found every publisher it records, so no sample can be missed however slow discovery is.
    ``record_commands=False`` records the controller's states only (GraphMonitor).
    ``await_diagnostics``: at the end, wait for one more /diagnostics report from every node
    that reported (run_summary's figures then cover the whole run).
    """
    own_context = not rclpy.ok()
    if own_context:
        rclpy.init(args=[])  # not sys.argv: those are the runner's own arguments
    record = RunRecord()
    node = GraphMonitor(record, record_commands)
    executor = make_executor()  # the C++ events executor keeps up with a lockstep graph
    executor.add_node(node)
    if start is not None:
        settle = time.monotonic()
        while time.monotonic() - settle < 0.3:  # announce the subscriptions first
            executor.spin_once(timeout_sec=0.02)
        start()
    if start_lockstep:
        start_lockstep_run(node, executor, abort=graph.dead)
    started = time.monotonic()
    try:
        while time.monotonic() - started < timeout_s:
            executor.spin_once(timeout_sec=0.05)
            if record.finished or record.held or (stop or {}).get("now"):
                break
            dead = graph.dead()
            if dead:
                record.dead = dead
                break
        # Let the last messages of the final step arrive, and (for run_summary) one more
        # report from each node that reports, at most a heartbeat (1 s) later.
        settle = time.monotonic()
        while time.monotonic() - settle < 0.2 or (
            await_diagnostics
            and time.monotonic() - settle < DIAGNOSTICS_SETTLE_S
            and not record.dead
            and any(at < settle for at in record.diagnostics_at.values())
        ):
            executor.spin_once(timeout_sec=0.02)
    finally:
        record.wall_time_s = time.monotonic() - started
        executor.shutdown()  # an executor left alive keeps the context's handles
        node.destroy_node()
        if own_context:
            rclpy.try_shutdown()
    return record
