"""Conformance suite of the card-driver contract (docs/card-driver-contract.md, section 9).

Any card driver, the simulated PCI-8134 or a real one, is checked by starting its executable as
a real process (``<package prefix>/lib/<package>/<executable>``, as ``ros2 run`` finds it, node
name ``pci8134_sim`` as the launch file names it) in an isolated ROS domain and talking to it
over DDS from a probe node in this process (its own rclpy ``Context`` and domain id).

Run it with the command line (``hybrid_mt_sim.check_card_driver``)::

    ros2 run hybrid_mt_sim check_card_driver --package my_pkg --executable my_driver

or from Python: ``conformance_runner.run_checks`` with a :class:`DriverSpec`. Every check is a
function of a started :class:`DriverSession` that raises ``AssertionError`` (with a one-line
reason) when the driver breaks the contract, or :class:`Skip` when the check does not apply;
``conformance_checks.CHECKS`` lists them in the order they run. A driver for real hardware runs
the realtime part only (lockstep needs a driver that owns time, i.e. a simulation).

All lockstep checks are exact (the simulated time is integer). The realtime checks use generous
bounds (rates 0.8..1.2 x nominal, gaps under 200 ms, displacement ratios) because CI machines
are noisy.

Isolation: the checks of one clock mode share one driver process (starting one costs 1-3 s);
only ``command_moves_axes_after_the_card_latency`` (lockstep) and ``commands_move_the_axes``
(realtime) send non-zero commands, and they run last, so every other check sees the axes at
rest. The watchdog and the stop checks start a driver of their own, at rest.

This module: the driver process, its session and the probe. The checks: conformance_shared,
conformance_lockstep, conformance_realtime; their registry: conformance_checks; running them:
conformance_runner.
"""

from __future__ import annotations

import fcntl
import itertools
import os
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from hybrid_mt_control import graph_interface as gi
from hybrid_mt_msgs.msg import AxisCommand
from hybrid_mt_sim.conformance_common import (
    DEFAULT_NODE_NAME,
    DEFAULT_STARTUP_TIMEOUT_S,
    candidate_domains,
    user_domain,
)

#: Parameters every card driver declares (the contract's "parameters" section).
CONTRACT_PARAMETERS = (
    "clock_mode",
    "control_period_s",
    "card_cycle_s",
    "scale_resolution_mm",
    "max_command",
    "start_trajectory",
)
#: Optional ones: read if declared (a simulated driver's start pose, the realtime watchdog).
OPTIONAL_PARAMETERS = ("initial_platform_pose", "initial_base_xy_mm", "command_timeout_s")
DRIVER_STATUS_PREFIX = "hmt: "
# The subscription profile of the loop's own nodes. graph_interface may (LOOP_QOS) or may not
# distinguish it from the publishers' STREAM_QOS; the suite follows whatever it defines.
LOOP_QOS = getattr(gi, "LOOP_QOS", gi.STREAM_QOS)
OBSERVER_QOS = getattr(gi, "OBSERVER_QOS", gi.STREAM_QOS)
#: Lock files shared with test/conftest.py: a domain is held by one check or graph test at once.
DOMAIN_LOCK = "/tmp/hmt-ros-domain-{}.lock"


class Skip(Exception):
    """The check does not apply to this driver (the reason says why)."""


# -- ROS domains ---------------------------------------------------------------------------------
_attempts = itertools.count()


def lock_domain(domain_id: int):
    """An exclusive lock on the domain among the checks and graph tests, or None if held."""
    handle = open(DOMAIN_LOCK.format(domain_id), "w")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        return None
    return handle


def open_isolated_probe(domain_id: int | None = None, listen_s: float = 0.5) -> "Probe":
    """A probe in a ROS domain where no node is seen for ``listen_s``: two graphs in one domain
    see each other's traffic, and a crowded localhost domain can leave late participants
    undiscovered. Without ``domain_id``, the first of :func:`candidate_domains` that no other
    check or test holds and that is quiet; with it, that domain (the caller holds its lock),
    once nodes left over in it have gone (up to 5 s)."""
    if domain_id is not None:
        probe = Probe(domain_id)
        probe.spin_until(lambda: not probe.foreign_nodes(), 5.0)
        foreign = probe.foreign_nodes()
        if foreign:
            probe.close()
            raise AssertionError(f"ROS domain {domain_id} has other nodes in it: {foreign}")
        return probe
    avoid = user_domain()
    for candidate in candidate_domains(os.getpid(), avoid, next(_attempts)):
        lock = lock_domain(candidate)
        if lock is None:
            continue
        probe = Probe(candidate, lock)
        probe.spin_for(listen_s)
        if not probe.foreign_nodes():
            return probe
        probe.close()
    raise AssertionError(f"no free ROS domain (every valid one but {avoid} is busy)")


