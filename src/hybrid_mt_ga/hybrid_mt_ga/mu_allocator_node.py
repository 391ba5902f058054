"""`ros2 run hybrid_mt_ga mu_allocator`: the motion allocation service (Sec. 3.3, Eq. 8-14).

Serves /hmt/allocate_motion (hybrid_mt_msgs/AllocateMotion): for a planned step and the current
platform pose it returns (mu_x, mu_y) minimising the platform's leg motion, computed by
``allocation.allocate`` (the function the in-process simulator's allocator calls).

Parameters: ``strategy`` (ga, exact, fixed; a request may name another), ``seed`` (with the
request's step index it fixes the GA's random stream, so answers do not depend on call order),
``fixed_mu`` (the constant of "fixed"), and the GA's options: ``profile`` recommended (the
default, machine.yaml), paper or custom, whose ``warm_start`` and ``change_weight`` are read
only then (``allocation.ga_options_for_profile``; the departures use the request's previous
mu). A malformed request (non-finite numbers, unknown
strategy) is answered with success = false and the reason; the node keeps serving.
"""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from hybrid_mt_control.graph_interface import (
    SERVICE_ALLOCATE,
    LogThrottle,
    diagnostic_array,
    machine_stamp,
    run_node,
    step_to_stamp,
    vector_to_array,
)
from hybrid_mt_control.machine import load_machine
from hybrid_mt_control.node_parameters import declare_parameters
from hybrid_mt_control.validation import validate_allocation_request
from hybrid_mt_ga.allocation import (
    STRATEGIES,
    allocate,
    compile_kernels,
    ga_options_for_profile,
)
from hybrid_mt_ga.node_cli import MU_ALLOCATOR
from hybrid_mt_msgs.srv import AllocateMotion


class MuAllocator(Node):
    def __init__(self):
        super().__init__("mu_allocator")
        # The table in node_cli is the one source of this node's parameters (and of --help).
        values = declare_parameters(self, MU_ALLOCATOR)
        self.strategy = values["strategy"]
        self.seed = values["seed"]
        self.fixed_mu = list(values["fixed_mu"])
        self.profile = values["profile"]
        try:
            self.ga_options = ga_options_for_profile(
                self.profile, values["warm_start"], values["change_weight"]
            )
        except ValueError as exc:
            raise ValueError(f"parameter {exc}") from None
        machine = load_machine(values["machine_file"])
        self.geometry = machine.geometry
        self.period_s = machine.control_period_s  # the /diagnostics stamp: step n at nT
        compile_kernels(self.geometry)
        self.log = LogThrottle(self.get_logger())
        self.served = self.rejected = 0
        self.last_step: int | None = None  # of the last request served
        self.solve_times: list[float] = []
        self.last_reject = ""
        self.create_service(AllocateMotion, SERVICE_ALLOCATE, self.on_request)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(
            1.0, self.publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        departures = self.ga_options.describe() or "the paper's GA"
        self.get_logger().info(
            f"mu_allocator ready: strategy {self.strategy}, seed {self.seed}, "
            f"profile {self.profile} ({departures})"
        )

    def on_request(self, request: AllocateMotion.Request, response: AllocateMotion.Response):
        strategy = request.strategy or self.strategy
        delta = vector_to_array(request.delta_pose)
        pose = vector_to_array(request.platform_pose)
        try:
            if strategy not in STRATEGIES:
                raise ValueError(f"strategy must be one of {STRATEGIES} or '', got {strategy!r}")
            why = validate_allocation_request(delta, pose)
            if why:
                raise ValueError(why)
            result = allocate(
                strategy,
                delta,
                pose,
                self.geometry,
                seed=self.seed,
                step_index=request.step_index,
                fixed_mu=self.fixed_mu,
                ga_options=self.ga_options,
                previous_mu=(request.previous_mu_x, request.previous_mu_y),
            )
        except ValueError as exc:
            self.rejected += 1
            self.last_reject = str(exc)
            why = str(exc)
            self.log(
                "warning",
                "reject",
                lambda: f"rejected allocation request for step {request.step_index}: {why}",
            )
            response.success = False
            response.message = str(exc)
            response.mu_x = response.mu_y = 1.0
            response.strategy = strategy
            if self.rejected == 1:  # OK -> WARN: published at once, not at the heartbeat
                self.publish_diagnostics()
            return response
        self.served += 1
        self.last_step = int(request.step_index)
        self.solve_times.append(result.solve_time_s)
        del self.solve_times[:-1000]  # bounded: the last 1000 solves for /diagnostics
        response.success = True
        response.message = result.message
        response.mu_x, response.mu_y = float(result.mu_x), float(result.mu_y)
        response.objective_mm2 = float(result.objective_mm2)
        response.objective_without_allocation_mm2 = float(result.objective_without_allocation_mm2)
        response.allocation_relevant = bool(result.relevant)
        response.strategy = result.strategy
        response.evaluations = int(result.evaluations)
        response.solve_time_s = float(result.solve_time_s)
        return response

    def publish_diagnostics(self) -> None:
        times = np.array(self.solve_times[-1000:]) * 1e3
        status = DiagnosticStatus(name="hmt: mu_allocator", hardware_id="mu_allocator")
        status.level = DiagnosticStatus.WARN if self.rejected else DiagnosticStatus.OK
        status.message = f"last rejected: {self.last_reject}" if self.rejected else "ok"
        if times.size:
            status.values += [
                KeyValue(key="solve_time_median_ms", value=f"{np.median(times):.4f}"),
                KeyValue(key="solve_time_max_ms", value=f"{times.max():.4f}"),
            ]
        self.diag_pub.publish(
            diagnostic_array(
                self,
                status,
                {
                    "strategy": self.strategy,
                    "ga_profile": self.profile,
                    "ga_departures": self.ga_options.describe() or "none (the paper's GA)",
                    "requests_served": str(self.served),
                    "requests_rejected": str(self.rejected),
                },
                # Machine time: the last request's step (a request carries a step, no stamp).
                machine_stamp(
                    None
                    if self.last_step is None
                    else step_to_stamp(self.last_step, self.period_s)
                ),
            )
        )


def main(args=None):
    run_node(MuAllocator, args)


if __name__ == "__main__":
    main()
