"""`ros2 run hybrid_mt_control ccpm_controller`: the CCPM controller node.

A thin shell over ``control_law.controller_step`` (the function the offline tuner's simulator
calls): forward kinematics of the optical-scale readings, contour errors, the CCPM law.

Subscribes /hmt/reference (TaskSpaceReference), /hmt/joint_states (sensor_msgs/JointState from
the card driver), /hmt/planned_path (nav_msgs/Path, latched; for the true path distance).
Publishes /hmt/motion_command (MotionCommand), /hmt/controller_state (ControllerState),
/hmt/platform_pose (geometry_msgs/PoseStamped) and /diagnostics.

Parameters: gains ``kc``, ``ke``, ``kv`` (6 each: x, y, z, alpha, beta, gamma), ``control_level``
(US, CCS, CCPM: Table 1 zeroes the gains the level does not use), settable at run time and
validated (6 finite values in [0, max_gain]); load the tuner's YAML with --params-file.

Lockstep: sample n is processed once both the reference n and the readings of instant n are in.
A duplicate of an instant already processed (the driver re-sends while it waits) makes the node
re-send its motion command for it. Realtime: every new reading of the scales (one per control
period, from the driver) is processed at once with the next reference sample, so the loop runs
on the driver's period; the first reading after the first reference is step 0. The motion
command carries the stamp of the readings it was computed from, which is how the driver tells
the command of its current instant from a late one.
"""

from __future__ import annotations

import math

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Vector3
from nav_msgs.msg import Path
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState

from hybrid_mt_control.contour import path_distance
from hybrid_mt_control.control_law import (
    LEVELS,
    ControlLawState,
    Gains,
    ReferenceSample,
    controller_step,
    initial_control_state,
)
from hybrid_mt_control.graph_interface import (
    run_node,
    FRAME_BASE,
    JOINT_NAMES,
    LATCHED_QOS,
    LOOP_QOS,
    STREAM_QOS,
    TOPIC_CONTROLLER_STATE,
    TOPIC_JOINT_STATES,
    TOPIC_MOTION_COMMAND,
    TOPIC_PLANNED_PATH,
    TOPIC_PLATFORM_POSE,
    TOPIC_REFERENCE,
    array_to_vector,
    stamp_to_step,
    vector_to_array,
)
from hybrid_mt_control.kinematics import PlatformGeometry, rotation_matrix
from hybrid_mt_control.trajectories import frenet_frame
from hybrid_mt_msgs.msg import ControllerState, MotionCommand, TaskSpaceReference

GAIN_NAMES = ("kc", "ke", "kv")


def reference_sample(msg: TaskSpaceReference, period_s: float) -> ReferenceSample:
    """The law's view of a reference message (Frenet frames from its rate and acceleration),
    computed exactly as ``Trajectory.position_frame`` / ``orientation_frame`` do."""
    pose, rate, accel = (vector_to_array(v) for v in (msg.pose, msg.velocity, msg.acceleration))
    tp, np_, kp = frenet_frame(rate[:3], accel[:3], period_s=period_s)
    to, no, ko = frenet_frame(rate[3:], accel[3:], period_s=period_s)
    return ReferenceSample(pose, vector_to_array(msg.next_increment), tp, np_, float(kp), to, no, float(ko))


def pose_stamped(pose: np.ndarray, stamp) -> PoseStamped:
    """geometry_msgs/PoseStamped of a platform pose; orientation = Eq. 2's rotation as a quaternion."""
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = FRAME_BASE
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) * 1e-3 for v in pose[:3])
    x, y, z, w = Rotation.from_matrix(rotation_matrix(*pose[3:])).as_quat()
    msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z, msg.pose.orientation.w = x, y, z, w
    return msg