@dataclass(frozen=True)
class DriverSpec:
    """A driver executable under test and how to start it.

    ``params`` are (name, YAML text) pairs, written to a parameter file of their own after
    ``params_files`` (later files win; ``clock_mode`` is set by the suite). ``expect_*`` are
    optional extra expectations: ``expect_card_cycle_s`` is compared with the declared
    ``card_cycle_s``; ``expect_start_mm`` (simulated drivers) are the 8 axis positions, mm, of
    the first lockstep readings.
    """

    package: str
    executable: str
    executable_path: Path
    params: Sequence[tuple[str, str]] = ()
    params_files: Sequence[str] = ()
    node_name: str = DEFAULT_NODE_NAME
    expect_card_cycle_s: float | None = None
    expect_start_mm: Sequence[float] | None = None
    startup_timeout_s: float = DEFAULT_STARTUP_TIMEOUT_S

    def parameter_file_text(self, clock_mode: str) -> str:
        """The ``-p`` values as a ROS parameter file keyed by the node name (rclpy lets a
        name-specific entry win over a ``/**`` one whatever the file order)."""
        lines = [f"{self.node_name}:", "  ros__parameters:"]
        for name, value in self.params:
            if name != "clock_mode":
                lines.append(f"    {name}: {value}")
        lines.append(f"    clock_mode: {clock_mode}")
        return "\n".join(lines) + "\n"

    def command(self, parameter_file: Path) -> list[str]:
        cmd = [str(self.executable_path), "--ros-args", "-r", f"__node:={self.node_name}"]
        for file in [*self.params_files, str(parameter_file)]:
            cmd += ["--params-file", file]
        return cmd

    def label(self) -> str:
        return f"{self.package}/{self.executable}"


# -- records ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Reading:
    seq: int  # order of arrival at the probe (shared with the other records)
    wall: float  # time.monotonic() at arrival
    stamp_ns: int
    names: tuple
    positions: tuple
    n_velocity: int
    n_effort: int


@dataclass(frozen=True)
class ClockRecord:
    seq: int
    wall: float
    ns: int


@dataclass(frozen=True)
class DiagRecord:
    seq: int
    wall: float
    level: int
    name: str
    message: str
    values: dict


@dataclass(frozen=True)
class SentCommand:
    seq: int
    wall: float
    step: int


