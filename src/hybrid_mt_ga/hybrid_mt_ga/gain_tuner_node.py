"""`ros2 run hybrid_mt_ga gain_tuner`: the offline loop-wise gain tuner as a ROS 2 action server.

Serves /hmt/tune_gains (hybrid_mt_msgs/TuneGains): a goal names a trajectory (one, two, three
or a CSV path on this machine) or several (a family: one gains set over them all), the GA
settings and the law profile (tracking_p or paper); the server runs ``tune_loopwise`` (the
batch closed-loop simulator, the same call as ``tune_offline``) and publishes one feedback per
evaluated generation. docs/tuning-action.md is the contract.

* Goals are validated in the goal callback by ``tuning_goal.resolve_goal`` (the client runs the
  same function first, since a rejection carries no reason); an invalid goal is REJECTED, the
  reason logged and published on /diagnostics (``last_rejection``). One goal at a time: a goal
  arriving while one runs is rejected the same way.
* Cancel: the GA's callback returns False at the next generation, the tuner returns the best so
  far, and the goal ends CANCELED with success = false, message "cancelled", the best-so-far
  gains and the levels tuned so far.
* Gains that are not usable (tuning.LevelOutcome.usable: no certificate, or no finite cost):
  the goal ends ABORTED with success = false and message "nothing usable: <reason>" (the words
  of tune_offline's refusal), the gains and levels still in the result for a client to judge.
* SIGINT / SIGTERM: a running goal stops at its next generation and ends ABORTED with the best
  so far (sent to the client), then the node exits.
* Parameter ``orientation_weight_mm_per_rad`` (0 = the platform radius, tune_loopwise's
  default) weighs the orientation IAE in the cost of trajectories that move both parts.
"""

from __future__ import annotations

import signal
import threading
import time
from typing import Optional

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions

from hybrid_mt_control.gains import LEVEL_NAMES, Gains
from hybrid_mt_control.graph_interface import (
    ACTION_TUNE,
    end_process_middleware,
    init_or_refuse,
    refuse,
    startup_refusal,
)
from hybrid_mt_control.node_parameters import declare_parameters
from hybrid_mt_ga.closed_loop import MachineModel
from hybrid_mt_ga.engine import GenerationRecord
from hybrid_mt_ga.node_cli import GAIN_TUNER
from hybrid_mt_ga.tuning import LevelOutcome, genome_gains
from hybrid_mt_ga.tuning_goal import GoalError, TuningJob, goal_label, resolve_goal
from hybrid_mt_ga.tuning_messages import gains_to_msg, outcome_to_result, unusable_message
from hybrid_mt_msgs.action import TuneGains

#: Feedback comes once per generation, possibly fast (small populations, short trajectories);
#: a deep reliable history keeps a briefly slow client from losing any (clients use the same).
FEEDBACK_QOS = QoSProfile(depth=1000)
MESSAGE_CANCELLED = "cancelled"
#: At shutdown, how long to wait for a running goal to stop at its next generation.
SHUTDOWN_GRACE_S = 10.0


class BestSoFar:
    """The full gain set of the best individual the GA has seen so far in the level being tuned,
    rebuilt from its generation records exactly as tune_level builds it (tuning.genome_gains: the
    families of the level and law on its tuned axes, the other gains from the results of the
    levels before). A level whose GA found nothing better than its incumbent ends with the
    incumbent (its result says so), not with this."""

    def __init__(self, job: TuningJob):
        self.paths, self.law = job.paths, job.law
        self.previous = job.fixed if job.fixed is not None else Gains.zeros()
        self.level: Optional[int] = None
        self.cost = np.inf
        self.gains: Optional[Gains] = None

    def finished(self, outcome: LevelOutcome) -> None:
        """A level ended: the next builds on its result (the GA's best or the kept incumbent)."""
        self.previous, self.level, self.gains = outcome.gains, None, None

    def update(self, level: int, record: GenerationRecord) -> Gains:
        if level != self.level:
            self.level, self.gains = level, None
        if self.gains is None or record.best_cost < self.cost:  # run_ga's rule for the best
            base = self.previous.at_level(level)
            values = np.asarray(record.best_values, dtype=float)[None]
            best = genome_gains(base, values, self.paths, level, self.law).member(0)
            self.cost, self.gains = record.best_cost, best
        return self.gains


