"""`ros2 run hybrid_mt_control trajectory_generator`: the reference trajectory, one sample per
period.

Publishes /hmt/reference (TaskSpaceReference: pose, rate, acceleration and the coming increment of
sample n, stamped nT) and, once at start, /hmt/planned_path (nav_msgs/Path, latched, positions
in metres, orientation of Eq. 2 as quaternions).

Parameters: ``trajectory`` (one, two, three, or a CSV path with columns
t_s,x_mm,y_mm,z_mm,alpha_rad,beta_rad,gamma_rad), ``control_period_s``, ``duration_s`` (paper
trajectories), ``clock_mode``. The trajectory is checked sample by sample at start
(trajectories.check_feasibility); an unreachable one is refused with the first bad sample.

Lockstep: when /clock reaches nT the samples up to n + ``lookahead_samples`` are out (a
repeated /clock re-sends sample n: the graph is waiting for it). Publishing a few samples ahead
keeps this node off the critical path of a lockstep step; the controller still uses sample n at
instant n (it matches samples to readings by step index). Realtime: a control-period wall timer
publishes the next sample, the same lookahead ahead; the first ones wait until the reference
has a subscriber and the controller is up (a publisher of /hmt/motion_command): an observer or a
recorder subscribing first must not start the path before the controller can take its sample 0.
"""

from __future__ import annotations

import time

from nav_msgs.msg import Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg

from hybrid_mt_control.ccpm_controller_node import pose_stamped
from hybrid_mt_control.graph_interface import (
    CLOCK_QOS,
    FRAME_BASE,
    LATCHED_QOS,
    STREAM_QOS,
    TOPIC_MOTION_COMMAND,
    TOPIC_PLANNED_PATH,
    TOPIC_REFERENCE,
    array_to_vector,
    run_node,
    stamp_to_step,
    step_to_stamp,
)
from hybrid_mt_control.machine import load_machine
from hybrid_mt_control.node_cli import TRAJECTORY_GENERATOR
from hybrid_mt_control.node_parameters import declare_parameters
from hybrid_mt_control.period_timing import samples_due
from hybrid_mt_control.trajectories import Trajectory, TrajectoryError
from hybrid_mt_control.trajectory_loading import load_checked_trajectory
from hybrid_mt_msgs.msg import TaskSpaceReference


def reference_message(trajectory: Trajectory, n: int) -> TaskSpaceReference:
    msg = TaskSpaceReference()
    msg.header.stamp.sec, msg.header.stamp.nanosec = step_to_stamp(n, trajectory.period_s)
    msg.header.frame_id = FRAME_BASE
    msg.step_index = n
    msg.total_steps = trajectory.n_samples
    msg.trajectory = trajectory.name
    msg.pose = array_to_vector(trajectory.pose[n])
    msg.velocity = array_to_vector(trajectory.rate[n])
    msg.acceleration = array_to_vector(trajectory.accel[n])
    msg.next_increment = array_to_vector(trajectory.increments[n])
    msg.final = n == trajectory.n_samples - 1
    return msg


class TrajectoryGenerator(Node):
    def __init__(self):
        super().__init__("trajectory_generator")
        # The table in node_cli is the one source of this node's parameters (and of --help).
        values = declare_parameters(self, TRAJECTORY_GENERATOR)
        machine = load_machine(values["machine_file"])
        spec, period = values["trajectory"], values["control_period_s"]
        self.clock_mode = values["clock_mode"]
        self.lookahead = values["lookahead_samples"]
        try:
            self.trajectory = load_checked_trajectory(
                spec,
                period,
                values["duration_s"],
                machine.geometry,
                base_travel_mm=machine.base_travel_mm,
                machine=machine,
            )
        except TrajectoryError as error:
            raise ValueError(f"parameter trajectory = {spec!r}: {error}") from None
        self.period_s = period
        self.published = -1
        self.started_at = 0.0  # realtime: monotonic s of the first sample published
        self._last_clock = None
        self.ref_pub = self.create_publisher(TaskSpaceReference, TOPIC_REFERENCE, STREAM_QOS)
        self.path_pub = self.create_publisher(Path, TOPIC_PLANNED_PATH, LATCHED_QOS)
        self.publish_path()
        if self.clock_mode == "lockstep":
            self.create_subscription(ClockMsg, "/clock", self.on_clock, CLOCK_QOS)
        else:
            self.create_timer(
                period, self.realtime_tick, clock=Clock(clock_type=ClockType.STEADY_TIME)
            )
        self.get_logger().info(
            f"trajectory {self.trajectory.name}: {self.trajectory.description}, "
            f"{self.trajectory.n_samples} samples, {self.clock_mode}"
        )

    def publish_path(self) -> None:
        path = Path()
        path.header.frame_id = FRAME_BASE
        path.poses = [
            pose_stamped(pose, reference_message(self.trajectory, n).header.stamp)
            for n, pose in enumerate(self.trajectory.pose)
        ]
        self.path_pub.publish(path)

    def publish_sample(self, n: int) -> None:
        self.ref_pub.publish(reference_message(self.trajectory, n))
        self.published = max(self.published, n)

    def on_clock(self, msg: ClockMsg) -> None:
        n = stamp_to_step(msg.clock.sec, msg.clock.nanosec, self.period_s)
        last = self.trajectory.n_samples - 1
        if n <= self.published and n == self._last_clock:
            if n <= last:
                self.publish_sample(
                    n
                )  # the same instant again: the graph is waiting at n, re-send
            return
        self._last_clock = n
        for k in range(self.published + 1, min(n + self.lookahead, last) + 1):
            self.publish_sample(k)

    def realtime_tick(self) -> None:
        if self.published < 0 and (
            self.ref_pub.get_subscription_count() == 0
            or self.count_publishers(TOPIC_MOTION_COMMAND) == 0
        ):
            return
        # ``lookahead_samples`` ahead of the controller's need, and one more per period of the
        # clock since the first (period_timing.samples_due: a late tick catches up).
        now = time.monotonic()
        if self.published < 0:
            self.started_at = now
        due = samples_due(
            now - self.started_at, self.period_s, self.lookahead, self.trajectory.n_samples
        )
        for k in range(self.published + 1, due + 1):
            self.publish_sample(k)


def main(args=None):
    run_node(TrajectoryGenerator, args)


if __name__ == "__main__":
    main()