def _stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class Probe:
    """The checking side: one rclpy context in the driver's domain, recording what it receives."""

    def __init__(self, domain_id: int, lock=None):
        self.domain_id = domain_id
        self._lock = lock  # released by close()
        self.context = Context()
        # args=[]: this process's own command line is not ROS arguments.
        rclpy.init(args=[], context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(f"hmt_conformance_probe_{domain_id}", context=self.context)
        # A node that follows /clock as any use_sim_time node does (rclpy's own /clock QoS).
        self.sim_time_node = rclpy.create_node(
            f"hmt_conformance_sim_time_{domain_id}",
            context=self.context,
            parameter_overrides=[Parameter("use_sim_time", Parameter.Type.BOOL, True)],
        )
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.sim_time_node)
        self._seq = itertools.count()
        self.readings: list[Reading] = []  # received as the loop's nodes subscribe
        self.observed: list[Reading] = []  # received as an observer subscribes
        self.clocks: list[ClockRecord] = []
        self.diagnostics: list[DiagRecord] = []
        self.sent: list[SentCommand] = []
        n = self.node
        n.create_subscription(ClockMsg, "/clock", self._on_clock, gi.CLOCK_QOS)
        n.create_subscription(
            JointState,
            gi.TOPIC_JOINT_STATES,
            lambda m: self.readings.append(self._reading(m)),
            LOOP_QOS,
        )
        n.create_subscription(
            JointState,
            gi.TOPIC_JOINT_STATES,
            lambda m: self.observed.append(self._reading(m)),
            OBSERVER_QOS,
        )
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)
        # Published as the IK splitter publishes it.
        self.command_pub = n.create_publisher(AxisCommand, gi.TOPIC_AXIS_COMMAND, gi.STREAM_QOS)

    def mark(self) -> int:
        """A sequence number: records received after now have a larger one."""
        return next(self._seq)

    # -- callbacks --------------------------------------------------------------------------------
    def _reading(self, msg: JointState) -> Reading:
        return Reading(
            next(self._seq),
            time.monotonic(),
            _stamp_ns(msg.header.stamp),
            tuple(msg.name),
            tuple(float(p) for p in msg.position),
            len(msg.velocity),
            len(msg.effort),
        )

    def _on_clock(self, msg: ClockMsg) -> None:
        self.clocks.append(ClockRecord(next(self._seq), time.monotonic(), _stamp_ns(msg.clock)))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if status.name.startswith(DRIVER_STATUS_PREFIX) and "commands_rejected" in values:
                self.diagnostics.append(
                    DiagRecord(
                        next(self._seq),
                        time.monotonic(),
                        int.from_bytes(status.level, "little")
                        if isinstance(status.level, bytes)
                        else int(status.level),
                        status.name,
                        status.message,
                        values,
                    )
                )

    # -- driving ----------------------------------------------------------------------------------
    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, deadline - time.monotonic())))

    def spin_until(
        self,
        predicate: Callable[[], bool],
        timeout_s: float,
        alive: Callable[[], None] | None = None,
    ) -> bool:
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                return False
            if alive is not None:
                alive()
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def send(
        self, step: int, legs=(0.0,) * 6, base=(0.0,) * 2, stamp_ns: int = 0, stop: bool = False
    ) -> None:
        msg = AxisCommand()
        msg.stop = bool(stop)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        msg.header.frame_id = gi.FRAME_BASE
        msg.step_index = int(step)
        msg.leg_command = [float(v) for v in legs]
        msg.base_command = [float(v) for v in base]
        msg.mu_x = msg.mu_y = 1.0
        msg.allocation_source = AxisCommand.ALLOCATION_FALLBACK
        self.command_pub.publish(msg)
        self.sent.append(SentCommand(next(self._seq), time.monotonic(), int(step)))

    def get_parameters(
        self, node_name: str, names: Sequence[str], timeout_s: float = 10.0
    ) -> dict:
        """Declared parameter values of a node (None for a name it does not declare)."""
        client = self.node.create_client(GetParameters, f"/{node_name}/get_parameters")
        try:
            if not client.wait_for_service(timeout_sec=timeout_s):
                raise AssertionError(f"/{node_name}/get_parameters is not available")
            # Retried: Fast DDS can match the request path before the response path and then
            # drops the first answer ("failed to send response (timeout)", seen under load).
            for _ in range(3):
                future = client.call_async(GetParameters.Request(names=list(names)))
                if self.spin_until(future.done, timeout_s / 3):
                    break
            else:
                raise AssertionError(f"/{node_name}/get_parameters did not answer")
            values = future.result().values
        finally:
            self.node.destroy_client(client)
        return {
            name: (
                None if v.type == ParameterType.PARAMETER_NOT_SET else parameter_value_to_python(v)
            )
            for name, v in zip(names, values)
        }

    def foreign_nodes(self) -> list[str]:
        own = {self.node.get_name(), self.sim_time_node.get_name()}
        return [n for n in self.node.get_node_names() if n not in own]

    def close(self) -> None:
        self.executor.shutdown()
        self.sim_time_node.destroy_node()
        self.node.destroy_node()
        self.context.try_shutdown()
        if self._lock is not None:
            self._lock.close()
            self._lock = None


def driver_environment(domain_id: int) -> dict:
    """The driver's environment: ours (the probe reads the same discovery settings from
    os.environ) in the session's domain, without static peers that could reach other hosts."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["PYTHONUNBUFFERED"] = "1"
    env.pop("ROS_STATIC_PEERS", None)
    return env


class DriverProcess:
    """The driver executable in its own process, with its output in a log file."""

    def __init__(self, spec: DriverSpec, clock_mode: str, domain_id: int, log_path: Path):
        self.spec = spec
        self.log_path = log_path
        parameter_file = log_path.with_suffix(".params.yaml")
        parameter_file.write_text(spec.parameter_file_text(clock_mode))
        self.command = spec.command(parameter_file)
        with open(log_path, "w") as log:
            self.process = subprocess.Popen(
                self.command,
                env=driver_environment(domain_id),
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
            )

    def log_tail(self, chars: int = 3000) -> str:
        try:
            return self.log_path.read_text()[-chars:]
        except OSError:
            return ""

    def check_alive(self) -> None:
        if self.process.poll() is not None:
            raise AssertionError(
                f"{self.spec.label()} exited with {self.process.returncode} "
                f"(its log: {self.log_path})"
            )

    def stop(self, grace_s: float = 10.0) -> int:
        """SIGINT (how the runner stops a graph), then SIGKILL."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=grace_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        return self.process.returncode


