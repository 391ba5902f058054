"""Conformance suite of the card-driver contract (docs/card-driver-contract.md, section 9).

Any card driver, the simulated PCI-8134 or a real one, is checked by starting its executable as
a real process (``<package prefix>/lib/<package>/<executable>``, as ``ros2 run`` finds it, node
name ``pci8134_sim`` as the launch file names it) in an isolated ROS domain and talking to it
over DDS from a probe node in this process (its own rclpy ``Context`` and domain id).

Run it with the command line (``hybrid_mt_sim.check_card_driver``)::

    ros2 run hybrid_mt_sim check_card_driver --package my_pkg --executable my_driver

or from Python: :func:`run_checks` with a :class:`DriverSpec`. Every check is a function of a
started :class:`DriverSession` that raises ``AssertionError`` (with a one-line reason) when the
driver breaks the contract, or :class:`Skip` when the check does not apply; :data:`CHECKS` lists
them in the order they run. A driver for real hardware runs the realtime part only (lockstep
needs a driver that owns time, i.e. a simulation).

All lockstep checks are exact (the simulated time is integer). The realtime checks use generous
bounds (rates 0.8..1.2 x nominal, gaps under 200 ms, displacement ratios) because CI machines
are noisy.

Isolation: the checks of one clock mode share one driver process (starting one costs 1-3 s);
only ``command_moves_axes_after_the_card_latency`` (lockstep) and ``commands_move_the_axes``
(realtime) send non-zero commands, and they run last, so every other check sees the axes at
rest. The watchdog and the stop checks start a driver of their own, at rest.
"""

from __future__ import annotations

