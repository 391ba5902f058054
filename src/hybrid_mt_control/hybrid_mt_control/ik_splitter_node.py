"""`ros2 run hybrid_mt_control ik_splitter`: motion allocation and inverse kinematics (Eq. 24-26).

For each /hmt/motion_command it asks the /hmt/allocate_motion service for (mu_x, mu_y) for the
period's step, splits the command between base and platform and maps the platform part to the
legs (``control_law.split_motion``, the function the in-process simulator calls), then
publishes /hmt/axis_command. Which step is allocated (``allocation_input``: the command's
displacement or the reference increment) and how the platform's x-y share is converted
(``split``) are the machine file's ik_splitter settings (``allocation_split``); each request also
carries the mu sent the period before.

If the service is missing or does not answer within ``allocation_budget_s`` (wall time), the
command goes out with mu = (1, 1) (the paper's "without allocation") in the same cycle, marked
ALLOCATION_FALLBACK and counted in /diagnostics. A step with no x-y part is marked
ALLOCATION_IRRELEVANT. With ``use_allocation`` false no service is asked. Where the budget is
longer than ``allocation_retry_s`` (lockstep), an unanswered request is asked again after that
long (Fast DDS drops an answer whose response path is not matched yet); the first answer to come
back is used. A request that times out opens the breaker (``splitter_policy.AllocationBreaker``):
the following periods take the fallback at once, a probe goes to the service every
``allocation_probe_s`` and its first answer closes the breaker (/diagnostics
``allocation_breaker``, published at once when it changes).

Input gate (``input_gate``): a motion command must be in frame ``hmt_base`` and stamped after
the last one taken; a repeat of one already answered is answered again at most every 50 ms;
what is dropped is counted (``rejected_motion_command``, ``duplicates_dropped``).

Limits enforced here (the card driver enforces its own, independently): every leg command and
every base command must be finite and within ``max_leg_command`` / ``max_base_command`` card
units per period (a per-step speed limit), and no leg at a stroke end (258..308 mm, from the
platform pose) may be driven further out. A command beyond them is not sent: that period's
axis command is a stop instead (every axis zero, ``stop`` true), so the card does not go on
with the previous command until its watchdog; logged, counted in /diagnostics
(``commands_refused``, ``stop_commands``). A malformed motion command (non-finite, out of range)
is dropped and counted: it did not come from a working controller's period.
"""

from __future__ import annotations

import math
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from hybrid_mt_control.allocation_split import (
    command_displacement,
    displacement_per_command,
)
from hybrid_mt_control.control_law import compile_kernels, split_motion
from hybrid_mt_control.graph_interface import (
    FRAME_BASE,
    LOOP_INPUT_QOS,
    SERVICE_ALLOCATE,
    STREAM_QOS,
    TOPIC_AXIS_COMMAND,
    TOPIC_MOTION_COMMAND,
    LogThrottle,
    array_to_vector,
    diagnostic_array,
    machine_stamp,
    run_node,
    vector_to_array,
)
from hybrid_mt_control.input_gate import (
    RejectionLog,
    ResendLimit,
    StampOrder,
    cdr_header,
    stamp_key,
)
from hybrid_mt_control.kinematics import inverse_kinematics
from hybrid_mt_control.machine import load_machine
from hybrid_mt_control.node_cli import IK_SPLITTER
from hybrid_mt_control.node_parameters import declare_parameters
from hybrid_mt_control.period_timing import StageTimer
from hybrid_mt_control.splitter_policy import (
    AllocationBreaker,
    axis_command_refusal,
    band_limited_mu,
    band_text,
    refusal_text,
)
from hybrid_mt_control.validation import frame_refusal, validate_motion_command
from hybrid_mt_msgs.msg import AxisCommand, MotionCommand
from hybrid_mt_msgs.srv import AllocateMotion

#: Below this |dx|, |dy| (mm) a step has no x-y part and the allocation is irrelevant.
XY_STEP_EPS_MM = 1e-12
#: A repeated motion command (the lockstep driver re-sends every 0.2 s) is answered with the
#: axis command sent for it at most this often: a flood of repeats stays a trickle downstream.
RESEND_INTERVAL_S = 0.05
#: Motion commands waiting for the one in flight; beyond it the oldest is dropped (counted).
QUEUE_LIMIT = 50