class DriverSession:
    """A started driver and the probe talking to it, with the contract's parameters read back."""

    def __init__(self, spec: DriverSpec, clock_mode: str, log_path: Path, domain_id=None):
        self.spec = spec
        self.clock_mode = clock_mode
        self.probe = open_isolated_probe(domain_id)
        self.domain_id = self.probe.domain_id
        try:
            self.process = DriverProcess(spec, clock_mode, self.domain_id, log_path)
        except Exception:
            self.probe.close()
            raise
        self.params: dict = {}

    def start(self) -> "DriverSession":
        p, alive = self.probe, self.process.check_alive
        if not p.spin_until(lambda: p.readings, self.spec.startup_timeout_s, alive):
            raise AssertionError(
                f"no {gi.TOPIC_JOINT_STATES} from {self.spec.label()} within "
                f"{self.spec.startup_timeout_s:g} s (ROS domain {self.domain_id}, nodes "
                f"seen: {p.node.get_node_names()})"
            )
        if self.clock_mode == "lockstep" and not p.spin_until(lambda: p.clocks, 10.0, alive):
            raise AssertionError(f"no /clock from {self.spec.label()} in lockstep")
        if not p.spin_until(lambda: p.command_pub.get_subscription_count() > 0, 10.0, alive):
            raise AssertionError(f"{self.spec.label()} does not subscribe {gi.TOPIC_AXIS_COMMAND}")
        self.params = p.get_parameters(
            self.spec.node_name, CONTRACT_PARAMETERS + OPTIONAL_PARAMETERS
        )
        missing = [n for n in CONTRACT_PARAMETERS if self.params[n] is None]
        assert not missing, f"{self.spec.label()} does not declare {missing}"
        return self

    def stop(self) -> int:
        try:
            return self.process.stop()
        finally:
            self.probe.close()

    # -- quantities of the contract ---------------------------------------------------------------
    @property
    def period_ns(self) -> int:
        return int(round(self.params["control_period_s"] * 1e9))

    @property
    def card_cycle_ns(self) -> int:
        return int(round(self.params["card_cycle_s"] * 1e9))

    @property
    def resolution_m(self) -> float:
        return self.params["scale_resolution_mm"] * 1e-3

    def counts(self, reading: Reading) -> np.ndarray:
        return np.rint(np.asarray(reading.positions) / self.resolution_m).astype(np.int64)

    def spin_until(self, predicate, timeout_s: float) -> bool:
        return self.probe.spin_until(predicate, timeout_s, self.process.check_alive)

    # -- lockstep ---------------------------------------------------------------------------------
    def instant(self) -> int:
        """The instant the driver published last (in lockstep: the one it waits on)."""
        return max(r.stamp_ns for r in self.probe.readings) // self.period_ns

    def reading_at(self, step: int) -> Reading | None:
        for r in self.probe.readings:
            if r.stamp_ns == step * self.period_ns:
                return r
        return None

    def step(self, legs=(0.0,) * 6, base=(0.0,) * 2, timeout_s: float = 10.0) -> Reading:
        """Lockstep: send the command of the waiting instant n; return the readings of n + 1."""
        n = self.instant()
        self.probe.send(n, legs, base)
        if not self.spin_until(lambda: self.reading_at(n + 1) is not None, timeout_s):
            raise AssertionError(
                f"no readings of instant {n + 1} within {timeout_s:g} s after the command "
                f"of step {n}"
            )
        reading = self.reading_at(n + 1)
        assert reading is not None
        return reading

    # -- diagnostics ------------------------------------------------------------------------------
    def wait_diagnostics(
        self, predicate: Callable[[DiagRecord], bool], timeout_s: float, after_seq: int = -1
    ) -> DiagRecord | None:
        """The first driver status received after ``after_seq`` that satisfies ``predicate``."""
        found: list[DiagRecord] = []

        def check() -> bool:
            found[:] = [d for d in self.probe.diagnostics if d.seq > after_seq and predicate(d)]
            return bool(found)

        return found[0] if self.spin_until(check, timeout_s) else None

    def fresh_diagnostics(self, timeout_s: float = 3.0) -> DiagRecord:
        """A driver status published after now (diagnostics come at least once a second)."""
        d = self.wait_diagnostics(lambda _d: True, timeout_s, after_seq=self.probe.mark())
        assert d is not None, f"no driver status on /diagnostics within {timeout_s:g} s"
        return d