import argparse
import fcntl
import itertools
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence, TextIO

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from hybrid_mt_control import graph_interface as gi
from hybrid_mt_msgs.msg import AxisCommand
from hybrid_mt_sim.check_card_driver import (
    CLOCK_MODES,
    DEFAULT_NODE_NAME,
    DEFAULT_STARTUP_TIMEOUT_S,
    EXIT_FAILED,
    EXIT_PASSED,
    UsageError,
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


# -- checks shared by both clock modes ------------------------------------------------------------
def _assert_counts_equal(actual: np.ndarray, expected: np.ndarray, what: str) -> None:
    assert np.array_equal(actual, expected), (
        f"{what}: counts {actual.tolist()} != {expected.tolist()}"
    )


def check_joint_states_format(session: DriverSession, readings: Sequence[Reading]) -> None:
    """Names and order, one position per joint, metres as whole scale counts."""
    assert readings, "no joint_states received"
    res = session.resolution_m
    n_joints = len(gi.JOINT_NAMES)
    for r in readings:
        assert r.names == tuple(gi.JOINT_NAMES), f"joint names {r.names} != {gi.JOINT_NAMES}"
        assert len(r.positions) == n_joints, f"{len(r.positions)} positions, not {n_joints}"
        assert r.n_velocity in (0, n_joints) and r.n_effort in (0, n_joints), (
            f"{r.n_velocity} velocities and {r.n_effort} efforts: 0 or {n_joints} each"
        )
        assert all(math.isfinite(p) for p in r.positions), f"positions {r.positions}"
        quotient = np.asarray(r.positions) / res
        assert np.all(np.abs(quotient - np.rint(quotient)) < 1e-6), (
            f"positions {r.positions} are not whole multiples of {res} m"
        )
        # Metres, not millimetres: the legs are a few hundred mm long, the base within a metre.
        legs = np.asarray(r.positions[:6])
        assert np.all((legs > 0.05) & (legs < 2.0)), (
            f"leg lengths {legs.tolist()} m are not plausible metres"
        )
        assert np.all(np.abs(r.positions[6:]) < 2.0), f"base positions {r.positions[6:]} m"


def check_endpoint_qos(session: DriverSession) -> None:
    """Publisher and subscription QoS of the driver as graph_interface defines them."""
    node = session.probe.node
    pubs = node.get_publishers_info_by_topic(gi.TOPIC_JOINT_STATES)
    assert len(pubs) == 1, f"{len(pubs)} publishers of {gi.TOPIC_JOINT_STATES}, not 1"
    (pub,) = pubs
    assert pub.topic_type == "sensor_msgs/msg/JointState", f"readings are {pub.topic_type}"
    assert pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE, "readings not RELIABLE"
    assert pub.qos_profile.durability == gi.STREAM_QOS.durability, (
        f"readings durability {pub.qos_profile.durability}, not {gi.STREAM_QOS.durability}"
    )
    subs = [
        s
        for s in node.get_subscriptions_info_by_topic(gi.TOPIC_AXIS_COMMAND)
        if s.node_name != node.get_name()
    ]
    assert len(subs) == 1, (
        f"expected the driver's one {gi.TOPIC_AXIS_COMMAND} subscription, got {len(subs)}"
    )
    assert subs[0].topic_type == "hybrid_mt_msgs/msg/AxisCommand", (
        f"{gi.TOPIC_AXIS_COMMAND} subscribed as {subs[0].topic_type}"
    )
    assert subs[0].qos_profile.reliability == ReliabilityPolicy.RELIABLE, (
        "command subscription not RELIABLE"
    )
    # The driver must not act on commands left over from before it started.
    assert subs[0].qos_profile.durability == DurabilityPolicy.VOLATILE, (
        "command subscription not VOLATILE"
    )
    diag = node.get_publishers_info_by_topic("/diagnostics")
    assert diag and diag[0].topic_type == "diagnostic_msgs/msg/DiagnosticArray", (
        "no DiagnosticArray publisher on /diagnostics"
    )
    # Both a loop subscriber and an observer receive the readings.
    assert session.probe.readings, "a LOOP_QOS subscriber received no readings"
    assert session.probe.observed, "an OBSERVER_QOS subscriber received no readings"


def check_parameters(session: DriverSession) -> None:
    p = session.params
    assert p["clock_mode"] == session.clock_mode, (
        f"clock_mode reads {p['clock_mode']!r}, started with {session.clock_mode!r}"
    )
    for name in ("control_period_s", "card_cycle_s", "scale_resolution_mm", "max_command"):
        assert isinstance(p[name], float) and p[name] > 0.0, (
            f"{name} = {p[name]!r}: must be a positive double"
        )
    assert isinstance(p["start_trajectory"], str), (
        f"start_trajectory = {p['start_trajectory']!r}: must be a string"
    )
    expected = session.spec.expect_card_cycle_s
    if expected is not None:
        assert abs(p["card_cycle_s"] - expected) <= 1e-12, (
            f"card_cycle_s = {p['card_cycle_s']!r}, expected {expected!r}"
        )


def check_declares_the_contract_parameters(session: DriverSession) -> None:
    check_parameters(session)


def _signs(values) -> np.ndarray:
    return np.sign(np.asarray(values, dtype=float))


#: A test pattern of axis commands: both signs, distinct leg magnitudes (reveals a permutation).
LEG_PATTERN = (20.0, 40.0, 60.0, -20.0, -40.0, -60.0)
BASE_PATTERN = (50.0, -50.0)


# -- lockstep ------------------------------------------------------------------------------------
def lockstep_joint_states_names_order_and_units(driver: DriverSession) -> None:
    driver.step()  # at least two instants
    check_joint_states_format(driver, driver.probe.readings + driver.probe.observed)


def lockstep_starts_where_the_start_parameters_say(driver: DriverSession) -> None:
    if driver.spec.expect_start_mm is None:
        raise Skip("no expected start pose given (--expect-start-mm)")
    first = driver.probe.readings[0]
    assert first.stamp_ns == 0, f"the first readings are stamped {first.stamp_ns} ns, not 0"
    expected = np.rint(
        np.asarray(driver.spec.expect_start_mm) / driver.params["scale_resolution_mm"]
    ).astype(np.int64)
    _assert_counts_equal(driver.counts(first), expected, "first readings")


def lockstep_clock_starts_at_zero_and_advances_one_period_per_accepted_command(
    driver: DriverSession,
) -> None:
    p, period = driver.probe, driver.period_ns
    assert p.readings[0].stamp_ns == 0, "the first readings (before any command) are instant 0"
    assert p.clocks and p.clocks[0].ns == 0, "/clock starts at 0"
    n0 = driver.instant()
    for k in range(5):
        sent = len(p.sent)
        reading = driver.step()
        assert reading.stamp_ns == (n0 + k + 1) * period, (
            f"readings stamped {reading.stamp_ns} ns after the command of step {n0 + k}"
        )
        # Instant n + 1 arrives only after the command of step n was sent.
        assert reading.seq > p.sent[sent].seq, f"instant {n0 + k + 1} came before its command"
    p.spin_for(0.3)  # nothing more may come without a command
    assert driver.instant() == n0 + 5, "the driver advanced without a command"
    # /clock: whole control periods, never backwards, no instant skipped.
    values = [c.ns for c in p.clocks]
    assert all(v % period == 0 for v in values), f"/clock values {values} not whole periods"
    assert values == sorted(values), "/clock went backwards"
    expected = [k * period for k in range(n0 + 6)]
    assert sorted(set(values)) == expected, f"/clock values {sorted(set(values))} != {expected}"
    # Readings are stamped with the clock, and the clock of an instant comes with (before) them.
    for r in p.readings:
        assert r.stamp_ns % period == 0, f"readings stamped {r.stamp_ns} ns: not a period"
        clock = [c for c in p.clocks if c.ns == r.stamp_ns]
        assert clock, f"readings stamped {r.stamp_ns} ns with no such /clock"
        assert clock[0].wall <= r.wall + 0.1, f"/clock {r.stamp_ns} ns came after its readings"
    # A use_sim_time node follows the driver's clock.
    target = (n0 + 5) * period
    node_clock = driver.probe.sim_time_node.get_clock()
    assert driver.spin_until(lambda: node_clock.now().nanoseconds == target, 5.0), (
        f"a use_sim_time node's clock is {node_clock.now().nanoseconds} ns, not {target} ns"
    )


def lockstep_resends_the_waiting_instant_without_advancing(driver: DriverSession) -> None:
    p = driver.probe
    n = driver.instant()
    mark = p.mark()
    p.spin_for(1.0)  # lockstep_resend_s is 0.2 s in the sim; the contract asks for <= 0.5 s
    again = [r for r in p.readings if r.seq > mark]
    clocks = [c for c in p.clocks if c.seq > mark]
    assert len(again) >= 2, f"instant {n} was re-sent {len(again)} times in 1 s (at least 2)"
    stamps = {r.stamp_ns for r in again}
    assert stamps == {n * driver.period_ns}, f"re-sent readings stamped {sorted(stamps)} ns"
    assert clocks and {c.ns for c in clocks} == {n * driver.period_ns}, (
        f"/clock not re-sent as {n * driver.period_ns} ns: {sorted({c.ns for c in clocks})}"
    )
    assert len({r.positions for r in again}) == 1, "a re-sent instant must carry the same readings"


def lockstep_rejects_bad_commands_and_ignores_old_ones_without_advancing(
    driver: DriverSession,
) -> None:
    p = driver.probe
    if driver.instant() == 0:
        driver.step()
    n = driver.instant()
    before = driver.fresh_diagnostics()
    rejected0 = int(before.values["commands_rejected"])
    max_command = driver.params["max_command"]
    over = max_command * 1.5
    limit = f"max_command {max_command:g}"
    bad: tuple[tuple[str, Callable[[], None]], ...] = (
        (f"a command of a future step ({n + 1}), to be rejected", lambda: p.send(n + 1)),
        (
            "a command with a NaN leg_1, to be rejected",
            lambda: p.send(n, (math.nan,) + (0.0,) * 5),
        ),
        ("a command with an inf base_y, to be rejected", lambda: p.send(n, base=(0.0, math.inf))),
        (
            f"a command with leg_6 = {over:g} ({limit}), to be rejected",
            lambda: p.send(n, (0.0,) * 5 + (over,)),
        ),
        (
            f"a command with base_x = {-over:g} ({limit}), to be rejected",
            lambda: p.send(n, base=(-over, 0.0)),
        ),
        (f"the re-sent command of an old step ({n - 1}), to be ignored", lambda: p.send(n - 1)),
    )
    for what, send in bad:
        send()
        p.spin_for(0.1)  # an accepted command shows as instant n + 1 within a few ms
        assert driver.instant() == n, (
            f"the driver advanced from instant {n} to {driver.instant()} on {what}"
        )
    mark = p.mark()
    p.spin_for(0.5)
    assert driver.instant() == n, f"the driver advanced from instant {n} to {driver.instant()}"
    assert any(r.seq > mark for r in p.readings), "the driver stopped re-sending after rejections"
    expected = rejected0 + 5
    d = driver.wait_diagnostics(
        lambda d: int(d.values["commands_rejected"]) >= expected, 4.0, after_seq=before.seq
    )
    assert d is not None, f"/diagnostics never showed commands_rejected >= {expected}"
    assert d.level >= int.from_bytes(DiagnosticStatus.WARN, "little"), (
        f"a driver that rejected commands reports at least WARN, not level {d.level}"
    )
    later = driver.fresh_diagnostics()
    assert int(later.values["commands_rejected"]) == expected, (
        f"commands_rejected = {later.values['commands_rejected']}, not {expected}: the re-sent "
        "old command must be ignored, not counted as rejected"
    )
    # The driver still takes the right command afterwards.
    assert driver.step().stamp_ns == (n + 1) * driver.period_ns


def lockstep_command_moves_axes_after_the_card_latency(driver: DriverSession) -> None:
    """A command submitted at instant n is latched at the first card boundary b >= nT
    (boundaries at multiples of card_cycle_s from t = 0); readings are taken before the plants
    advance, so instants up to floor(b / T) are unchanged and the motion shows at instant
    m = floor(b / T) + 1. With the sim's 20/50 ms: a command of step 0 shows at step 1 (latched
    at t = 0); one of step 1 is latched at 50 ms and shows at step 3."""
    p, period, cycle = driver.probe, driver.period_ns, driver.card_cycle_ns
    rest = driver.counts(p.readings[0])
    if driver.instant() == 0:
        driver.step()  # also test a submission between card boundaries where the card has one
    n = driver.instant()
    at_n = driver.reading_at(n)
    assert at_n is not None, f"no readings of instant {n}"
    _assert_counts_equal(driver.counts(at_n), rest, f"instant {n}: axes not at rest")
    boundary = -(-n * period // cycle) * cycle
    m = boundary // period + 1
    readings = {}
    for _ in range(m - n + 4):
        r = driver.step(LEG_PATTERN, BASE_PATTERN)
        readings[r.stamp_ns // period] = driver.counts(r)
    signs = _signs(LEG_PATTERN + BASE_PATTERN)
    for k in range(n + 1, m):
        _assert_counts_equal(
            readings[k], rest, f"instant {k} moved before the card boundary at {boundary} ns"
        )
    first = (readings[m] - rest) * signs
    assert np.all(first > 0), (
        f"instant {m}: not every axis moved in the commanded direction: {first.tolist()}"
    )
    final = (readings[max(readings)] - rest) * signs
    assert np.all(final > 0), f"after {len(readings)} steps: {final.tolist()}"
    # The six legs have the same dynamics (Eq. 15): displacement grows with |command|.
    assert final[0] < final[1] < final[2] and final[3] < final[4] < final[5], (
        f"leg displacements {final[:6].tolist()} do not grow with |command| {LEG_PATTERN}"
    )


def lockstep_topic_types_and_qos(driver: DriverSession) -> None:
    check_endpoint_qos(driver)
    clock_pubs = driver.probe.node.get_publishers_info_by_topic("/clock")
    assert len(clock_pubs) == 1, f"{len(clock_pubs)} /clock publishers, not 1"
    assert clock_pubs[0].topic_type == "rosgraph_msgs/msg/Clock", "/clock is not a Clock"
    # Reliable: best-effort subscriptions (rclpy's use_sim_time one) match it too.
    assert clock_pubs[0].qos_profile.reliability == ReliabilityPolicy.RELIABLE, (
        "/clock not RELIABLE"
    )


# -- realtime ------------------------------------------------------------------------------------
def realtime_joint_states_names_order_and_units(driver: DriverSession) -> None:
    driver.probe.spin_for(0.2)
    check_joint_states_format(driver, driver.probe.readings + driver.probe.observed)


def realtime_topic_types_and_qos(driver: DriverSession) -> None:
    check_endpoint_qos(driver)
    assert driver.probe.node.get_publishers_info_by_topic("/clock") == [], (
        "a realtime driver does not publish /clock"
    )


def realtime_publishes_readings_every_control_period(driver: DriverSession) -> None:
    p = driver.probe
    mark = p.mark()
    p.spin_for(2.0)
    stamps = np.array([r.stamp_ns for r in p.readings if r.seq > mark], dtype=np.int64)
    assert len(stamps) > 10, f"{len(stamps)} readings in 2 s"
    gaps = np.diff(stamps) * 1e-9
    assert np.all(gaps > 0), "readings stamps must increase"
    rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-9)
    nominal = 1.0 / driver.params["control_period_s"]
    assert 0.8 * nominal <= rate <= 1.2 * nominal, (
        f"{rate:.1f} Hz, nominal {nominal:g} Hz (0.8..1.2 x)"
    )
    assert gaps.max() < 0.2, f"a gap of {gaps.max() * 1e3:.0f} ms between readings (< 200 ms)"
    # Stamped with the driver's clock: system time in realtime.
    offset = stamps[-1] * 1e-9 - time.time()
    assert abs(offset) < 2.0, f"readings stamped {offset:+.1f} s from system time"


def realtime_commands_move_the_axes(driver: DriverSession) -> None:
    p = driver.probe
    before = driver.counts(p.readings[-1])
    over = driver.params["max_command"] * 1.5
    # Half the pattern: slow enough that about 1.3 s of commanding keeps every axis well inside
    # its stroke, where the driver's own soft limits do not act.
    legs, base = np.array(LEG_PATTERN) * 0.5, np.array(BASE_PATTERN)
    t_end = time.monotonic() + 0.5
    k = 0
    while time.monotonic() < t_end:
        stamp = p.readings[-1].stamp_ns  # the command computed from the latest readings
        if k == 10:
            p.send(k, legs=(math.nan,) * 6, base=base, stamp_ns=stamp)  # rejected: previous kept
        elif k == 12:
            p.send(k, legs=legs, base=(over, 0.0), stamp_ns=stamp)  # rejected: previous kept
        else:
            p.send(k, legs, base, stamp_ns=stamp)
        k += 1
        p.spin_for(driver.params["control_period_s"])
    p.spin_for(0.1)
    moved = (driver.counts(p.readings[-1]) - before) * _signs(list(legs) + list(base))
    assert np.all(moved > 50), (
        f"axes moved {moved.tolist()} counts in the commanded directions in 0.5 s (> 50 each)"
    )
    check_joint_states_format(driver, p.readings[-60:])


def _rate(driver: DriverSession, signs, lo_ns: int, hi_ns: int) -> np.ndarray:
    """Counts per second in the commanded directions between readings stamped in [lo, hi]."""
    p = driver.probe
    window = [r for r in p.readings if lo_ns <= r.stamp_ns <= hi_ns]
    assert len(window) >= 5, (
        f"only {len(window)} readings stamped in [{lo_ns}, {hi_ns}] ns; {len(p.readings)} "
        f"readings from {p.readings[0].stamp_ns} to {p.readings[-1].stamp_ns} ns"
    )
    dt = (window[-1].stamp_ns - window[0].stamp_ns) * 1e-9
    return (driver.counts(window[-1]) - driver.counts(window[0])) * signs / dt


def realtime_zeroes_the_command_when_commands_stop(driver: DriverSession) -> None:
    """The watchdog: after command_timeout_s without an accepted command the driver writes zero
    (effective at the next card boundary). Seen from outside: the axes stop moving in the
    commanded direction (the sim's legs even creep back: the identified Eq. 15 has a slow real
    pole, not an integrator), and /diagnostics counts a command timeout."""
    timeout = driver.params.get("command_timeout_s")
    if not timeout:
        raise Skip(
            "the driver declares no command_timeout_s (the contract requires a watchdog of a "
            "real driver)"
        )
    p = driver.probe
    legs, base = np.array(LEG_PATTERN) * 0.5, np.array(BASE_PATTERN)  # inside the strokes
    signs = _signs(list(legs) + list(base))
    t0 = time.monotonic()
    baseline = None
    while baseline is None or time.monotonic() - t0 < 1.0:
        assert time.monotonic() - t0 < 4.0, "no /diagnostics while commanding"
        p.send(0, legs, base, stamp_ns=p.readings[-1].stamp_ns)
        p.spin_for(driver.params["control_period_s"])
        fresh = [d for d in p.diagnostics if d.wall > t0 + 0.1]
        if fresh and baseline is None:
            baseline = int(fresh[0].values.get("command_timeouts", 0))
    stop_ns = time.time_ns()
    settle_ns = int((timeout + driver.params["card_cycle_s"] + 0.8) * 1e9)
    assert driver.spin_until(
        lambda: p.readings[-1].stamp_ns > stop_ns + settle_ns + 300_000_000, 10.0
    ), "readings stopped after the commands stopped"
    commanded = _rate(driver, signs, stop_ns - 250_000_000, stop_ns)
    after = _rate(driver, signs, stop_ns + settle_ns, stop_ns + settle_ns + 300_000_000)
    assert np.all(commanded > 0), (
        f"axes did not move while commanded: {commanded.round(1).tolist()} counts/s"
    )
    assert np.all(after < 0.25 * commanded), (
        f"still moving in the commanded direction {timeout:g} s after the last command: "
        f"{after.round(1).tolist()} vs {commanded.round(1).tolist()} counts/s while commanded"
    )
    d = driver.wait_diagnostics(lambda d: int(d.values.get("command_timeouts", 0)) > baseline, 3.0)
    assert d is not None, "/diagnostics did not count the command timeout (command_timeouts)"


def realtime_a_stop_command_stops_the_axes(driver: DriverSession) -> None:
    """The splitter's stop (every axis zero, ``stop`` true: a refused period) is a command like
    any other: the axes stop moving in the commanded direction within the card latency, with
    commands still arriving (so no watchdog is involved)."""
    p = driver.probe
    legs, base = np.array(LEG_PATTERN) * 0.5, np.array(BASE_PATTERN)  # inside the strokes
    signs = _signs(list(legs) + list(base))
    period = driver.params["control_period_s"]
    t_end = time.monotonic() + 1.5  # long enough for a /diagnostics status (once a second)
    while time.monotonic() < t_end or not p.diagnostics:
        assert time.monotonic() < t_end + 3.0, "no /diagnostics while commanding"
        p.send(0, legs, base, stamp_ns=p.readings[-1].stamp_ns)
        p.spin_for(period)
    before = p.diagnostics[-1]
    stop_ns = time.time_ns()
    settle_ns = int((driver.params["card_cycle_s"] + 0.8) * 1e9)  # latency + the legs' slow pole
    t_end = time.monotonic() + (settle_ns + 400_000_000) * 1e-9
    while time.monotonic() < t_end:
        p.send(0, stamp_ns=p.readings[-1].stamp_ns, stop=True)
        p.spin_for(period)
    commanded = _rate(driver, signs, stop_ns - 250_000_000, stop_ns)
    after = _rate(driver, signs, stop_ns + settle_ns, stop_ns + settle_ns + 300_000_000)
    assert np.all(commanded > 0), (
        f"axes did not move while commanded: {commanded.round(1).tolist()} counts/s"
    )
    assert np.all(after < 0.25 * commanded), (
        f"still moving in the commanded direction after stop commands: "
        f"{after.round(1).tolist()} vs {commanded.round(1).tolist()} counts/s"
    )
    # Taken as commands: accepted, none rejected. (A driver that accepted them but kept the
    # previous command would also keep its watchdog quiet, and fail the rates above.)
    later = driver.fresh_diagnostics()
    rejected = int(later.values.get("commands_rejected", 0))
    assert rejected == int(before.values.get("commands_rejected", 0)), (
        f"stop commands were rejected (commands_rejected {rejected})"
    )
    accepted = int(later.values["commands_accepted"]) - int(before.values["commands_accepted"])
    assert accepted > 20, f"{accepted} stop commands accepted, expected > 20"


# -- the registry -------------------------------------------------------------------------------
SHARED, OWN_DRIVER, ON_EXIT = "shared", "own driver", "on exit"


@dataclass(frozen=True)
class Check:
    """One check: ``run`` on a started session. ``driver`` says which session it gets: the
    mode's shared one, a fresh one of its own, or (ON_EXIT) it judges the shared one's exit."""

    mode: str
    name: str
    what: str
    run: Callable[[DriverSession], None] | None
    driver: str = SHARED

    @property
    def label(self) -> str:
        return f"{self.mode}/{self.name}"


def _checks() -> tuple[Check, ...]:
    lock = "lockstep"
    real = "realtime"
    return (
        Check(lock, "declares_the_contract_parameters",
              "the 6 contract parameters read back, clock_mode as started, positive doubles "
              "(and card_cycle_s as --expect-card-cycle-s)",
              check_declares_the_contract_parameters),
        Check(lock, "joint_states_names_order_and_units",
              "JOINT_NAMES in order, 8 positions, metres, whole scale counts",
              lockstep_joint_states_names_order_and_units),
        Check(lock, "starts_where_the_start_parameters_say",
              "the first readings (instant 0) are --expect-start-mm to the count",
              lockstep_starts_where_the_start_parameters_say),
        Check(lock, "clock_starts_at_zero_and_advances_one_period_per_accepted_command",
              "/clock from 0, +T per accepted command, never without one; stamps = /clock; a "
              "use_sim_time node follows",
              lockstep_clock_starts_at_zero_and_advances_one_period_per_accepted_command),
        Check(lock, "resends_the_waiting_instant_without_advancing",
              "instant n re-sent (same clock, same readings) at least twice a second",
              lockstep_resends_the_waiting_instant_without_advancing),
        Check(lock, "rejects_bad_commands_and_ignores_old_ones_without_advancing",
              "future step, NaN, inf, |command| > max_command rejected and counted (WARN); an "
              "old step ignored, not counted; no advance; a right command works after",
              lockstep_rejects_bad_commands_and_ignores_old_ones_without_advancing),
        Check(lock, "topic_types_and_qos",
              "types and QoS of readings, commands, /clock, /diagnostics; loop and observer "
              "receive",
              lockstep_topic_types_and_qos),
        Check(lock, "command_moves_axes_after_the_card_latency",
              "motion shows exactly at instant floor(b / T) + 1 (b the first card boundary), "
              "in the commanded direction per axis, no axis permutation",
              lockstep_command_moves_axes_after_the_card_latency),
        Check(lock, "exits_cleanly_on_sigint",
              "exit status 0 on SIGINT (how the runner stops a graph)", None, ON_EXIT),
        Check(real, "declares_the_contract_parameters",
              "as in lockstep, clock_mode realtime", check_declares_the_contract_parameters),
        Check(real, "joint_states_names_order_and_units", "as in lockstep",
              realtime_joint_states_names_order_and_units),
        Check(real, "topic_types_and_qos", "as in lockstep, and no /clock",
              realtime_topic_types_and_qos),
        Check(real, "publishes_readings_every_control_period",
              "mean rate 0.8..1.2 x 1/T over 2 s, no gap >= 200 ms, stamps in system time",
              realtime_publishes_readings_every_control_period),
        Check(real, "commands_move_the_axes",
              "0.5 s of commands move every axis its way (> 50 counts); a NaN and an "
              "over-max_command one among them keep the previous command",
              realtime_commands_move_the_axes),
        Check(real, "exits_cleanly_on_sigint", "as in lockstep", None, ON_EXIT),
        Check(real, "zeroes_the_command_when_commands_stop",
              "watchdog: after command_timeout_s without commands the axes stop (rate < 1/4 of "
              "the commanded one) and command_timeouts counts it (own driver)",
              realtime_zeroes_the_command_when_commands_stop, OWN_DRIVER),
        Check(real, "a_stop_command_stops_the_axes",
              "stop commands (all zero, stop true) stop the axes and are accepted, not "
              "rejected (own driver)",
              realtime_a_stop_command_stops_the_axes, OWN_DRIVER),
    )  # fmt: skip


#: Every check, in the order they run.
CHECKS = _checks()


def list_checks(out: TextIO = sys.stdout) -> None:
    for check in CHECKS:
        print(f"{check.label}: {check.what}", file=out)


def select_checks(modes: Sequence[str], names: Sequence[str]) -> list[Check]:
    """The checks of ``modes`` named by ``names`` (NAME or MODE/NAME; none: all of them)."""
    known = {c.name for c in CHECKS} | {c.label for c in CHECKS}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise UsageError(f"--check {unknown[0]!r}: no such check (see --list-checks)")
    chosen = [
        c for c in CHECKS if c.mode in modes and (not names or c.name in names or c.label in names)
    ]
    if not chosen:
        raise UsageError(
            f"--check {' '.join(names)}: none of these checks is in {'/'.join(modes)}"
        )
    return chosen


# -- running ------------------------------------------------------------------------------------
@dataclass
class Result:
    check: Check
    status: str  # PASS, FAIL, SKIP
    reason: str = ""
    seconds: float = 0.0
    detail: str = ""  # the whole message and the driver's log tail (--verbose)


def one_line(error: BaseException) -> str:
    """The first non-empty line of an exception's message (its type for a non-assertion)."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    text = lines[0] if lines else "(no message)"
    if not isinstance(error, AssertionError):
        text = f"{type(error).__name__}: {text}"
    return text if len(text) <= 400 else text[:397] + "..."


@dataclass
class Runner:
    spec: DriverSpec
    log_dir: Path
    domain_id: int | None = None
    verbose: bool = False
    out: TextIO = sys.stdout
    results: list[Result] = field(default_factory=list)
    _sessions: itertools.count = field(default_factory=itertools.count)

    def report(self, result: Result) -> None:
        self.results.append(result)
        line = f"{result.status} {result.check.label}"
        if result.reason:
            line += f": {result.reason}"
        print(f"{line} ({result.seconds:.1f} s)", file=self.out, flush=True)
        if self.verbose and result.status == "FAIL" and result.detail:
            for text in result.detail.rstrip().splitlines():
                print(f"    {text}", file=self.out)
            self.out.flush()

    def start(self, mode: str) -> DriverSession:
        log = self.log_dir / f"{self.spec.executable}_{mode}_{next(self._sessions)}.log"
        session = DriverSession(self.spec, mode, log, self.domain_id)
        print(
            f"  {mode} driver: ROS domain {session.domain_id}, log {log}",
            file=self.out,
            flush=True,
        )
        try:
            return session.start()
        except BaseException:
            session.stop()
            raise

    def attempt(self, check: Check, session: DriverSession) -> Result:
        t0 = time.monotonic()
        try:
            assert check.run is not None
            check.run(session)
        except Skip as skip:
            return Result(check, "SKIP", str(skip), time.monotonic() - t0)
        except Exception as error:
            detail = f"{error}\n--- driver log ({session.process.log_path}), end:\n"
            detail += session.process.log_tail()
            return Result(check, "FAIL", one_line(error), time.monotonic() - t0, detail)
        return Result(check, "PASS", "", time.monotonic() - t0)

    def run_mode(self, mode: str, checks: Sequence[Check]) -> None:
        shared = [c for c in checks if c.driver != OWN_DRIVER]
        if shared:
            self.run_shared(mode, shared)
        for check in checks:
            if check.driver == OWN_DRIVER:
                self.run_own(mode, check)

    def run_shared(self, mode: str, checks: Sequence[Check]) -> None:
        """The checks of one driver process, then its exit on SIGINT."""
        try:
            session = self.start(mode)
        except Exception as error:
            why_not = f"the driver did not start: {one_line(error)}"
            for check in checks:
                self.report(Result(check, "FAIL", why_not))
            return
        try:
            for check in checks:
                if check.driver == SHARED:
                    self.report(self.attempt(check, session))
        finally:
            t0 = time.monotonic()
            code = session.stop()
        for check in checks:
            if check.driver != ON_EXIT:
                continue
            if code == 0:
                self.report(Result(check, "PASS", "", time.monotonic() - t0))
            else:
                reason = f"exited with {code} on SIGINT (its log: {session.process.log_path})"
                self.report(Result(check, "FAIL", reason, 0.0, session.process.log_tail()))

    def run_own(self, mode: str, check: Check) -> None:
        """A check that needs a driver of its own, which must also exit cleanly after it."""
        try:
            session = self.start(mode)
        except Exception as error:
            self.report(Result(check, "FAIL", f"the driver did not start: {one_line(error)}"))
            return
        try:
            result = self.attempt(check, session)
        finally:
            code = session.stop()
        if code != 0 and result.status != "FAIL":
            result.status = "FAIL"
            result.reason = f"exited with {code} on SIGINT (its log: {session.process.log_path})"
        self.report(result)


def run_checks(
    spec: DriverSpec,
    checks: Sequence[Check],
    log_dir: Path,
    domain_id: int | None = None,
    verbose: bool = False,
    out: TextIO = sys.stdout,
) -> list[Result]:
    """Run ``checks`` (in :data:`CHECKS` order) on the driver; one line each on ``out``."""
    # Localhost discovery unless the user chose otherwise: the probe (rcl reads it at init) and
    # the driver (it inherits os.environ) must not reach out to, or hear, the network.
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    log_dir.mkdir(parents=True, exist_ok=True)
    runner = Runner(spec, log_dir, domain_id, verbose, out)
    for mode in ("lockstep", "realtime"):
        of_mode = [c for c in checks if c.mode == mode]
        if of_mode:
            runner.run_mode(mode, of_mode)
    return runner.results


def summary(spec: DriverSpec, results: Sequence[Result], log_dir: Path) -> tuple[str, int]:
    """(summary line, exit status)."""
    counts = {s: sum(r.status == s for r in results) for s in ("PASS", "FAIL", "SKIP")}
    verdict = "FAILED" if counts["FAIL"] else "PASSED"
    line = (
        f"{verdict} {spec.label()}: {len(results)} checks, {counts['PASS']} passed, "
        f"{counts['FAIL']} failed, {counts['SKIP']} skipped (driver logs: {log_dir})"
    )
    return line, EXIT_FAILED if counts["FAIL"] else EXIT_PASSED


def run_from_arguments(args: argparse.Namespace, executable_path: Path) -> int:
    """The command line's run (hybrid_mt_sim.check_card_driver parsed ``args``)."""
    modes = CLOCK_MODES[args.clock_mode]
    checks = select_checks(modes, args.check)
    params = list(args.param)
    files = list(args.params_file)
    if args.machine_file:
        # As the launch file passes it: the file's parameters, then its path as machine_file.
        files.insert(0, args.machine_file)
        params.insert(0, ("machine_file", json.dumps(args.machine_file)))  # a YAML string
    spec = DriverSpec(
        args.package,
        args.executable,
        executable_path,
        params,
        files,
        args.node_name,
        args.expect_card_cycle_s,
        args.expect_start_mm,
        args.startup_timeout_s,
    )
    lock = None
    if args.domain is not None:
        lock = lock_domain(args.domain)
        if lock is None:
            raise UsageError(
                f"--domain {args.domain}: held by another check or graph test "
                f"({DOMAIN_LOCK.format(args.domain)})"
            )
    log_dir = Path(args.log_dir) if args.log_dir else Path(tempfile.mkdtemp(prefix="hmt-check-"))
    try:
        print(
            f"check_card_driver: {spec.label()} ({executable_path}), "
            f"{' and '.join(modes)}, {len(checks)} checks",
            flush=True,
        )
        results = run_checks(spec, checks, log_dir, args.domain, args.verbose)
    finally:
        if lock is not None:
            lock.close()
    line, code = summary(spec, results, log_dir)
    print(line, flush=True)
    return code
