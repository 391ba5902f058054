"""`ros2 run hybrid_mt_sim pci8134_sim`: the simulated PCI-8134 card and 1 um optical scales.

A thin shell over hybrid_mt_sim.card / plants / scales (the same functions the in-process
closed-loop simulator calls) and hybrid_mt_sim.driver_policy (soft limits, command window,
watchdog, lockstep step check). It implements the card-driver contract of
docs/card-driver-contract.md:

* subscribes /hmt/axis_command (hybrid_mt_msgs/AxisCommand): the 8 axis commands of a period;
* publishes /hmt/joint_states (sensor_msgs/JointState): names leg_1..leg_6, base_x, base_y;
  position = scale reading in metres (whole micrometre counts); stamp = the reading's instant;
* publishes /diagnostics (diagnostic_msgs/DiagnosticArray) once per second of machine time.

Clock modes (parameter ``clock_mode``):
* ``realtime``: a wall timer at the simulation step (10 ms) ticks the card and the plants. At
  each control instant (every 20 ms) the scales are published and the tick of that instant
  waits up to ``command_wait_s`` of wall time for the command computed from those readings
  (recognised by carrying their stamp), as a servo cycle gives the controller a compute window;
  a command that misses the window is still taken (last write wins) but acts one card cycle
  later, and is counted as late in /diagnostics (``commands_late``). An instant whose command has
  not come by the next instant's readings (or never comes) is an overrun of the control period
  (``commands_overrun``).
* ``lockstep``: the node owns /clock. It publishes the readings of instant n with /clock = nT,
  then waits for the axis command of step n, submits it, advances the plants one control
  period and publishes instant n + 1. While it waits it re-sends instant n every
  ``lockstep_resend_s`` of wall time, so a sample lost while the graph starts up is recovered.

The driver enforces its own limits, as a card would, independently of the splitter: a command
with a non-finite value, the wrong step, or an axis beyond ``max_command`` is rejected (logged,
counted in /diagnostics) and the card keeps its previous command.

Command watchdog (realtime only, parameter ``command_timeout_s``, 0 disables it): when no command
has been accepted for that long (wall time) since the last accepted one, the node writes a zero
command to the card, as a real driver must (the card then latches zero at its next boundary); it
logs this, counts it in /diagnostics (``command_timeouts``) and re-arms on the next accepted
command. In lockstep, time does not advance without a command, so there is nothing to time out.
"""

from __future__ import annotations

import sys
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from hybrid_mt_control.graph_interface import (
    CLOCK_QOS,
    FRAME_BASE,
    JOINT_NAMES,
    LOOP_QOS,
    SERVICE_START,
    STREAM_QOS,
    TOPIC_AXIS_COMMAND,
    TOPIC_JOINT_STATES,
    LogThrottle,
    diagnostic_array,
    machine_stamp,
    run_node,
    step_to_stamp,
)
from hybrid_mt_control.input_gate import StampOrder, cdr_header
from hybrid_mt_control.kinematics import PlatformGeometry, inverse_kinematics
from hybrid_mt_control.machine import load_machine
from hybrid_mt_control.node_parameters import declare_parameters, declared_machine_file
from hybrid_mt_control.trajectories import TrajectoryError, start_pose_refusal
from hybrid_mt_control.trajectory_loading import load_trajectory
from hybrid_mt_control.validation import frame_refusal, validate_axis_command
from hybrid_mt_msgs.msg import AxisCommand
from hybrid_mt_sim.card import CardTiming, card_submit, card_tick, initial_card_state
from hybrid_mt_sim.driver_policy import (
    CommandWatchdog,
    CommandWindow,
    SoftLimits,
    lockstep_step_refusal,
)
from hybrid_mt_sim.node_cli import PCI8134_SIM
from hybrid_mt_sim.plants import DiscretePlantBank
from hybrid_mt_sim.scales import OpticalScales


def start_axes(
    trajectory: str, platform_pose, base_xy_mm, geometry: PlatformGeometry, machine=None
):
    """(leg lengths [6], base xy [2]) where the machine starts: at a trajectory's first sample
    (platform centred under the tool, the base carrying x-y; a part program planned within
    ``machine``), or at the given pose."""
    if trajectory:
        source = load_trajectory(trajectory, machine=machine)
        pose = source.pose[0].copy()
        base = pose[:2].copy()
        pose[:2] = 0.0
    else:
        pose, base = np.asarray(platform_pose, float), np.asarray(base_xy_mm, float)
    return inverse_kinematics(pose, geometry), base


