"""`ros2 run hybrid_mt_control ccpm_controller`: the CCPM controller node.

One node's wiring (about 650 lines once formatted: parameters, five subscriptions, two
services, the start handshake and the message conversions); the policy is in supervisor.py.
A thin shell over ``control_law.controller_step`` (the function the offline tuner's simulator
calls): forward kinematics of the optical-scale readings, contour errors, the CCPM law; and over
``supervisor.Supervisor`` (ROS-free): modes, HOLD on e-stop, following error, FK failure and
feedback loss, reset, the running IAE / Er,max. This file is the wiring: messages, parameters,
timers, publishing.

Subscribes /hmt/reference (TaskSpaceReference), /hmt/joint_states (sensor_msgs/JointState from
the card driver), /hmt/planned_path (nav_msgs/Path, latched; for the true path distance).
Publishes /hmt/motion_command (MotionCommand), /hmt/controller_state (ControllerState),
/hmt/platform_pose (geometry_msgs/PoseStamped) and /diagnostics.

Parameters: gains ``kc``, ``ke``, ``kv`` (6 each: x, y, z, alpha, beta, gamma), ``kp`` (the
proportional gains on the tracking error, a departure from the paper; zero is the paper's law),
``control_level`` (US, CCS, CCPM: Table 1 zeroes the gains the level does not use; Kp is kept at
every level), settable at run time and validated (6 finite values in [0, max_gain]); load the
tuner's YAML with --params-file. Gains without a stability certificate at their level
(hybrid_mt_control.stability, docs/stability.md) are refused: at start-up, and on a change,
which fails with the reason while the old gains stay.

Lockstep: sample n is processed once both the reference n and the readings of instant n are in.
A duplicate of an instant already processed (the driver re-sends while it waits) makes the node
re-send its motion command for it. Realtime: every new reading of the scales (one per control
period, from the driver) is processed at once with the next reference sample, so the loop runs
on the driver's period; the first reading after the first reference is step 0. The motion
command carries the stamp of the readings it was computed from, which is how the driver tells
the command of its current instant from a late one.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, Vector3
from nav_msgs.msg import Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from hybrid_mt_control import supervisor as sv
from hybrid_mt_control.contour import path_distance
from hybrid_mt_control.control_law import (
    LEVELS,
    ControlLawState,
    Gains,
    ReferenceSample,
    compile_kernels,
    controller_step,
    initial_control_state,
)
from hybrid_mt_control.graph_interface import (
    FRAME_BASE,
    LOOP_INPUT_QOS,
    LOOP_QOS,
    PATH_INPUT_QOS,
    REFERENCE_INPUT_QOS,
    SERVICE_ESTOP,
    SERVICE_RESET,
    STREAM_QOS,
    TOPIC_CONTROLLER_STATE,
    TOPIC_ESTOP,
    TOPIC_JOINT_STATES,
    TOPIC_MOTION_COMMAND,
    TOPIC_PLANNED_PATH,
    TOPIC_PLATFORM_POSE,
    TOPIC_REFERENCE,
    LogThrottle,
    array_to_vector,
    diagnostic_array,
    machine_stamp,
    run_node,
    stamp_to_step,
    vector_to_array,
)
from hybrid_mt_control.input_gate import (
    RejectionLog,
    ResendLimit,
    StampOrder,
    cdr_header,
    reference_window_refusal,
)
from hybrid_mt_control.kinematics import (
    forward_kinematics,
    orientation_quaternion,
    tool_pose,
)
from hybrid_mt_control.machine import load_machine
from hybrid_mt_control.node_cli import CCPM_CONTROLLER
from hybrid_mt_control.node_parameters import declare_parameters
from hybrid_mt_control.period_timing import StageTimer
from hybrid_mt_control.stability import LoopModel, certify
from hybrid_mt_control.trajectories import frenet_frame
from hybrid_mt_control.validation import (
    frame_refusal,
    validate_gains,
    validate_joint_state,
    validate_reference,
)
from hybrid_mt_msgs.msg import ControllerState, MotionCommand, TaskSpaceReference

GAIN_NAMES = ("kc", "ke", "kv", "kp")
#: Reference samples kept: from the one in use (or where HOLD began) this many on; a sample
#: beyond is refused (the generator publishes a few ahead; a HOLD longer than 40 s loses the
#: samples past this, and the resume then holds on the missing reference).
REFERENCE_CACHE_LIMIT = 2000
#: Different planned paths looked at in a second; more are dropped undecoded (counted).
PATHS_PER_SECOND = 20
#: The feedback watchdog runs this many times a period (HOLD within about 4 periods + 1/4).
FEEDBACK_CHECKS_PER_PERIOD = 4
# The supervisor's modes are the message's.
assert (sv.IDLE, sv.RUNNING, sv.HOLD, sv.FINISHED) == (
    ControllerState.MODE_IDLE,
    ControllerState.MODE_RUNNING,
    ControllerState.MODE_HOLD,
    ControllerState.MODE_FINISHED,
)


class StoredReference(NamedTuple):
    """A reference sample as the controller keeps it: data [4, 6] = pose, rate, acceleration,
    next increment (mm, rad, s); frames [14] = position tangent, normal, curvature, orientation
    tangent, normal, curvature (computed on arrival: references come ahead of their period, so
    this is off the critical path); and whether it is the last one. ~0.5 KB instead of a
    message."""

    data: np.ndarray
    frames: np.ndarray
    final: bool
    raw: bytes = b""  # the message as it came (a copy of it is a duplicate)

    @property
    def sample(self) -> ReferenceSample:
        """The law's view of this sample (views into the arrays)."""
        f = self.frames
        return ReferenceSample(
            self.data[0],
            self.data[3],
            f[0:3],
            f[3:6],
            float(f[6]),
            f[7:10],
            f[10:13],
            float(f[13]),
        )