class IkSplitter(Node):
    def __init__(self):
        super().__init__("ik_splitter")
        # The table in node_cli is the one source of this node's parameters (and of --help).
        values = declare_parameters(self, IK_SPLITTER)
        machine = load_machine(values["machine_file"])
        self.use_allocation = values["use_allocation"]
        self.strategy = values["allocation_strategy"]
        self.budget_s = values["allocation_budget_s"]
        self.retry_s = values["allocation_retry_s"]
        probe_s = values["allocation_probe_s"]
        self.max_leg = values["max_leg_command"]
        self.max_base = values["max_base_command"]
        self.allocation_input = values["allocation_input"]
        self.split = values["split"]
        self.period_s = machine.control_period_s
        self.per_command = displacement_per_command(self.split, self.period_s)
        self.band_mm = values["platform_xy_band_mm"]
        self.band_limited = 0
        self.previous_mu = (1.0, 1.0)  # the allocation's last answer
        self.geometry = machine.geometry
        compile_kernels(self.geometry)
        self.log = LogThrottle(self.get_logger())
        self.client = self.create_client(AllocateMotion, SERVICE_ALLOCATE)
        self.axis_pub = self.create_publisher(AxisCommand, TOPIC_AXIS_COMMAND, STREAM_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # Raw: a repeat or a replay is dropped on its header, before it is decoded.
        self.create_subscription(
            MotionCommand, TOPIC_MOTION_COMMAND, self.on_command, LOOP_INPUT_QOS, raw=True
        )
        self.queue: list[MotionCommand] = []
        self.breaker = AllocationBreaker(probe_s)
        self.probe_future = None
        self.inputs = RejectionLog([TOPIC_MOTION_COMMAND])
        self.command_order = StampOrder()
        self.resend = ResendLimit(RESEND_INTERVAL_S)
        self.reported = None  # (level, breaker) last published on /diagnostics
        # [command, checks done, its allocation step]: the request out, not answered yet
        self.in_flight = None
        self.sent: dict[int, AxisCommand] = {}
        self.fallbacks = self.served = self.irrelevant = self.refused = self.stops = (
            self.retries
        ) = 0
        self.last_refusal = ""
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        # One timer for the budget and the retries, reset once per request and cancelled when it
        # is answered (each timer reset or cancel wakes the executor's timer thread: a second
        # timer cost about 5 % of the lockstep speed). It fires every allocation_retry_s where
        # the budget leaves room for a retry (lockstep), else once, at the end of the budget.
        retrying = 0.0 < self.retry_s < self.budget_s
        check_period_s = self.retry_s if retrying else self.budget_s
        # Never before the budget is spent (1e-9: 2.0 / 0.25 is 8 checks, not 9).
        self.checks_per_budget = max(1, math.ceil(self.budget_s / check_period_s - 1e-9))
        self.deadline_timer = self.create_timer(check_period_s, self.check_deadline, clock=wall)
        self.deadline_timer.cancel()
        self.create_timer(1.0, self.publish_diagnostics, clock=wall)
        # A command started as it came (none queued before it) is timed (docs/graph.md).
        self.timing = StageTimer(("decode", "allocation", "split"))
        self.timed_step: int | None = None

    def on_command(self, raw: bytes) -> None:
        self.timing.begin()
        # Cheapest first: a repeat or a replay is dropped on its header, before it is decoded.
        head = cdr_header(raw)
        if head is None:
            self.refused += 1
            self.last_refusal = self.inputs.reject(
                TOPIC_MOTION_COMMAND, f"{TOPIC_MOTION_COMMAND}: truncated message"
            )
            return
        key, frame_id, step = head
        sent = self.sent.get(step)
        if sent is not None and stamp_key(sent.header.stamp) == key:
            # Re-sent by the controller while the lockstep driver waits: send the answer again.
            if self.resend.allow(step, time.monotonic()):
                self.axis_pub.publish(sent)
            else:
                self.inputs.duplicate()
            return
        waiting = self.queue + ([self.in_flight[0]] if self.in_flight is not None else [])
        if any(m.step_index == step and stamp_key(m.header.stamp) == key for m in waiting):
            self.inputs.duplicate()
            return
        why = frame_refusal(TOPIC_MOTION_COMMAND, frame_id, FRAME_BASE)
        if not why:
            why = self.command_order.refusal(key)
        if not why:
            msg = deserialize_message(raw, MotionCommand)
            why = validate_motion_command(
                vector_to_array(msg.delta_pose),
                vector_to_array(msg.reference_increment),
                vector_to_array(msg.platform_pose),
            )
        if why:
            self.refused += 1
            self.last_refusal = f"step {step}: {why}"
            self.inputs.reject(TOPIC_MOTION_COMMAND, self.last_refusal)
            self.log(
                "warning", "reject", lambda: f"rejected motion command (no motion caused): {why}"
            )
            self.report_if_changed()
            return
        self.command_order.taken(key)
        self.timing.mark("decode")
        self.timed_step = step if not self.queue and self.in_flight is None else None
        self.queue.append(msg)
        if len(self.queue) > QUEUE_LIMIT:
            dropped = self.queue.pop(0)
            self.inputs.reject(
                TOPIC_MOTION_COMMAND, f"step {dropped.step_index}: queue full, dropped"
            )
        self.start_next()

    def start_next(self) -> None:
        if self.in_flight is not None or not self.queue:
            return
        msg = self.queue.pop(0)
        delta = self.allocation_step(msg)
        if abs(delta[0]) <= XY_STEP_EPS_MM and abs(delta[1]) <= XY_STEP_EPS_MM:
            self.irrelevant += 1
            self.finish(msg, (1.0, 1.0), AxisCommand.ALLOCATION_IRRELEVANT)
            return
        if not self.use_allocation:
            self.finish(msg, (1.0, 1.0), AxisCommand.ALLOCATION_IRRELEVANT)
            return
        if self.breaker.open or not self.client.service_is_ready():
            if self.breaker.probe_due(time.monotonic()):
                self.send_probe(msg, delta)
            self.fallbacks += 1
            self.finish(msg, (1.0, 1.0), AxisCommand.ALLOCATION_FALLBACK)
            self.start_next()
            return
        self.in_flight = [msg, 0, delta]
        self.deadline_timer.reset()
        self.send_request(msg, delta)

    def allocation_step(self, msg: MotionCommand) -> np.ndarray:
        """The step [6] (mm, rad) the allocation is asked for (allocation_input)."""
        if self.allocation_input == "command":
            return command_displacement(vector_to_array(msg.delta_pose), self.split, self.period_s)
        return vector_to_array(msg.reference_increment)

    def send_probe(self, msg: MotionCommand, step: np.ndarray) -> None:
        """Breaker open: ask for this period's allocation without waiting for it (the period
        goes out with the fallback); an answer closes the breaker."""
        if self.probe_future is not None and not self.probe_future.done():
            self.client.remove_pending_request(self.probe_future)  # the last probe is lost
        self.probe_future = self.send_request(msg, step, self.on_probe_response)

    def on_probe_response(self, future) -> None:
        response = future.result()
        if response is not None and response.success and self.breaker.answered():
            self.get_logger().info("allocation service answers again: breaker closed")
            self.report_if_changed()

    def send_request(self, msg: MotionCommand, step: np.ndarray, on_done=None):
        request = AllocateMotion.Request(
            step_index=msg.step_index,
            delta_pose=array_to_vector(step),
            platform_pose=msg.platform_pose,
            strategy=self.strategy,
            previous_mu_x=self.previous_mu[0],
            previous_mu_y=self.previous_mu[1],
        )
        future = self.client.call_async(request)
        future.add_done_callback(on_done or (lambda f, m=msg: self.on_response(m, f)))
        return future

    def on_response(self, msg: MotionCommand, future) -> None:
        if self.in_flight is None or self.in_flight[0] is not msg:
            return  # already sent with the fallback
        self.in_flight = None
        self.deadline_timer.cancel()
        response = future.result()
        if (
            response is None
            or not response.success
            or not (0.0 <= response.mu_x <= 1.0 and 0.0 <= response.mu_y <= 1.0)
        ):
            self.fallbacks += 1
            why = "no response" if response is None else (response.message or "mu outside [0, 1]")
            self.log(
                "warning",
                "allocation_refused",
                lambda: f"allocation for step {msg.step_index} refused ({why}): mu = (1, 1)",
            )
            self.finish(msg, (1.0, 1.0), AxisCommand.ALLOCATION_FALLBACK)
        else:
            self.served += 1
            source = (
                AxisCommand.ALLOCATION_SERVICE
                if response.allocation_relevant
                else AxisCommand.ALLOCATION_IRRELEVANT
            )
            self.finish(msg, (response.mu_x, response.mu_y), source)
        self.start_next()

    def check_deadline(self) -> None:
        """The request out has not been answered for another check period: ask again (the
        first answer to come back is used, a later one ignored) or, at the end of the budget,
        send the command with the fallback mu = (1, 1)."""
        if self.in_flight is None:
            self.deadline_timer.cancel()
            return
        self.in_flight[1] += 1
        msg = self.in_flight[0]
        if self.in_flight[1] < self.checks_per_budget:
            self.retries += 1
            self.log(
                "warning",
                "retry",
                lambda: (
                    f"allocation for step {msg.step_index}: no answer "
                    f"after {self.retry_s * 1e3:g} ms, asking again"
                ),
            )
            self.send_request(msg, self.in_flight[2])
            return
        self.deadline_timer.cancel()
        self.in_flight = None
        self.fallbacks += 1
        self.log(
            "warning",
            "late",
            lambda: (
                f"allocation for step {msg.step_index} late "
                f"(> {self.budget_s * 1e3:g} ms): mu = (1, 1)"
            ),
        )
        if self.breaker.timed_out(time.monotonic()):
            self.get_logger().error(
                f"allocation service did not answer step {msg.step_index} within "
                f"{self.budget_s * 1e3:g} ms: breaker open, fallback mu = (1, 1) at once, "
                f"probing every {self.breaker.probe_period_s:g} s"
            )
        self.finish(msg, (1.0, 1.0), AxisCommand.ALLOCATION_FALLBACK)
        self.report_if_changed()
        self.start_next()

    def refusal(self, step: int, legs, base, platform) -> str:
        """Why the axis commands of ``step`` must not go out (splitter_policy), or ''."""
        lengths = inverse_kinematics(platform, self.geometry)
        g = self.geometry
        code, axis = axis_command_refusal(
            legs, base, lengths, self.max_leg, self.max_base, g.stroke_min_mm, g.stroke_max_mm
        )
        return refusal_text(
            step,
            code,
            axis,
            legs,
            base,
            lengths,
            self.max_leg,
            self.max_base,
            g.stroke_min_mm,
            g.stroke_max_mm,
        )

    def finish(self, msg: MotionCommand, mu, source: int) -> None:
        timed = msg.step_index == self.timed_step
        if timed:
            self.timing.mark("allocation")  # the service's round trip, or none
        platform = vector_to_array(msg.platform_pose)
        command = vector_to_array(msg.delta_pose)
        applied = np.empty(2)
        band = band_limited_mu(
            np.array(mu, dtype=float),
            command[:2] * self.per_command[:2],
            platform[:2],
            self.band_mm,
            applied,
        )
        if band > 0:
            self.band_limited += 1
        legs, base = split_motion(command, applied, platform, self.geometry, self.split)
        why = (
            band_text(msg.step_index, -1 - band, platform, self.band_mm)
            if band < 0
            else self.refusal(msg.step_index, legs, base, platform)
        )
        out = AxisCommand()
        out.header = msg.header
        out.step_index = msg.step_index
        if why:
            # Not the command, and not silence either: the card would keep executing the last
            # accepted command until its watchdog. Every axis is commanded to stop instead, and
            # the period is marked. (Lockstep also goes on: the driver gets its step.)
            self.refused += 1
            self.stops += 1
            self.last_refusal = why
            self.log("error", "refused", lambda: f"not sent, all axes stopped: {why}")
            out.leg_command, out.base_command = [0.0] * 6, [0.0] * 2
            out.stop = True
        else:
            out.leg_command = [float(v) for v in legs]
            out.base_command = [float(v) for v in base]
        out.mu_x, out.mu_y = float(applied[0]), float(applied[1])
        self.previous_mu = (float(mu[0]), float(mu[1]))  # the allocation's answer, as asked
        out.allocation_source = source
        self.axis_pub.publish(out)
        if timed:
            self.timing.mark("split")
            self.timing.end()
            self.timed_step = None
        self.sent[out.step_index] = out
        self.sent.pop(out.step_index - 5, None)
        self.report_if_changed()

    def health(self) -> tuple[int, str]:
        """(level, breaker state): what a change of is published at once."""
        warn = self.fallbacks or self.refused or self.breaker.open
        return (DiagnosticStatus.WARN if warn else DiagnosticStatus.OK), self.breaker.state

    def report_if_changed(self) -> None:
        if self.health() != self.reported:
            self.publish_diagnostics()

    def publish_diagnostics(self) -> None:
        status = DiagnosticStatus(name="hmt: ik_splitter", hardware_id="ik_splitter")
        self.reported = self.health()
        status.level = self.reported[0]
        status.message = (
            f"allocation service not answering: fallback mu = (1, 1), probing every "
            f"{self.breaker.probe_period_s:g} s"
            if self.breaker.open
            else self.last_refusal or ("allocation fallbacks" if self.fallbacks else "ok")
        )
        self.diag_pub.publish(
            diagnostic_array(
                self,
                status,
                {
                    "allocations_served": str(self.served),
                    "allocation_fallbacks": str(self.fallbacks),
                    "allocation_retries": str(self.retries),
                    "allocation_irrelevant": str(self.irrelevant),
                    "commands_refused": str(self.refused),
                    "stop_commands": str(self.stops),
                    "band_limited_periods": str(self.band_limited),
                    "allocation_input": self.allocation_input,
                    "split": self.split,
                    "allocation_breaker": self.breaker.state,
                    "breaker_trips": str(self.breaker.trips),
                    "breaker_probes": str(self.breaker.probes),
                    **self.inputs.values(),
                    **self.timing.summary(),
                },
                # The stamp of the last motion command taken (machine time in lockstep), 0 first.
                machine_stamp(self.command_order.last),
            )
        )


def main(args=None):
    run_node(IkSplitter, args)


if __name__ == "__main__":
    main()
