"""Conformance suite of the card-driver contract (docs/card-driver-contract.md).

Any card driver, the simulated PCI-8134 or a real one, is checked by starting its executable as
a real process, resolved the way `ros2 run` and the launch runner resolve it
(``<package prefix>/lib/<package>/<executable>``, via ``hybrid_mt_bringup.runner.NodeSpec``), in
an isolated ROS domain, and talking to it over DDS from a probe node in the test process (its
own rclpy ``Context`` and domain id, so nothing else in the pytest process is affected).

Use: subclass a mixin and name the driver::

    class TestMyDriverLockstep(LockstepConformance):
        SPEC = DriverSpec("my_pkg", "my_driver", {"card_cycle_s": 0.05})

    class TestMyDriverRealtime(RealtimeConformance):
        SPEC = DriverSpec("my_pkg", "my_driver")

The mixins are not named ``Test*``, so pytest collects only the subclasses. A driver for real
hardware runs the realtime part only (lockstep needs a driver that owns time, i.e. a simulation).

What is checked, and how much it assumes about the driver, is written next to each test. All
lockstep checks are exact (the simulated time is integer). The realtime checks use generous
bounds (rates 40..60 Hz, gaps under 200 ms, displacement ratios) because CI machines are noisy.

Test isolation: the tests of a class share one driver process (starting one costs 1-3 s). Only
``test_command_moves_axes_after_the_card_latency`` (lockstep) and ``test_commands_move_the_axes``
(realtime) send non-zero commands; every other test sends zero commands or commands the driver
must reject, so the axes are at rest until those tests run, whatever the order. The realtime
watchdog test starts its own driver, at rest.
"""

from __future__ import annotations

import fcntl
import itertools
import json
import math
import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np
import pytest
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

from hybrid_mt_bringup.runner import NodeSpec
from hybrid_mt_control import graph_interface as gi
from hybrid_mt_msgs.msg import AxisCommand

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

_domain_counter = itertools.count()


def _candidate_domains():
    """ROS domains 1..100, starting at one spread by pid like test/conftest.py (offset so that
    the two counters of one pytest process rarely meet), then every other one in turn."""
    first = (os.getpid() * 7 + 50 + next(_domain_counter)) % 100
    return [1 + (first + k) % 100 for k in range(100)]


def _try_lock(domain_id: int):
    """An exclusive lock on the domain among the processes that use this suite, or None."""
    handle = open(f"/tmp/hmt-ros-domain-{domain_id}.lock", "w")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        return None
    return handle


def open_isolated_probe(listen_s: float = 0.5) -> "Probe":
    """A probe in a ROS domain that no other test of this suite holds and where no node is
    seen for ``listen_s``: two graphs in one domain see each other's traffic, and a crowded
    localhost domain can leave late participants undiscovered. Other sessions on the machine run
    graph tests at the same time, so this matters."""
    for domain_id in _candidate_domains():
        lock = _try_lock(domain_id)
        if lock is None:
            continue
        probe = Probe(domain_id, lock)
        probe.spin_for(listen_s)
        if not probe.foreign_nodes():
            return probe
        probe.close()
    raise RuntimeError("no free ROS domain in 1..100")


def _param_text(value) -> str:
    """A ``-p name:=value`` value as YAML, which is how rcl parses it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)  # a YAML double-quoted string: '' stays a string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_param_text(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(value)
    return str(value)


@dataclass(frozen=True)
class DriverSpec:
    """A driver executable under test and how to start it.

    ``params`` are passed as ``-p name:=value`` (``clock_mode`` is set by the suite),
    ``params_files`` as ``--params-file``. ``expect_*`` are optional extra expectations:
    ``expect_card_cycle_s`` is compared with the declared ``card_cycle_s``; ``expect_start_mm``
    (simulated drivers) are the 8 axis positions, mm, of the first readings.
    """

    package: str
    executable: str
    params: Mapping[str, object] = field(default_factory=dict)
    params_files: Sequence[str] = ()
    node_name: str = "pci8134_sim"
    expect_card_cycle_s: float | None = None
    expect_start_mm: Sequence[float] | None = None
    startup_timeout_s: float = 30.0

    def node_spec(self, clock_mode: str) -> NodeSpec:
        params = [(k, _param_text(v)) for k, v in self.params.items() if k != "clock_mode"]
        params.append(("clock_mode", _param_text(clock_mode)))
        return NodeSpec(
            self.package, self.executable, self.node_name, list(self.params_files), params
        )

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
    """The test side: one rclpy context in the driver's domain, recording what it receives."""

    def __init__(self, domain_id: int, lock=None):
        self.domain_id = domain_id
        self._lock = lock  # released by close()
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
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