class Pci8134Sim(Node):
    spec = PCI8134_SIM  # the parameter table (node_cli)

    def __init__(self):
        super().__init__("pci8134_sim")
        # The table in node_cli is the one source of this node's parameters (and of --help).
        machine = load_machine(declared_machine_file(self, self.spec))
        geometry = machine.geometry
        values = declare_parameters(
            self,
            self.spec,
            machine,
            defaults={"initial_platform_pose": geometry.home_pose().tolist()},
        )
        self.clock_mode = values["clock_mode"]
        period = values["control_period_s"]
        cycle = values["card_cycle_s"]
        resolution = values["scale_resolution_mm"]
        self.max_command = values["max_command"]
        trajectory = values["start_trajectory"]
        pose = values["initial_platform_pose"]
        base = values["initial_base_xy_mm"]
        self.resend_s = values["lockstep_resend_s"]
        leg_limits_mm = (geometry.stroke_min_mm, geometry.stroke_max_mm)
        self.base_travel_mm = values["base_travel_mm"]
        self.soft_margin_mm = values["soft_limit_margin_mm"]
        self.started = values["lockstep_autostart"]
        self.command_wait_s = values["command_wait_s"]
        self.command_timeout_s = values["command_timeout_s"]
        if not trajectory:
            why = start_pose_refusal(pose, geometry)
            if why:
                raise ValueError(f"parameter initial_platform_pose = {list(pose)}: {why}")
        try:
            legs0, base0 = start_axes(trajectory, pose, base, geometry, machine)
        except TrajectoryError as error:
            raise ValueError(f"parameter start_trajectory = {trajectory!r}: {error}") from None

        self.timing = CardTiming(control_period_s=period, card_cycle_s=cycle)
        self.bank = DiscretePlantBank.from_paper(self.timing.sim_step_s)
        self.scales = OpticalScales.for_machine(legs0, base0, resolution)
        self.resolution_m = resolution * 1e-3
        self.plant_state = self.bank.initial_state(1)
        self.card = initial_card_state(1, len(JOINT_NAMES))
        self.displacement = np.zeros((1, len(JOINT_NAMES)))
        self.soft_limits = SoftLimits(
            self.bank,
            self.timing,
            self.scales.zero_offsets_mm,
            leg_limits_mm,
            self.base_travel_mm,
            self.soft_margin_mm,
        )
        self.window = CommandWindow()
        self.watchdog = CommandWatchdog(self.command_timeout_s)
        # Compile (or load from numba's cache) the plant and scale kernels before the first cycle.
        self.bank.step(self.plant_state, np.zeros_like(self.displacement))
        self.scales.read_mm(self.displacement)
        card_tick(self.card, self.timing, 0)  # the latch kernel too (the result is discarded)
        self.soft_limits.apply(
            np.zeros_like(self.displacement), self.plant_state, self.displacement, 0
        )
        self.sim_step = 0  # simulation steps done (integer time)
        self.control_step = 0  # instant whose readings were published last
        self.rejected = 0
        self.accepted = 0
        self.last_reject = ""
        self.last_limit_stop = ""
        # Realtime: a command of an instant before the last accepted one is stale (a replay).
        self.command_order = StampOrder(repeat_ok=True)
        self.reported = None  # (level, timed out) last published on /diagnostics

        self.log = LogThrottle(self.get_logger())
        self.joint_pub = self.create_publisher(JointState, TOPIC_JOINT_STATES, STREAM_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # Raw: a replayed command is dropped on its header, before it is decoded.
        self.create_subscription(
            AxisCommand, TOPIC_AXIS_COMMAND, self.on_command, LOOP_QOS, raw=True
        )
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        if self.clock_mode == "lockstep":
            self.clock_pub = self.create_publisher(ClockMsg, "/clock", CLOCK_QOS)
            self.create_timer(self.resend_s, self.publish_instant, clock=wall)
            if self.started:
                self.publish_instant()
            else:
                self.create_service(Trigger, SERVICE_START, self.on_start)
        else:
            if self.command_wait_s >= self.timing.sim_step_s:
                raise ValueError(
                    f"command_wait_s {self.command_wait_s} s must be shorter than "
                    f"the simulation step {self.timing.sim_step_s} s"
                )
            # The card's clock is its own thread, as a card's is its own hardware: commands (a
            # flood of them too) are taken on the executor's thread and cannot stretch it. The
            # lock orders the two; the GIL is handed over within 0.5 ms, not the default 5 ms.
            sys.setswitchinterval(0.0005)
            self.lock = threading.RLock()
            self.wait_deadline: float | None = None  # the open window's, monotonic s
            self.command_in_s = 0.0  # monotonic s the latest axis command came
            self.stopping = threading.Event()
            self.clock_thread = threading.Thread(
                target=self.run_card_clock, name="card_clock", daemon=True
            )
            self.clock_thread.start()
        self.create_timer(1.0, self.publish_diagnostics, clock=wall)
        self.get_logger().info(
            f"pci8134_sim ready: {self.clock_mode}, control "
            f"{period * 1e3:g} ms, card {cycle * 1e3:g} ms, sim step "
            f"{self.timing.sim_step_s * 1e3:g} ms"
        )

    # -- commands -------------------------------------------------------------------------------
    def validate(self, msg: AxisCommand) -> str:
        return validate_axis_command(msg.leg_command, msg.base_command, self.max_command)

    def reject(self, why: str) -> None:
        self.rejected += 1
        self.last_reject = why
        self.log("warning", "reject", lambda: f"rejected: {why}")
        self.report_if_changed()

    def on_command(self, raw: bytes) -> None:
        if self.clock_mode == "realtime":
            self.command_in_s = time.monotonic()  # as it came: the chain's latency ends here
            with self.lock:
                self.take_command(raw)
        else:
            self.take_command(raw)

    def take_command(self, raw: bytes) -> None:
        head = cdr_header(raw)
        if head is None:
            self.reject(f"{TOPIC_AXIS_COMMAND}: truncated message")
            return
        key, frame_id, step = head
        # Order first (a replayed command costs a comparison): in realtime a command of an
        # earlier instant than one already taken must not replace it (last write wins).
        why = self.command_order.refusal(key) if self.clock_mode == "realtime" else ""
        if why:
            why = f"{TOPIC_AXIS_COMMAND} step {step}: {why}"
        else:
            why = frame_refusal(TOPIC_AXIS_COMMAND, frame_id, FRAME_BASE)
        if not why:
            msg = deserialize_message(raw, AxisCommand)
            why = self.validate(msg)
        if self.clock_mode == "lockstep" and not why:
            why = lockstep_step_refusal(msg.step_index, self.control_step)
            if why is None:
                return  # a re-sent command for a step already done
        if why:
            self.reject(why)
            return
        self.command_order.taken(key)
        self.accepted += 1
        if self.accepted == 1:
            self.publish_diagnostics()  # at once: a controller's start handshake waits for it
        command = self.soft_limited(
            np.array([list(msg.leg_command) + list(msg.base_command)], dtype=float)
        )
        if self.clock_mode == "realtime":
            self.card = card_submit(self.card, command)
            timed_out = self.watchdog.timed_out
            self.watchdog.accepted(time.monotonic())
            if timed_out:
                self.report_if_changed()
            stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
            if self.window.command(stamp, self.command_in_s):
                self.finish_wait()
            return
        self.card = card_submit(self.card, command)
        for _ in range(self.timing.steps_per_control_period):
            self.step_plants()
        self.control_step += 1
        self.publish_instant()

    def soft_limited(self, command: np.ndarray) -> np.ndarray:
        """The command with the axes the card's soft limits stop zeroed (driver_policy)."""
        command, stopped = self.soft_limits.apply(
            command, self.plant_state, self.displacement, self.sim_step
        )
        if stopped.size:
            names = [JOINT_NAMES[i] for i in stopped]
            self.last_limit_stop = (
                f"step {self.control_step}: no outward command for {', '.join(names)}"
            )
            self.log(
                "warning", "soft", lambda: f"soft limit: no outward command for {', '.join(names)}"
            )
        return command

    # -- plants and scales ------------------------------------------------------------------------
    def step_plants(self) -> None:
        self.card, applied = card_tick(self.card, self.timing, self.sim_step)
        self.plant_state, self.displacement = self.bank.step(self.plant_state, applied)
        self.sim_step += 1

    def check_command_timeout(self) -> None:
        """Realtime watchdog: zero the card command once commands have stopped arriving."""
        self.card, silent_s = self.watchdog.check(time.monotonic(), self.card)
        if silent_s is not None:
            self.report_if_changed()
            self.get_logger().warning(
                f"no axis command accepted for {silent_s:.3f} s "
                f"(command_timeout_s {self.command_timeout_s:g}): "
                "zero command written to the card"
            )

    def run_card_clock(self) -> None:
        """Realtime: a tick every simulation step (a late one is not repeated: the next is on
        the grid, as an rcl timer's), and the command window's deadline in between."""
        step_s = self.timing.sim_step_s
        next_tick = time.monotonic() + step_s
        while not self.stopping.is_set():
            deadline = (
                next_tick if self.wait_deadline is None else min(next_tick, self.wait_deadline)
            )
            wait_s = deadline - time.monotonic()
            if wait_s > 0 and self.stopping.wait(wait_s):
                return
            with self.lock:
                now = time.monotonic()
                if self.wait_deadline is not None and now >= self.wait_deadline:
                    self.on_wait_expired()
                if now >= next_tick:
                    self.realtime_tick()
                    next_tick += step_s * (1 + int((now - next_tick) // step_s))

    def destroy_node(self):
        if self.clock_mode == "realtime":
            self.stopping.set()
            self.clock_thread.join(timeout=1.0)
        return super().destroy_node()

    def realtime_tick(self) -> None:
        self.check_command_timeout()
        if self.window.close_overdue():  # still open a whole tick later
            self.finish_wait()
        if self.sim_step % self.timing.steps_per_control_period == 0:
            self.control_step = self.sim_step // self.timing.steps_per_control_period
            stamp = self.get_clock().now().to_msg()
            self.window.open((stamp.sec, stamp.nanosec), time.monotonic())
            self.publish_readings(stamp)
            self.wait_deadline = time.monotonic() + self.command_wait_s
            self.window.deadline_s = self.wait_deadline
            return
        self.step_plants()

    def finish_wait(self) -> None:
        """Run the held tick of the current instant, its command window closed."""
        self.wait_deadline = None
        self.step_plants()

    def on_wait_expired(self) -> None:
        if self.window.expired():
            self.finish_wait()

    def on_start(self, _request, response):
        response.success = True
        response.message = "already running" if self.started else "started"
        if not self.started:
            self.started = True
            self.publish_instant()
        return response

    def publish_instant(self) -> None:
        """Lockstep: /clock = nT, then the scale readings of instant n."""
        if not self.started:
            return
        sec, nanosec = step_to_stamp(self.control_step, self.timing.control_period_s)
        clock = ClockMsg()
        clock.clock.sec, clock.clock.nanosec = sec, nanosec
        self.clock_pub.publish(clock)
        self.publish_readings(clock.clock)

    def publish_readings(self, stamp) -> None:
        counts = self.scales.read_counts(self.displacement)[0]
        msg = JointState()
        msg.header.stamp = stamp
        msg.name = list(JOINT_NAMES)
        msg.position = [float(c) * self.resolution_m for c in counts]
        self.joint_pub.publish(msg)

    def health(self) -> tuple[int, bool]:
        """(level, watchdog timed out): a change of either is published at once."""
        timed_out = self.watchdog.timed_out
        level = DiagnosticStatus.WARN if self.rejected or timed_out else DiagnosticStatus.OK
        return level, timed_out

    def report_if_changed(self) -> None:
        if self.health() != self.reported:
            self.publish_diagnostics()

    def publish_diagnostics(self) -> None:
        if self.clock_mode == "realtime":
            with self.lock:  # the clock thread changes what is reported
                self.write_diagnostics()
        else:
            self.write_diagnostics()

    def write_diagnostics(self) -> None:
        status = DiagnosticStatus(name="hmt: pci8134_sim", hardware_id="pci8134_sim")
        self.reported = self.health()
        status.level, timed_out = self.reported
        problems = ["command timeout: card command zeroed"] if timed_out else []
        if self.rejected:
            problems.append(f"last rejected: {self.last_reject}")
        status.message = "; ".join(problems) or "ok"
        # Lockstep: the instant last published, machine time (this node's clock reads wall time).
        stamp = (
            machine_stamp(step_to_stamp(self.control_step, self.timing.control_period_s))
            if self.clock_mode == "lockstep"
            else None
        )
        self.diag_pub.publish(
            diagnostic_array(
                self,
                status,
                {
                    "clock_mode": self.clock_mode,
                    "control_step": str(self.control_step),
                    "commands_accepted": str(self.accepted),
                    "commands_rejected": str(self.rejected),
                    "command_timeouts": str(self.watchdog.timeouts),
                    "commands_late": str(self.window.late),
                    "commands_overrun": str(self.window.overruns),
                    "soft_limit_stops": str(self.soft_limits.stops),
                    "last_soft_limit_stop": self.last_limit_stop,
                    "last_rejection": self.last_reject,
                    "miss_events": self.window.events_text(),
                    **self.window.latency_summary(),
                },
                stamp,
            )
        )


def main(args=None):
    run_node(Pci8134Sim, args)


if __name__ == "__main__":
    main()