class CcpmController(Node):
    def __init__(self):
        super().__init__("ccpm_controller")
        p = self.declare_parameter
        self.max_gain = p("max_gain", 1e5, ParameterDescriptor(
            description="largest accepted value of any gain", read_only=True)).value
        for name in GAIN_NAMES:
            p(name, [0.0] * 6, ParameterDescriptor(
                description=f"{name} gains for x, y, z, alpha, beta, gamma (6 values in [0, max_gain])"))
        p("control_level", "CCPM", ParameterDescriptor(description="US, CCS or CCPM (Table 1)"))
        self.period_s = p("control_period_s", 0.02, ParameterDescriptor(
            description="control period T, s", floating_point_range=[
                FloatingPointRange(from_value=0.001, to_value=1.0, step=0.0)])).value
        self.clock_mode = p("clock_mode", "lockstep", ParameterDescriptor(
            description="lockstep (process when reference and readings of a step are in) or realtime")).value
        self.curvature_term = p("curvature_term", False, ParameterDescriptor(
            description="add the curvature term to the contour-error estimate")).value
        self.resolution_mm = p("scale_resolution_mm", 0.001, ParameterDescriptor(
            description="optical scale resolution, mm (readings are whole counts of it)")).value
        self.geometry = PlatformGeometry()
        error = self.validate_gain_parameters({n: self.get_parameter(n).value for n in
                                               GAIN_NAMES + ("control_level",)})
        if error:
            raise ValueError(error)
        self.gains = self.current_gains()
        self.add_on_set_parameters_callback(self.on_set_parameters)

        self.references: dict[int, TaskSpaceReference] = {}
        self.readings: dict[int, JointState] = {}
        self.path_xyz: np.ndarray | None = None
        self.next_step = 0
        self.state: ControlLawState | None = None
        self.mode = ControllerState.MODE_IDLE
        self.hold_reason = ""
        self.sent: dict[int, MotionCommand] = {}
        self.sum_p = self.sum_o = self.max_p = self.max_o = 0.0
        self.samples = 0
        self.rejected = 0
        self.last_reject = ""

        self.command_pub = self.create_publisher(MotionCommand, TOPIC_MOTION_COMMAND, STREAM_QOS)
        self.state_pub = self.create_publisher(ControllerState, TOPIC_CONTROLLER_STATE, STREAM_QOS)
        self.pose_pub = self.create_publisher(PoseStamped, TOPIC_PLATFORM_POSE, STREAM_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(TaskSpaceReference, TOPIC_REFERENCE, self.on_reference, LOOP_QOS)
        self.create_subscription(JointState, TOPIC_JOINT_STATES, self.on_readings, LOOP_QOS)
        self.create_subscription(Path, TOPIC_PLANNED_PATH, self.on_path, LATCHED_QOS)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self.publish_diagnostics, clock=wall)

    # -- parameters -----------------------------------------------------------------------------
    def validate_gain_parameters(self, values: dict) -> str:
        for name in GAIN_NAMES:
            if name not in values:
                continue
            v = list(values[name])
            if len(v) != 6:
                return f"parameter {name} must have 6 values (x, y, z, alpha, beta, gamma), got {len(v)}"
            for axis, x in zip(("x", "y", "z", "alpha", "beta", "gamma"), v):
                if not (math.isfinite(x) and 0.0 <= x <= self.max_gain):
                    return f"parameter {name}[{axis}] = {x} is outside [0, {self.max_gain:g}]"
        level = values.get("control_level")
        if level is not None and level not in LEVELS:
            return f"parameter control_level must be one of {sorted(LEVELS)}, got {level!r}"
        return ""

    def on_set_parameters(self, params) -> SetParametersResult:
        values = {prm.name: prm.value for prm in params if prm.name in GAIN_NAMES + ("control_level",)}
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
    def on_path(self, msg: Path) -> None:
        pts = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in msg.poses]) * 1e3
        self.path_xyz = pts if len(pts) else None

    def on_reference(self, msg: TaskSpaceReference) -> None:
        self.references[msg.step_index] = msg
        if self.clock_mode == "lockstep":
            self.process_ready()

    def on_readings(self, msg: JointState) -> None:
        if list(msg.name) != list(JOINT_NAMES) or len(msg.position) != len(JOINT_NAMES):
            self.reject(f"joint_states must name {list(JOINT_NAMES)} with {len(JOINT_NAMES)} positions")
            return
        if self.clock_mode == "realtime":
            if self.next_step in self.references:
                self.process(self.references.pop(self.next_step), msg)
                self.next_step += 1
            return
        step = stamp_to_step(msg.header.stamp.sec, msg.header.stamp.nanosec, self.period_s)
        if step < self.next_step:
            if step in self.sent:  # the driver is waiting for this step's command: re-send it
                self.command_pub.publish(self.sent[step])
            return
        self.readings[step] = msg
        if self.clock_mode == "lockstep":
            self.process_ready()

    def reject(self, why: str) -> None:
        self.rejected += 1
        self.last_reject = why
        self.get_logger().warning(f"rejected: {why}")

    # -- the period -------------------------------------------------------------------------------
    def process_ready(self) -> None:
        while self.next_step in self.references and self.next_step in self.readings:
            n = self.next_step
            self.process(self.references.pop(n), self.readings.pop(n))
            self.next_step += 1

    def process(self, ref_msg: TaskSpaceReference, reading: JointState) -> None:
        if self.mode in (ControllerState.MODE_FINISHED, ControllerState.MODE_HOLD):
            return
        if getattr(self, "_pending_gain_update", False):
            self.gains = self.current_gains()
            self._pending_gain_update = False
        ref = reference_sample(ref_msg, self.period_s)
        self.last_stamp = reading.header.stamp
        counts = np.rint(np.asarray(reading.position, dtype=float) / (self.resolution_mm * 1e-3))
        readings_mm = counts * self.resolution_mm
        legs, base_xy = readings_mm[:6], readings_mm[6:]
        if self.state is None:
            warm = ref.pose.copy()
            warm[:2] -= base_xy
            self.state = initial_control_state(warm)
        new_state, out = controller_step(self.gains, self.state, ref, legs, base_xy, self.geometry,
                                         self.curvature_term)
        stamp = reading.header.stamp
        if not bool(out.fk_converged):
            self.mode = ControllerState.MODE_HOLD
            self.hold_reason = f"forward kinematics did not converge at step {ref_msg.step_index}"
            self.get_logger().error(self.hold_reason)
            self.publish_state(ref_msg, ref, out)
            return
        self.state = new_state
        self.mode = ControllerState.MODE_FINISHED if ref_msg.final else ControllerState.MODE_RUNNING
        eps_p = float(np.linalg.norm(out.position_contour_error))
        eps_o = float(np.linalg.norm(out.orientation_contour_error))
        self.samples += 1
        self.sum_p += eps_p
        self.sum_o += eps_o
        self.max_p, self.max_o = max(self.max_p, eps_p), max(self.max_o, eps_o)

        cmd = MotionCommand()
        cmd.header.stamp = stamp
        cmd.header.frame_id = FRAME_BASE
        cmd.step_index = ref_msg.step_index
        cmd.control_level = self.gains.level()
        cmd.delta_pose = array_to_vector(out.command)
        cmd.reference_increment = array_to_vector(ref.increment)
        cmd.platform_pose = array_to_vector(out.platform_pose)
        cmd.position_contour_error = Vector3(x=float(out.position_contour_error[0]),
                                             y=float(out.position_contour_error[1]),
                                             z=float(out.position_contour_error[2]))
        cmd.orientation_contour_error = Vector3(x=float(out.orientation_contour_error[0]),
                                                y=float(out.orientation_contour_error[1]),
                                                z=float(out.orientation_contour_error[2]))
        if not ref_msg.final:
            self.command_pub.publish(cmd)
            self.sent[cmd.step_index] = cmd
            self.sent.pop(cmd.step_index - 5, None)
        self.pose_pub.publish(pose_stamped(out.platform_pose, stamp))
        self.publish_state(ref_msg, ref, out)

    def publish_state(self, ref_msg, ref: ReferenceSample, out) -> None:
        st = ControllerState()
        st.header.stamp = self.last_stamp
        st.header.frame_id = FRAME_BASE
        st.step_index = ref_msg.step_index
        st.mode = self.mode
        st.hold_reason = self.hold_reason
        st.control_level = self.gains.level()
        st.reference_pose = array_to_vector(ref.pose)
        st.actual_pose = array_to_vector(out.tool_pose)
        st.platform_pose = array_to_vector(out.platform_pose)
        st.position_contour_error_mm = float(np.linalg.norm(out.position_contour_error))
        st.orientation_contour_error_rad = float(np.linalg.norm(out.orientation_contour_error))
        if self.path_xyz is not None:
            st.position_path_distance_mm = float(path_distance(out.tool_pose[:3], self.path_xyz))
        if self.samples:
            st.iae_position_mm = self.sum_p / self.samples
            st.iae_orientation_rad = self.sum_o / self.samples
        st.er_max_position_mm, st.er_max_orientation_rad = self.max_p, self.max_o
        st.fk_iterations = int(out.fk_iterations)
        self.state_pub.publish(st)

    def publish_diagnostics(self) -> None:
        names = {ControllerState.MODE_IDLE: "IDLE", ControllerState.MODE_RUNNING: "RUNNING",
                 ControllerState.MODE_HOLD: "HOLD", ControllerState.MODE_FINISHED: "FINISHED"}
        status = DiagnosticStatus(name="hmt: ccpm_controller", hardware_id="ccpm_controller")
        status.level = DiagnosticStatus.ERROR if self.mode == ControllerState.MODE_HOLD else (
            DiagnosticStatus.WARN if self.rejected else DiagnosticStatus.OK)
        status.message = self.hold_reason or (f"last rejected: {self.last_reject}" if self.rejected else "ok")
        status.values = [KeyValue(key="mode", value=names[self.mode]),
                         KeyValue(key="step", value=str(self.next_step)),
                         KeyValue(key="inputs_rejected", value=str(self.rejected))]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)


def main(args=None):
    run_node(CcpmController, args)


if __name__ == "__main__":
    main()