class DriverProcess:
    """The driver executable in its own process, with its output in a log file."""

    def __init__(self, spec: DriverSpec, clock_mode: str, domain_id: int, log_path: Path):
        self.spec = spec
        self.node_spec = spec.node_spec(clock_mode)
        self.log_path = log_path
        env = dict(os.environ)  # the probe reads the same discovery settings from os.environ
        env["ROS_DOMAIN_ID"] = str(domain_id)
        env["PYTHONUNBUFFERED"] = "1"
        env.pop("ROS_STATIC_PEERS", None)
        self.command = self.node_spec.command()  # raises LaunchError if the executable is missing
        with open(log_path, "w") as log:
            self.process = subprocess.Popen(
                self.command, env=env, stdout=log, stderr=subprocess.STDOUT
            )

    def log_tail(self, chars: int = 3000) -> str:
        try:
            return self.log_path.read_text()[-chars:]
        except OSError:
            return ""

    def check_alive(self) -> None:
        if self.process.poll() is not None:
            raise AssertionError(
                f"{self.spec.label()} exited with {self.process.returncode}:\n{self.log_tail()}"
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

    def __init__(self, spec: DriverSpec, clock_mode: str, log_dir: Path):
        self.spec = spec
        self.clock_mode = clock_mode
        log_dir.mkdir(parents=True, exist_ok=True)
        self.probe = open_isolated_probe()
        self.domain_id = self.probe.domain_id
        try:
            self.process = DriverProcess(
                spec, clock_mode, self.domain_id, log_dir / f"{spec.executable}_{clock_mode}.log"
            )
        except Exception:
            self.probe.close()
            raise
        self.params: dict = {}

    def start(self) -> "DriverSession":
        p, alive = self.probe, self.process.check_alive
        if not p.spin_until(lambda: p.readings, self.spec.startup_timeout_s, alive):
            raise AssertionError(
                f"no {gi.TOPIC_JOINT_STATES} from {self.spec.label()} within "
                f"{self.spec.startup_timeout_s} s (ROS domain {self.domain_id}, nodes "
                f"seen: {p.node.get_node_names()}):\n{self.process.log_tail()}"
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
                f"no readings of instant {n + 1} within {timeout_s} s after the command "
                f"of step {n}:\n{self.process.log_tail()}"
            )
        return self.reading_at(n + 1)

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
        mark = next(self.probe._seq)
        d = self.wait_diagnostics(lambda _d: True, timeout_s, after_seq=mark)
        assert d is not None, f"no driver status on /diagnostics within {timeout_s} s"
        return d


def _running_session(spec: DriverSpec, clock_mode: str, tmp_path_factory):
    session = DriverSession(
        spec, clock_mode, tmp_path_factory.mktemp(f"{spec.executable}_{clock_mode}")
    )
    try:
        session.start()
    except BaseException:
        session.stop()
        raise
    yield session
    code = session.stop()
    # The runner stops a graph with SIGINT; a driver must then exit cleanly.
    assert code == 0, f"{spec.label()} exited with {code} on SIGINT:\n{session.process.log_tail()}"


# -- checks shared by both clock modes ------------------------------------------------------------
def check_joint_states_format(session: DriverSession, readings: Sequence[Reading]) -> None:
    """Names and order, one position per joint, metres as whole scale counts."""
    assert readings, "no joint_states received"
    res = session.resolution_m
    for r in readings:
        assert r.names == tuple(gi.JOINT_NAMES), f"joint names {r.names} != {gi.JOINT_NAMES}"
        assert len(r.positions) == len(gi.JOINT_NAMES)
        assert r.n_velocity in (0, len(gi.JOINT_NAMES)) and r.n_effort in (0, len(gi.JOINT_NAMES))
        assert all(math.isfinite(p) for p in r.positions), r.positions
        quotient = np.asarray(r.positions) / res
        assert np.all(np.abs(quotient - np.rint(quotient)) < 1e-6), (
            f"positions {r.positions} are not whole multiples of {res} m"
        )
        # Metres, not millimetres: the legs are a few hundred mm long, the base within a metre.
        legs = np.asarray(r.positions[:6])
        assert np.all((legs > 0.05) & (legs < 2.0)), (
            f"leg lengths {legs} m are not plausible metres"
        )
        assert np.all(np.abs(r.positions[6:]) < 2.0), f"base positions {r.positions[6:]} m"


def check_endpoint_qos(session: DriverSession) -> None:
    """Publisher and subscription QoS of the driver as graph_interface defines them."""
    node = session.probe.node
    (pub,) = node.get_publishers_info_by_topic(gi.TOPIC_JOINT_STATES)
    assert pub.topic_type == "sensor_msgs/msg/JointState"
    assert pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    assert pub.qos_profile.durability == gi.STREAM_QOS.durability
    subs = [
        s
        for s in node.get_subscriptions_info_by_topic(gi.TOPIC_AXIS_COMMAND)
        if s.node_name != node.get_name()
    ]
    assert len(subs) == 1, (
        f"expected the driver's one {gi.TOPIC_AXIS_COMMAND} subscription, got {subs}"
    )
    assert subs[0].topic_type == "hybrid_mt_msgs/msg/AxisCommand"
    assert subs[0].qos_profile.reliability == ReliabilityPolicy.RELIABLE
    # The driver must not act on commands left over from before it started.
    assert subs[0].qos_profile.durability == DurabilityPolicy.VOLATILE
    diag = [p for p in node.get_publishers_info_by_topic("/diagnostics")]
    assert diag and diag[0].topic_type == "diagnostic_msgs/msg/DiagnosticArray"
    # Both a loop subscriber and an observer receive the readings.
    assert session.probe.readings and session.probe.observed


def check_parameters(session: DriverSession, clock_mode: str) -> None:
    p = session.params
    assert p["clock_mode"] == clock_mode
    for name in ("control_period_s", "card_cycle_s", "scale_resolution_mm", "max_command"):
        assert isinstance(p[name], float) and p[name] > 0.0, (name, p[name])
    assert isinstance(p["start_trajectory"], str)
    if session.spec.expect_card_cycle_s is not None:
        assert p["card_cycle_s"] == pytest.approx(session.spec.expect_card_cycle_s, abs=1e-12)


def _signs(values) -> np.ndarray:
    return np.sign(np.asarray(values, dtype=float))


#: A test pattern of axis commands: both signs, distinct leg magnitudes (reveals a permutation).
LEG_PATTERN = (20.0, 40.0, 60.0, -20.0, -40.0, -60.0)
BASE_PATTERN = (50.0, -50.0)


class LockstepConformance:
    """The lockstep part of the contract (a simulated driver that owns /clock)."""

    SPEC: DriverSpec

    @pytest.fixture(scope="class")
    @classmethod
    def driver(cls, tmp_path_factory):
        yield from _running_session(cls.SPEC, "lockstep", tmp_path_factory)

    def test_declares_the_contract_parameters(self, driver):
        check_parameters(driver, "lockstep")

    def test_joint_states_names_order_and_units(self, driver):
        driver.step()  # at least two instants
        check_joint_states_format(driver, driver.probe.readings + driver.probe.observed)

    def test_starts_where_the_start_parameters_say(self, driver):
        if driver.spec.expect_start_mm is None:
            pytest.skip("no expected start pose given for this driver")
        first = driver.probe.readings[0]
        assert first.stamp_ns == 0
        expected = np.rint(
            np.asarray(driver.spec.expect_start_mm) / driver.params["scale_resolution_mm"]
        )
        np.testing.assert_array_equal(driver.counts(first), expected.astype(np.int64))

    def test_clock_starts_at_zero_and_advances_one_period_per_accepted_command(self, driver):
        p, period = driver.probe, driver.period_ns
        assert p.readings[0].stamp_ns == 0, "the first readings (before any command) are instant 0"
        assert p.clocks and p.clocks[0].ns == 0, "/clock starts at 0"
        n0 = driver.instant()
        sends = []
        for k in range(5):
            sends.append(len(p.sent))
            reading = driver.step()
            assert reading.stamp_ns == (n0 + k + 1) * period
            # Instant n + 1 arrives only after the command of step n was sent.
            assert reading.seq > p.sent[sends[-1]].seq
        p.spin_for(0.3)  # nothing more may come without a command
        assert driver.instant() == n0 + 5, "the driver advanced without a command"
        # /clock: whole control periods, never backwards, no instant skipped.
        values = [c.ns for c in p.clocks]
        assert all(v % period == 0 for v in values), values
        assert values == sorted(values), "/clock went backwards"
        assert sorted(set(values)) == [k * period for k in range(n0 + 6)], sorted(set(values))
        # Readings are stamped with the clock, and the clock of an instant comes with (before)
        # them.
        for r in p.readings:
            assert r.stamp_ns % period == 0
            clock = [c for c in p.clocks if c.ns == r.stamp_ns]
            assert clock, f"readings stamped {r.stamp_ns} ns with no such /clock"
            assert clock[0].wall <= r.wall + 0.1
        # A use_sim_time node follows the driver's clock.
        target = (n0 + 5) * period
        assert driver.spin_until(
            lambda: driver.probe.sim_time_node.get_clock().now().nanoseconds == target, 5.0
        ), (
            f"a use_sim_time node's clock is {driver.probe.sim_time_node.get_clock().now()} not "
            f"{target} ns"
        )

    def test_resends_the_waiting_instant_without_advancing(self, driver):
        p = driver.probe
        n = driver.instant()
        mark = next(p._seq)
        p.spin_for(1.0)  # lockstep_resend_s is 0.2 s in the sim; the contract asks for <= 0.5 s
        again = [r for r in p.readings if r.seq > mark]
        clocks = [c for c in p.clocks if c.seq > mark]
        assert len(again) >= 2, f"instant {n} was re-sent {len(again)} times in 1 s"
        assert {r.stamp_ns for r in again} == {n * driver.period_ns}
        assert clocks and {c.ns for c in clocks} == {n * driver.period_ns}
        assert len({r.positions for r in again}) == 1, (
            "a re-sent instant must carry the same readings"
        )

    def test_rejects_bad_commands_and_ignores_old_ones_without_advancing(self, driver):
        p = driver.probe
        if driver.instant() == 0:
            driver.step()
        n = driver.instant()
        before = driver.fresh_diagnostics()
        rejected0 = int(before.values["commands_rejected"])
        over = driver.params["max_command"] * 1.5
        p.send(n + 1)  # a future step: rejected
        p.send(n, legs=(math.nan,) + (0.0,) * 5)  # non-finite: rejected
        p.send(n, base=(0.0, math.inf))  # non-finite: rejected
        p.send(n, legs=(0.0,) * 5 + (over,))  # over max_command: rejected
        p.send(n, base=(-over, 0.0))  # over max_command: rejected
        p.send(n - 1)  # re-sent old command: ignored
        mark = next(p._seq)
        p.spin_for(0.6)
        assert driver.instant() == n, "a rejected or old command advanced the driver"
        assert any(r.seq > mark for r in p.readings), (
            "the driver stopped re-sending after rejections"
        )
        expected = rejected0 + 5
        d = driver.wait_diagnostics(
            lambda d: int(d.values["commands_rejected"]) >= expected, 4.0, after_seq=before.seq
        )
        assert d is not None, f"/diagnostics never showed commands_rejected >= {expected}"
        assert d.level >= int.from_bytes(DiagnosticStatus.WARN, "little"), (
            "a driver that rejected commands reports at least WARN"
        )
        later = driver.fresh_diagnostics()
        assert int(later.values["commands_rejected"]) == expected, (
            "the re-sent old command must be ignored, not counted as rejected"
        )
        # The driver still takes the right command afterwards.
        assert driver.step().stamp_ns == (n + 1) * driver.period_ns

    def test_command_moves_axes_after_the_card_latency(self, driver):
        """A command submitted at instant n is latched at the first card boundary b >= nT
        (boundaries at multiples of card_cycle_s from t = 0); readings are taken before the
        plants advance, so instants up to floor(b / T) are unchanged and the motion shows at
        instant m = floor(b / T) + 1. With the sim's 20/50 ms: a command of step 0 shows at
        step 1 (latched at t = 0); one of step 1 is latched at 50 ms and shows at step 3."""
        p, period, cycle = driver.probe, driver.period_ns, driver.card_cycle_ns
        rest = driver.counts(p.readings[0])
        if driver.instant() == 0:
            driver.step()  # also test a submission between card boundaries where the card has one
        n = driver.instant()
        np.testing.assert_array_equal(
            driver.counts(driver.reading_at(n)),
            rest,
            err_msg="axes not at rest: another test sent a non-zero command",
        )
        boundary = -(-n * period // cycle) * cycle
        m = boundary // period + 1
        readings = {}
        for _ in range(m - n + 4):
            r = driver.step(LEG_PATTERN, BASE_PATTERN)
            readings[r.stamp_ns // period] = driver.counts(r)
        signs = _signs(LEG_PATTERN + BASE_PATTERN)
        for k in range(n + 1, m):
            np.testing.assert_array_equal(
                readings[k],
                rest,
                err_msg=f"instant {k} moved before the card boundary at {boundary} ns",
            )
        first = (readings[m] - rest) * signs
        assert np.all(first > 0), (
            f"instant {m}: not every axis moved in the commanded direction: {first}"
        )
        final = (readings[max(readings)] - rest) * signs
        assert np.all(final > 0), f"after {len(readings)} steps: {final}"
        # The six legs have the same dynamics (Eq. 15): displacement grows with |command|.
        assert final[0] < final[1] < final[2] and final[3] < final[4] < final[5], final

    def test_topic_types_and_qos(self, driver):
        check_endpoint_qos(driver)
        node = driver.probe.node
        (clock_pub,) = node.get_publishers_info_by_topic("/clock")
        assert clock_pub.topic_type == "rosgraph_msgs/msg/Clock"
        assert (
            clock_pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
        )  # best effort subs too


class RealtimeConformance:
    """The realtime part of the contract (any driver; the only part a hardware driver runs)."""

    SPEC: DriverSpec

    @pytest.fixture(scope="class")
    @classmethod
    def driver(cls, tmp_path_factory):
        yield from _running_session(cls.SPEC, "realtime", tmp_path_factory)

    @pytest.fixture
    def fresh_driver(self, tmp_path_factory):
        yield from _running_session(self.SPEC, "realtime", tmp_path_factory)

    def test_declares_the_contract_parameters(self, driver):
        check_parameters(driver, "realtime")

    def test_joint_states_names_order_and_units(self, driver):
        driver.probe.spin_for(0.2)
        check_joint_states_format(driver, driver.probe.readings + driver.probe.observed)

    def test_topic_types_and_qos(self, driver):
        check_endpoint_qos(driver)
        assert driver.probe.node.get_publishers_info_by_topic("/clock") == [], (
            "a realtime driver does not publish /clock"
        )

    def test_publishes_readings_every_control_period(self, driver):
        p = driver.probe
        mark = next(p._seq)
        p.spin_for(2.0)
        stamps = np.array([r.stamp_ns for r in p.readings if r.seq > mark], dtype=np.int64)
        assert len(stamps) > 10, f"{len(stamps)} readings in 2 s"
        gaps = np.diff(stamps) * 1e-9
        assert np.all(gaps > 0), "readings stamps must increase"
        rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-9)
        nominal = 1.0 / driver.params["control_period_s"]
        assert 0.8 * nominal <= rate <= 1.2 * nominal, f"{rate:.1f} Hz, nominal {nominal:g} Hz"
        assert gaps.max() < 0.2, f"a gap of {gaps.max() * 1e3:.0f} ms between readings"
        # Stamped with the driver's clock: system time in realtime.
        assert abs(stamps[-1] * 1e-9 - time.time()) < 2.0

    def test_commands_move_the_axes(self, driver):
        p = driver.probe
        before = driver.counts(p.readings[-1])
        over = driver.params["max_command"] * 1.5
        # Half the pattern: slow enough that about 1.3 s of commanding keeps every axis well
        # inside its stroke, where the driver's own soft limits do not act.
        legs, base = np.array(LEG_PATTERN) * 0.5, np.array(BASE_PATTERN)
        t_end = time.monotonic() + 0.5
        k = 0
        while time.monotonic() < t_end:
            stamp = p.readings[-1].stamp_ns  # the command computed from the latest readings
            if k == 10:
                p.send(
                    k, legs=(math.nan,) * 6, base=base, stamp_ns=stamp
                )  # rejected: previous kept
            elif k == 12:
                p.send(k, legs=legs, base=(over, 0.0), stamp_ns=stamp)  # rejected: previous kept
            else:
                p.send(k, legs, base, stamp_ns=stamp)
            k += 1
            p.spin_for(driver.params["control_period_s"])
        p.spin_for(0.1)
        moved = (driver.counts(p.readings[-1]) - before) * _signs(list(legs) + list(base))
        assert np.all(moved > 50), (
            f"axes moved {moved} counts in the commanded directions in 0.5 s"
        )
        check_joint_states_format(driver, p.readings[-60:])

    def test_zeroes_the_command_when_commands_stop(self, fresh_driver):
        """The watchdog: after command_timeout_s without an accepted command the driver writes
        zero (effective at the next card boundary). Seen from outside: the axes stop moving in
        the commanded direction (the sim's legs even creep back: the identified Eq. 15 has a
        slow real pole, not an integrator), and /diagnostics counts a command timeout."""
        driver = fresh_driver
        timeout = driver.params.get("command_timeout_s")
        if not timeout:
            pytest.skip(
                "the driver declares no command_timeout_s (the contract requires one of a "
                "real driver)"
            )
        p = driver.probe
        # Half the pattern: slow enough that about 1.3 s of commanding keeps every axis well
        # inside its stroke, where the driver's own soft limits do not act.
        legs, base = np.array(LEG_PATTERN) * 0.5, np.array(BASE_PATTERN)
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

        def rate(lo_ns, hi_ns):
            window = [r for r in p.readings if lo_ns <= r.stamp_ns <= hi_ns]
            assert len(window) >= 5, (
                f"only {len(window)} readings stamped in [{lo_ns}, {hi_ns}] ns; "
                f"{len(p.readings)} readings from {p.readings[0].stamp_ns} to "
                f"{p.readings[-1].stamp_ns} ns:\n{driver.process.log_tail()}"
            )
            dt = (window[-1].stamp_ns - window[0].stamp_ns) * 1e-9
            return (driver.counts(window[-1]) - driver.counts(window[0])) * signs / dt

        settle_ns = int((timeout + driver.params["card_cycle_s"] + 0.8) * 1e9)
        assert driver.spin_until(
            lambda: p.readings[-1].stamp_ns > stop_ns + settle_ns + 300_000_000, 10.0
        ), f"readings stopped after the commands stopped:\n{driver.process.log_tail()}"
        commanded = rate(stop_ns - 250_000_000, stop_ns)
        after = rate(stop_ns + settle_ns, stop_ns + settle_ns + 300_000_000)
        assert np.all(commanded > 0), f"axes did not move while commanded: {commanded} counts/s"
        assert np.all(after < 0.25 * commanded), (
            f"still moving in the commanded direction after the timeout: {after} vs {commanded} "
            "counts/s"
        )
        d = driver.wait_diagnostics(
            lambda d: int(d.values.get("command_timeouts", 0)) > baseline, 3.0
        )
        assert d is not None, "/diagnostics did not count the command timeout"

    def test_a_stop_command_stops_the_axes(self, fresh_driver):
        """The splitter's stop (every axis zero, ``stop`` true: a refused period) is a command
        like any other: the axes stop moving in the commanded direction within the card latency,
        with commands still arriving (so no watchdog is involved)."""
        driver = fresh_driver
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
        settle_ns = int(
            (driver.params["card_cycle_s"] + 0.8) * 1e9
        )  # latency + the legs' slow pole
        t_end = time.monotonic() + (settle_ns + 400_000_000) * 1e-9
        while time.monotonic() < t_end:
            p.send(0, stamp_ns=p.readings[-1].stamp_ns, stop=True)
            p.spin_for(period)

        def rate(lo_ns, hi_ns):
            window = [r for r in p.readings if lo_ns <= r.stamp_ns <= hi_ns]
            assert len(window) >= 5, f"only {len(window)} readings in [{lo_ns}, {hi_ns}] ns"
            dt = (window[-1].stamp_ns - window[0].stamp_ns) * 1e-9
            return (driver.counts(window[-1]) - driver.counts(window[0])) * signs / dt

        commanded = rate(stop_ns - 250_000_000, stop_ns)
        after = rate(stop_ns + settle_ns, stop_ns + settle_ns + 300_000_000)
        assert np.all(commanded > 0), f"axes did not move while commanded: {commanded} counts/s"
        assert np.all(after < 0.25 * commanded), (
            f"still moving in the commanded direction after stop commands: {after} vs {commanded} "
            "counts/s"
        )
        # Taken as commands: accepted, none rejected. (A driver that accepted them but kept the
        # previous command would also keep its watchdog quiet, and fail the rates above.)
        later = driver.fresh_diagnostics()
        assert int(later.values.get("commands_rejected", 0)) == int(
            before.values.get("commands_rejected", 0)
        ), later.values
        assert (
            int(later.values["commands_accepted"]) > int(before.values["commands_accepted"]) + 20
        )