def stored_reference(
    msg: TaskSpaceReference, period_s: float, raw: bytes = b""
) -> StoredReference:
    """The compact copy of a reference message, Frenet frames computed exactly as
    ``Trajectory.position_frame`` / ``orientation_frame`` do."""
    data = np.array(
        [
            vector_to_array(v)
            for v in (msg.pose, msg.velocity, msg.acceleration, msg.next_increment)
        ]
    )
    _pose, rate, accel, _increment = data
    tp, np_, kp = frenet_frame(rate[:3], accel[:3], period_s=period_s)
    to, no, ko = frenet_frame(rate[3:], accel[3:], period_s=period_s)
    frames = np.concatenate([tp, np_, [float(kp)], to, no, [float(ko)]])
    return StoredReference(data, frames, bool(msg.final), raw)


def pose_stamped(pose: np.ndarray, stamp) -> PoseStamped:
    """geometry_msgs/PoseStamped of a platform pose; orientation = Eq. 2's rotation as a
    quaternion."""
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = FRAME_BASE
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (
        float(v) * 1e-3 for v in pose[:3]
    )
    x, y, z, w = orientation_quaternion(*(float(v) for v in pose[3:]))
    (
        msg.pose.orientation.x,
        msg.pose.orientation.y,
        msg.pose.orientation.z,
        msg.pose.orientation.w,
    ) = x, y, z, w
    return msg