# -- the node ------------------------------------------------------------------------------------


class GainTuner(Node):
    def __init__(self):
        super().__init__("gain_tuner")
        # The table in node_cli is the one source of this node's parameters (and of --help).
        weight = declare_parameters(self, GAIN_TUNER)["orientation_weight_mm_per_rad"]
        self.orientation_weight = float(weight) if weight > 0.0 else None
        self.machine = MachineModel()
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._job: Optional[TuningJob] = None  # the accepted goal, until its execution ends
        self._progress = ""
        self.counts = dict.fromkeys(
            ("accepted", "rejected", "succeeded", "unusable", "cancelled", "aborted"), 0
        )
        self.last_rejection = ""
        self._last_event_rejected = False
        group = ReentrantCallbackGroup()
        self._server = ActionServer(
            self,
            TuneGains,
            ACTION_TUNE,
            execute_callback=self.execute,
            goal_callback=self.on_goal,
            cancel_callback=self.on_cancel,
            callback_group=group,
            feedback_pub_qos_profile=FEEDBACK_QOS,
        )
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(
            1.0,
            self.publish_diagnostics,
            callback_group=group,
            clock=Clock(clock_type=ClockType.STEADY_TIME),
        )
        self.get_logger().info(f"gain_tuner ready on {ACTION_TUNE}")

    @property
    def busy(self) -> bool:
        return self._job is not None

    def stop(self) -> None:
        """Make a running tuning return its best so far (at shutdown)."""
        self._stopping.set()

    # -- goal, cancel ------------------------------------------------------------------------

    def on_goal(self, goal: TuneGains.Goal) -> GoalResponse:
        with self._lock:
            try:
                if self._stopping.is_set():
                    raise GoalError("gain_tuner is shutting down")
                if self._job is not None:
                    raise GoalError(
                        f"busy: one goal at a time, and a goal is running "
                        f"({self._progress or self._job.describe()})"
                    )
                job = resolve_goal(goal, self.machine)
            except GoalError as exc:
                self.counts["rejected"] += 1
                self.last_rejection = str(exc)
                self._last_event_rejected = True
                reason = str(exc)
            else:
                self._job = job
                self.counts["accepted"] += 1
                self._last_event_rejected = False
                reason = None
        if reason is not None:
            self.get_logger().warning(f"rejected goal ({goal_label(goal)}): {reason}")
            self.publish_diagnostics()
            return GoalResponse.REJECT
        self.get_logger().info(f"accepted goal: {job.describe()}")
        return GoalResponse.ACCEPT

    def on_cancel(self, _goal_handle) -> CancelResponse:
        self.get_logger().info("cancel requested: stopping after the current generation")
        return CancelResponse.ACCEPT

    # -- execution -----------------------------------------------------------------------------

    def execute(self, goal_handle) -> TuneGains.Result:
        job = self._job
        try:
            return self._execute(goal_handle, job)
        finally:
            with self._lock:
                self._job = None
                self._progress = ""

    def _execute(self, goal_handle, job: TuningJob) -> TuneGains.Result:
        best = BestSoFar(job)
        generations = job.settings.generations
        failure: list[str] = []

        def on_generation(level: int, generation: int, record: GenerationRecord):
            feedback = TuneGains.Feedback(
                control_level=level,
                generation=generation + 1,
                generations=generations,
                best_cost=float(record.best_cost),
                mean_cost=float(record.mean_cost),
                best_cost_so_far=float(record.best_cost_so_far),
                best_gains=gains_to_msg(best.update(level, record)),
                evaluations=int(record.evaluations),
            )
            try:
                goal_handle.publish_feedback(feedback)
            except Exception as exc:  # noqa: BLE001 - e.g. the context is gone: stop tuning
                failure.append(f"feedback could not be published: {exc}")
                return False
            self._progress = (
                f"{job.label}, {LEVEL_NAMES[level]} generation "
                f"{generation + 1}/{generations}, best cost so far "
                f"{record.best_cost_so_far:.6g}"
            )
            if goal_handle.is_cancel_requested or self._stopping.is_set():
                return False
            return None

        started = time.perf_counter()
        try:
            outcome = job.run(
                self.machine, self.orientation_weight, on_generation, on_level=best.finished
            )
        except Exception as exc:  # noqa: BLE001 - report any failure as an aborted goal
            self.get_logger().error(f"tuning failed: {exc!r}")
            self.counts["aborted"] += 1
            goal_handle.abort()
            return TuneGains.Result(success=False, message=f"failed: {exc}")
        wall = time.perf_counter() - started
        result = outcome_to_result(outcome, wall)
        levels = ", ".join(LEVEL_NAMES[lv.level] for lv in outcome.levels)
        if outcome.cancelled and goal_handle.is_cancel_requested:
            result.success, result.message = False, MESSAGE_CANCELLED
            self.counts["cancelled"] += 1
            goal_handle.canceled()
            self.get_logger().info(
                f"goal cancelled after {outcome.evaluations} evaluations "
                f"({wall:.1f} s); returned the best so far ({levels})"
            )
        elif outcome.cancelled:  # the server is shutting down, or feedback failed
            reason = failure[0] if failure else "gain_tuner is shutting down"
            result.success, result.message = False, f"aborted: {reason}"
            self.counts["aborted"] += 1
            goal_handle.abort()
            self.get_logger().warning(
                f"goal aborted ({reason}); returned the best so far ({levels})"
            )
        elif not outcome.usable:  # ran to its end, but the controller cannot use these gains
            result.success, result.message = False, unusable_message(outcome)
            self.counts["unusable"] += 1
            goal_handle.abort()
            self.get_logger().warning(f"{job.label}: {result.message} ({levels})")
        else:
            result.success = True
            result.message = f"tuned {job.label}: {levels}"
            self.counts["succeeded"] += 1
            goal_handle.succeed()
            self.get_logger().info(
                f"{result.message} ({outcome.evaluations} evaluations, {wall:.1f} s)"
            )
        return result

    # -- diagnostics ---------------------------------------------------------------------------

    def publish_diagnostics(self) -> None:
        if not rclpy.ok():
            return
        with self._lock:
            running = self._job is not None
            progress = self._progress or (self._job.describe() if running else "")
            counts = dict(self.counts)
            last_rejection, rejected_last = self.last_rejection, self._last_event_rejected
        status = DiagnosticStatus(name="hmt: gain_tuner", hardware_id="gain_tuner")
        if rejected_last:
            status.level = DiagnosticStatus.WARN
            status.message = f"last goal rejected: {last_rejection}"
        else:
            status.level = DiagnosticStatus.OK
            status.message = f"tuning: {progress}" if running else "idle"
        status.values = [
            KeyValue(key="state", value="tuning" if running else "idle"),
            KeyValue(key="progress", value=progress),
        ]
        status.values += [KeyValue(key=f"goals_{k}", value=str(v)) for k, v in counts.items()]
        status.values.append(KeyValue(key="last_rejection", value=last_rejection))
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        try:
            self.diag_pub.publish(msg)
        except Exception:  # noqa: BLE001 - the context may be shutting down
            pass


def main(args=None):
    # Our own SIGINT/SIGTERM handling: rclpy's would invalidate the context at once, and a
    # running goal could then neither finish nor send its result. Here a signal stops the
    # goal at its next generation, the client gets the best so far (ABORTED), then we exit.
    init_or_refuse(args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    node = None
    executor = MultiThreadedExecutor(num_threads=4)
    try:
        try:
            node = GainTuner()
        except (ValueError, InvalidParameterValueException, InvalidParameterTypeException) as e:
            refuse(startup_refusal(e))  # one line, exit 2, before the action server exists
        executor.add_node(node)
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
        node.stop()
        if node.busy:
            deadline = time.monotonic() + SHUTDOWN_GRACE_S
            while rclpy.ok() and node.busy and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            deadline = time.monotonic() + 0.5  # let the result response go out
            while rclpy.ok() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.stop()
        executor.shutdown(timeout_sec=SHUTDOWN_GRACE_S)
        end_process_middleware(node)


if __name__ == "__main__":
    main()