class CcpmController(Node):
    def __init__(self):
        super().__init__("ccpm_controller")
        # The table in node_cli is the one source of this node's parameters (and of --help).
        values = declare_parameters(self, CCPM_CONTROLLER)
        machine = load_machine(values["machine_file"])
        self.max_gain = values["max_gain"]
        self.period_s = values["control_period_s"]
        self.clock_mode = values["clock_mode"]
        self.curvature_term = values["curvature_term"]
        self.resolution_mm = values["scale_resolution_mm"]
        self.loop_model = LoopModel.from_config(machine)
        error = self.validate_gain_parameters(
            {n: self.get_parameter(n).value for n in GAIN_NAMES + ("control_level",)}
        )
        if error:
            raise ValueError(error)
        self.geometry = machine.geometry
        compile_kernels(self.geometry)
        path_distance(np.zeros(3), np.zeros((2, 3)))  # its kernel too, before the first period
        self.gains = self.current_gains()
        self.add_on_set_parameters_callback(self.on_set_parameters)

        max_following_mm = values["max_following_error_mm"]
        max_following_rad = values["max_following_error_rad"]
        feedback_timeout_periods = values["feedback_timeout_periods"]
        reference_timeout_periods = values["reference_timeout_periods"]
        lockstep_feedback_timeout_s = values["lockstep_feedback_timeout_s"]
        resume_blend_s = values["resume_blend_s"]
        handshake = values["start_handshake"]
        # Realtime only: the path starts once the loop is closed. Discovery between two processes
        # can take seconds; a controller that tracked meanwhile would wind up against a machine
        # that never got its commands (measured here: about 1 start in 4 under load).
        self.driver_accepting = self.clock_mode != "realtime" or not handshake
        feedback_timeout_s = (
            feedback_timeout_periods * self.period_s
            if self.clock_mode == "realtime"
            else lockstep_feedback_timeout_s
        )
        self.supervisor = sv.Supervisor(
            self.period_s,
            max_following_mm,
            max_following_rad,
            feedback_timeout_s,
            resume_blend_s,
            reference_timeout_periods,
        )

        self.ref_cache: dict[int, StoredReference] = {}
        self.readings: dict[int, JointState] = {}
        self.path_xyz: np.ndarray | None = None
        self.next_step = 0
        self.state: ControlLawState | None = None
        self.last_tool_pose: np.ndarray | None = None
        self.last_platform_pose: np.ndarray | None = None
        self.sent: dict[int, MotionCommand] = {}
        self.inputs = RejectionLog([TOPIC_REFERENCE, TOPIC_JOINT_STATES, TOPIC_PLANNED_PATH])
        # Where each period's time goes (docs/graph.md, the realtime budget).
        self.timing = StageTimer(("decode", "law", "command", "state"))
        self.timing_open = False
        # No spacing bound: a driver catching up after a stall of its own publishes two instants
        # well under a millisecond apart (0.67 ms seen in the bench).
        self.reading_order = StampOrder()
        self.lockstep_reference_timeout_s = lockstep_feedback_timeout_s
        self.reference_wait_since: float | None = None  # lockstep: readings in, reference not
        self.resend = ResendLimit(0.05)
        self.path_raw: bytes | None = None
        self.path_window = [0.0, 0]  # [start of the current second, different paths in it]
        self.reported = None  # (level, mode) last published on /diagnostics
        self.last_stamp = None

        self.log = LogThrottle(self.get_logger())
        self.command_pub = self.create_publisher(MotionCommand, TOPIC_MOTION_COMMAND, STREAM_QOS)
        self.state_pub = self.create_publisher(ControllerState, TOPIC_CONTROLLER_STATE, STREAM_QOS)
        self.pose_pub = self.create_publisher(PoseStamped, TOPIC_PLATFORM_POSE, STREAM_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # Transient-local like the stream: a controller that comes up after the generator has
        # begun (it starts on its first subscriber, which may be an observer) still gets sample 0.
        # Raw: a replay or a duplicate is dropped on its header, before it is decoded.
        self.create_subscription(
            TaskSpaceReference, TOPIC_REFERENCE, self.on_reference, REFERENCE_INPUT_QOS, raw=True
        )
        self.create_subscription(
            JointState, TOPIC_JOINT_STATES, self.on_readings, LOOP_INPUT_QOS, raw=True
        )
        # Raw: a repeated or flooding path is compared as bytes, not decoded (500 poses).
        self.create_subscription(Path, TOPIC_PLANNED_PATH, self.on_path, PATH_INPUT_QOS, raw=True)
        self.create_subscription(Bool, TOPIC_ESTOP, self.on_estop_topic, LOOP_QOS)
        self.handshake_sub = (
            None
            if self.driver_accepting
            else self.create_subscription(
                DiagnosticArray, "/diagnostics", self.on_driver_diagnostics, 50
            )
        )
        self.create_service(Trigger, SERVICE_ESTOP, self.on_estop_service)
        self.create_service(Trigger, SERVICE_RESET, self.on_reset)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self.on_diagnostics_timer, clock=wall)
        self.create_timer(
            self.period_s / FEEDBACK_CHECKS_PER_PERIOD, self.check_feedback, clock=wall
        )

    # -- parameters -----------------------------------------------------------------------------
    def validate_gain_parameters(self, values: dict) -> str:
        for name in GAIN_NAMES:
            if name in values:
                why = validate_gains(name, values[name], self.max_gain)
                if why:
                    return f"parameter {why}"
        level = values.get("control_level")
        if level is not None and level not in LEVELS:
            return f"parameter control_level must be one of {sorted(LEVELS)}, got {level!r}"
        # The gains as they would run, the unchanged parameters as they are: proven stable, or
        # refused (docs/stability.md).
        merged = {n: values.get(n, self.get_parameter(n).value) for n in GAIN_NAMES}
        level = level if level is not None else self.get_parameter("control_level").value
        gains = Gains(**{n: np.array(v, dtype=float) for n, v in merged.items()})
        certificate = certify(gains.at_level(LEVELS[level]), self.loop_model, with_margins=False)
        if not certificate.proven:
            return f"gains have no stability certificate at {level}: {certificate.refusal}"
        return ""

    def on_set_parameters(self, params) -> SetParametersResult:
        values = {
            prm.name: prm.value for prm in params if prm.name in GAIN_NAMES + ("control_level",)
        }
        error = self.validate_gain_parameters(values)
        if error:
            self.get_logger().warning(f"rejected parameter change: {error}")
            return SetParametersResult(successful=False, reason=error)
        # Applied after the change is accepted (the new values are visible on the next period).
        self._pending_gain_update = True
        return SetParametersResult(successful=True)

    def current_gains(self) -> Gains:
        arrays = {n: np.array(self.get_parameter(n).value, dtype=float) for n in GAIN_NAMES}
        return Gains(**arrays).at_level(LEVELS[self.get_parameter("control_level").value])

    # -- inputs -----------------------------------------------------------------------------------
    def on_path(self, raw: bytes) -> None:
        """The planned path, for the true path distance: taken before the run starts; a copy of
        the one taken is a duplicate; any other is refused with its reason."""
        if raw == self.path_raw:
            self.inputs.duplicate()
            return
        now = time.monotonic()
        if now - self.path_window[0] >= 1.0:
            self.path_window = [now, 0]
        self.path_window[1] += 1
        if self.path_window[1] > PATHS_PER_SECOND:
            self.reject(
                TOPIC_PLANNED_PATH,
                f"{TOPIC_PLANNED_PATH}: more than {PATHS_PER_SECOND} different paths in a "
                "second, dropped undecoded",
            )
            return
        msg = deserialize_message(raw, Path)
        why = frame_refusal(TOPIC_PLANNED_PATH, msg.header.frame_id, FRAME_BASE)
        pts = (
            np.array(
                [[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in msg.poses]
            ).reshape(-1, 3)
            * 1e3
        )
        if not why and not len(pts):
            why = f"{TOPIC_PLANNED_PATH}: no poses"
        if not why and not np.isfinite(pts).all():
            bad = int(np.flatnonzero(~np.isfinite(pts).all(axis=1))[0])
            why = f"{TOPIC_PLANNED_PATH} poses[{bad}].pose.position is not finite"
        if not why and self.supervisor.mode != sv.IDLE:
            why = (
                f"{TOPIC_PLANNED_PATH}: a new path while {sv.MODE_NAMES[self.supervisor.mode]}; "
                f"the run's path ({len(self.path_xyz) if self.path_xyz is not None else 0} "
                "poses) is kept"
            )
        if why:
            self.reject(TOPIC_PLANNED_PATH, why)
            return
        self.path_xyz, self.path_raw = pts, raw

    def keep_from(self) -> int:
        """The oldest reference sample still needed: the one in use, and in HOLD the one where
        it held (a resume starts there), less one. (hold_index is stale outside HOLD: using it
        there kept every sample from 0, about 1 MB a minute, found by the 10-minute soak.)"""
        sup = self.supervisor
        current = sup.reference_index(self.next_step)
        return (min(sup.hold_index, current) if sup.mode == sv.HOLD else current) - 1

    def on_reference(self, raw: bytes) -> None:
        head = cdr_header(raw)
        if head is None:
            self.reject(TOPIC_REFERENCE, f"{TOPIC_REFERENCE}: truncated message")
            return
        _, frame_id, step = head
        stored = self.ref_cache.get(step)
        if stored is not None and stored.raw == raw:
            self.inputs.duplicate()  # the lockstep generator re-sends while it waits
            if self.clock_mode == "lockstep":
                self.process_ready()
            return
        why = frame_refusal(TOPIC_REFERENCE, frame_id, FRAME_BASE)
        if not why and stored is not None:
            why = f"step_index {step} already has a different sample (the first is kept)"
        if not why:
            why = reference_window_refusal(step, self.keep_from(), REFERENCE_CACHE_LIMIT)
        if not why:
            msg = deserialize_message(raw, TaskSpaceReference)
            why = validate_reference(
                step,
                msg.total_steps,
                vector_to_array(msg.pose),
                vector_to_array(msg.velocity),
                vector_to_array(msg.acceleration),
                vector_to_array(msg.next_increment),
            )
        if why:
            self.reject(TOPIC_REFERENCE, f"reference: {why}")
            return
        self.ref_cache[step] = stored_reference(msg, self.period_s, raw)
        if self.clock_mode == "lockstep":
            self.process_ready()

    def prune_references(self) -> None:
        """Drop the samples behind those still needed (once a second: O(cache))."""
        keep_from = self.keep_from()
        for k in [k for k in self.ref_cache if k < keep_from]:
            del self.ref_cache[k]

    def on_driver_diagnostics(self, msg: DiagnosticArray) -> None:
        """Start handshake: the card driver's ``commands_accepted`` counter (driver contract)."""
        for status in msg.status:
            for kv in status.values:
                if kv.key == "commands_accepted" and kv.value.isdigit() and int(kv.value) > 0:
                    self.driver_accepting = True
                    self.report_if_changed()
                    self.get_logger().info(f"{status.name} accepts commands: starting the path")
                    self.destroy_subscription(self.handshake_sub)
                    self.handshake_sub = None
                    return

    def idle_command(self, reading: JointState) -> None:
        """Before step 0 (start handshake): a zero-motion command at the actual pose, step 0."""
        if 0 not in self.ref_cache:
            return
        legs, _base_xy = self.readings_mm(reading)
        warm = self.ref_cache[0].data[0].copy()
        warm[:2] = 0.0
        fk = forward_kinematics(legs, self.geometry, initial_pose=warm)
        if bool(fk.converged):
            self.publish_zero_motion(0, reading.header.stamp, fk.pose)

    def publish_zero_motion(self, step: int, stamp, platform_pose) -> None:
        """A motion command of no motion (all-zero delta_pose) for ``step``, at ``platform_pose``
        (None: left zero), for the start handshake and for HOLD."""
        cmd = MotionCommand()
        cmd.header.stamp = stamp
        cmd.header.frame_id = FRAME_BASE
        cmd.step_index = step
        cmd.control_level = self.gains.level()
        if platform_pose is not None:
            cmd.platform_pose = array_to_vector(platform_pose)
        self.command_pub.publish(cmd)

    def on_readings(self, raw: bytes) -> None:
        self.timing.begin()
        self.timing_open = True
        head = cdr_header(raw, with_step=False)
        if head is None:
            self.reject(TOPIC_JOINT_STATES, f"{TOPIC_JOINT_STATES}: truncated message")
            return
        key = head[0]
        if self.clock_mode == "realtime":
            # Order first (a replayed or duplicated reading costs a comparison), then content.
            why = self.reading_order.refusal(key)
            if why:
                self.reject(TOPIC_JOINT_STATES, f"{TOPIC_JOINT_STATES}: {why}")
                return
        else:
            step = stamp_to_step(key[0], key[1], self.period_s)
            if step < self.next_step or step in self.readings:
                # The driver is waiting for this step's command: re-send it (rate-limited).
                if step in self.sent and self.resend.allow(step, time.monotonic()):
                    self.command_pub.publish(self.sent[step])
                else:
                    self.inputs.duplicate()
                self.supervisor.reading_arrived(time.monotonic())
                return
        msg = deserialize_message(raw, JointState)
        why = validate_joint_state(msg.name, msg.position)
        if why:
            self.reject(TOPIC_JOINT_STATES, why)
            return
        self.reading_order.taken(key)
        self.timing.mark("decode")
        self.supervisor.reading_arrived(time.monotonic())
        if not self.driver_accepting:
            self.idle_command(msg)
            return
        if self.clock_mode == "realtime":
            sup = self.supervisor
            if sup.mode == sv.HOLD or sup.reference_index(self.next_step) in self.ref_cache:
                self.process(self.next_step, msg)
                self.next_step += 1
            elif sup.reference_missing(self.next_step):
                # The path waits: zero motion for this period, its reference still expected.
                self.last_stamp = msg.header.stamp
                self.publish_zero_motion(self.next_step, msg.header.stamp, self.last_platform_pose)
            elif sup.mode == sv.HOLD:  # just held on the missing reference
                self.held()
                self.process(self.next_step, msg)  # this period's zero motion
                self.next_step += 1
            return
        self.readings[step] = msg
        self.process_ready()

    def reject(self, topic: str, why: str) -> None:
        self.inputs.reject(topic, why)
        self.log("warning", "reject", lambda: f"rejected input (no motion caused): {why}")
        self.report_if_changed()

    # -- faults (policy in supervisor.py) ------------------------------------------------------
    def held(self) -> None:
        """The supervisor has just entered HOLD: say so, on the state topic and /diagnostics."""
        self.publish_hold_state()
        self.report_if_changed()
        self.get_logger().error(f"HOLD: {self.supervisor.hold_reason}")

    def on_estop_topic(self, msg: Bool) -> None:
        if msg.data and self.supervisor.estop("topic", self.next_step):
            self.held()

    def on_estop_service(self, _request, response):
        if self.supervisor.estop("service", self.next_step):
            self.held()
        response.success, response.message = True, "holding: e-stop"
        return response

    def check_feedback(self) -> None:
        now = time.monotonic()
        sup = self.supervisor
        if sup.check_feedback(now, self.next_step):
            self.held()
        elif (
            self.clock_mode == "lockstep"
            and sup.mode == sv.RUNNING
            and self.next_step in self.readings
            and sup.reference_index(self.next_step) not in self.ref_cache
        ):
            # Lockstep waits for the reference; it must not wait for one that is not coming.
            if self.reference_wait_since is None:
                self.reference_wait_since = now
            waited = now - self.reference_wait_since
            if waited > self.lockstep_reference_timeout_s and sup.hold(
                f"reference for step {sup.reference_index(self.next_step)} missing for "
                f"{waited:.1f} s (lockstep)",
                self.next_step,
            ):
                self.held()
        else:
            self.reference_wait_since = None

    def on_reset(self, _request, response):
        sup = self.supervisor
        held = self.ref_cache.get(sup.hold_index)
        result = sup.reset(
            time.monotonic(),
            self.next_step,
            self.last_tool_pose,
            self.last_platform_pose,
            None if held is None else held.data[0],
        )
        response.success, response.message = result.success, result.message
        if not result.success:
            return response
        self.state = result.state
        self.report_if_changed()
        self.get_logger().info(result.message)
        if self.clock_mode == "lockstep":
            self.process_ready()
        return response

    # -- the period -------------------------------------------------------------------------------
    def process_ready(self) -> None:
        sup = self.supervisor
        while (
            sup.mode != sv.HOLD
            and self.next_step in self.readings
            and sup.reference_index(self.next_step) in self.ref_cache
        ):
            n = self.next_step
            self.process(n, self.readings.pop(n))
            self.next_step += 1

    def readings_mm(self, reading: JointState) -> tuple[np.ndarray, np.ndarray]:
        counts = np.rint(np.asarray(reading.position, dtype=float) / (self.resolution_mm * 1e-3))
        readings_mm = counts * self.resolution_mm
        return readings_mm[:6], readings_mm[6:]

    def process(self, n: int, reading: JointState) -> None:
        sup = self.supervisor
        if sup.mode == sv.FINISHED:
            return
        self.last_stamp = reading.header.stamp
        if not self.timing_open:  # processed when its reference came: no decode in this call
            self.timing.begin()
        self.timing_open = False
        legs, base_xy = self.readings_mm(reading)
        if sup.mode == sv.HOLD:
            self.hold_period(n, legs, base_xy, reading.header.stamp)
            return
        if getattr(self, "_pending_gain_update", False):
            self.gains = self.current_gains()
            self._pending_gain_update = False
        index = sup.reference_index(n)
        ref_msg = self.ref_cache[index]
        self.ref_cache.pop(index - 2, None)  # behind keep_from() from now on
        ref = sup.blended(n, ref_msg.sample)
        if self.state is None:
            warm = ref.pose.copy()
            warm[:2] -= base_xy
            self.state = initial_control_state(warm)
        new_state, out = controller_step(
            self.gains, self.state, ref, legs, base_xy, self.geometry, self.curvature_term
        )
        stamp = reading.header.stamp
        fk_converged = bool(out.fk_converged)
        if fk_converged:
            self.last_tool_pose, self.last_platform_pose = out.tool_pose, out.platform_pose
        if sup.check_period(n, ref.pose, out.tool_pose, fk_converged):
            self.held()
            return
        self.state = new_state
        mode = sup.mode
        sup.period_done(
            float(np.linalg.norm(out.position_contour_error)),
            float(np.linalg.norm(out.orientation_contour_error)),
            ref_msg.final,
        )
        if sup.mode != mode:  # IDLE -> RUNNING, RUNNING -> FINISHED
            self.report_if_changed()

        self.timing.mark("law")
        cmd = MotionCommand()
        cmd.header.stamp = stamp
        cmd.header.frame_id = FRAME_BASE
        cmd.step_index = n
        cmd.control_level = self.gains.level()
        cmd.delta_pose = array_to_vector(out.command)
        cmd.reference_increment = array_to_vector(ref.increment)
        cmd.platform_pose = array_to_vector(out.platform_pose)
        cmd.position_contour_error = Vector3(
            x=float(out.position_contour_error[0]),
            y=float(out.position_contour_error[1]),
            z=float(out.position_contour_error[2]),
        )
        cmd.orientation_contour_error = Vector3(
            x=float(out.orientation_contour_error[0]),
            y=float(out.orientation_contour_error[1]),
            z=float(out.orientation_contour_error[2]),
        )
        if not ref_msg.final:
            self.command_pub.publish(cmd)
            self.sent[cmd.step_index] = cmd
            self.sent.pop(cmd.step_index - 5, None)
        self.timing.mark("command")
        self.pose_pub.publish(pose_stamped(out.platform_pose, stamp))
        self.publish_state(n, ref, out)
        self.timing.mark("state")
        self.timing.end()

    def hold_period(self, n: int, legs, base_xy, stamp) -> None:
        """A period in HOLD (realtime): track the actual pose, command zero motion."""
        fk = forward_kinematics(
            legs,
            self.geometry,
            initial_pose=self.last_platform_pose
            if self.last_platform_pose is not None
            else self.geometry.home_pose(),
        )
        if bool(fk.converged):
            self.last_platform_pose = fk.pose
            self.last_tool_pose = tool_pose(base_xy, fk.pose)
        self.publish_zero_motion(n, stamp, self.last_platform_pose)
        self.publish_hold_state()

    def publish_hold_state(self) -> None:
        st = ControllerState()
        if self.last_stamp is not None:
            st.header.stamp = self.last_stamp
        st.header.frame_id = FRAME_BASE
        st.step_index = self.next_step
        st.mode = self.supervisor.mode
        st.hold_reason = self.supervisor.hold_reason
        st.control_level = self.gains.level()
        if self.last_tool_pose is not None:
            st.actual_pose = array_to_vector(self.last_tool_pose)
            st.platform_pose = array_to_vector(self.last_platform_pose)
        (
            st.iae_position_mm,
            st.iae_orientation_rad,
            st.er_max_position_mm,
            st.er_max_orientation_rad,
        ) = self.supervisor.indices()
        self.state_pub.publish(st)

    def publish_state(self, n: int, ref: ReferenceSample, out) -> None:
        st = ControllerState()
        st.header.stamp = self.last_stamp
        st.header.frame_id = FRAME_BASE
        st.step_index = n
        st.mode = self.supervisor.mode
        st.hold_reason = self.supervisor.hold_reason
        st.control_level = self.gains.level()
        st.reference_pose = array_to_vector(ref.pose)
        st.actual_pose = array_to_vector(out.tool_pose)
        st.platform_pose = array_to_vector(out.platform_pose)
        st.position_contour_error_mm = float(np.linalg.norm(out.position_contour_error))
        st.orientation_contour_error_rad = float(np.linalg.norm(out.orientation_contour_error))
        if self.path_xyz is not None:
            st.position_path_distance_mm = float(path_distance(out.tool_pose[:3], self.path_xyz))
        (
            st.iae_position_mm,
            st.iae_orientation_rad,
            st.er_max_position_mm,
            st.er_max_orientation_rad,
        ) = self.supervisor.indices()
        st.fk_iterations = int(out.fk_iterations)
        self.state_pub.publish(st)

    def health(self) -> tuple[int, int, bool]:
        """(level, mode, handshake done): a change of any is published at once."""
        sup = self.supervisor
        level = (
            DiagnosticStatus.ERROR
            if sup.mode == sv.HOLD
            else (DiagnosticStatus.WARN if self.inputs.total else DiagnosticStatus.OK)
        )
        return level, sup.mode, self.driver_accepting

    def report_if_changed(self) -> None:
        if self.health() != self.reported:
            self.publish_diagnostics()

    def on_diagnostics_timer(self) -> None:
        self.prune_references()
        self.publish_diagnostics()

    def publish_diagnostics(self) -> None:
        sup = self.supervisor
        status = DiagnosticStatus(name="hmt: ccpm_controller", hardware_id="ccpm_controller")
        self.reported = self.health()
        status.level = self.reported[0]
        status.message = sup.hold_reason or (
            f"last rejected: {self.inputs.last}" if self.inputs.total else "ok"
        )
        if not self.driver_accepting:
            status.message = "start handshake: waiting for the card driver to accept commands"
        self.diag_pub.publish(
            diagnostic_array(
                self,
                status,
                {
                    "mode": sv.MODE_NAMES[sup.mode],
                    "step": str(self.next_step),
                    "inputs_rejected": str(self.inputs.total),
                    "holds": str(sup.holds),
                    "reference_shift_steps": str(sup.shift),
                    "reference_samples_kept": str(len(self.ref_cache)),
                    **self.inputs.values(),
                    **self.timing.summary(),
                },
                # The stamp of the last reading processed: machine time in lockstep too.
                machine_stamp(self.last_stamp, self.clock_mode == "lockstep"),
            )
        )


def main(args=None):
    run_node(CcpmController, args)


if __name__ == "__main__":
    main()
