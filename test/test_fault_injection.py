"""Faults injected from outside the graph: processes killed, floods and wrong input from another
process (test/programs/fault_injector.py), the graph observed from this one.

The observer here uses only rclpy, the message packages and literal topic names and QoS
profiles of its own; nothing of the nodes' code. Starting the graph (hybrid_mt_bringup.runner,
and the bench's circle path as a long realtime trajectory) is setup, not observation.

Timing bounds were measured on this machine (2 cores, shared) before they were fixed; the timed
tests run the loop nodes at nice -10, as the bench does (a controller runs ahead of other work
on its host), and the observer too while it times a latency:

* allocation service killed (realtime, GA, 150 periods at the fallback, 8 runs): observer
  latency reading -> axis command at the fallback median 2.7-3.5 ms, p99 4.4-6.1 ms, max
  5.5-7.9 ms. Missed periods 0 in every run; the service is back 2.1-3.1 s after its restart;
  the breaker opened 9-233 ms after the kill (the first request after it).
* trajectory generator killed (4 runs): HOLD 56-59 ms after the state of the last sample
  (k = 3); the generator was 114-192 samples ahead of the controller at the kill (it starts on
  its first subscriber, before the controller's start handshake ends), so the HOLD came
  2.3-3.9 s after the kill; the largest gap in the motion commands before it 22.7-26.3 ms.
* card driver killed (7 runs): HOLD state 81-92 ms after the last reading; ERROR diagnostics
  0.3-1.7 ms after the HOLD state.
* floods, 5000 messages in 1 s, serialized once (8 runs): the injector reached 4990-5000/s.
  Counted by the node: 100 % on every loop topic, planned path 25-57 % (the rest is lost in its
  queue inside DDS). Period p99 20.1-23.5 ms on every topic (before the raw subscriptions, the
  deeper input queues and the driver's clock thread: 24-152 ms, with HOLDs).
* wrong frame (lockstep, 4 runs): the injected axis command of a step reached the observer
  before the splitter's in 222-336 of 500 steps.
"""

import math
import os
import signal
import time
from pathlib import Path as FilePath

import pytest
import rclpy
from ament_index_python.packages import get_package_share_directory
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from hybrid_mt_bringup.bench_circle import _circle_csv
from hybrid_mt_bringup.runner import Graph, default_launch_file, parse_launch
from hybrid_mt_msgs.msg import AxisCommand, ControllerState, MotionCommand, TaskSpaceReference

pytestmark = pytest.mark.graph

PERIOD_S = 0.02
FRAME = "hmt_base"
WRONG_FRAME = "map"
#: The observer's own profiles: live samples only (volatile), queues deeper than any run.
LIVE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
CONTROLLER = "hmt: ccpm_controller"
SPLITTER = "hmt: ik_splitter"
DRIVER = "hmt: pci8134_sim"


@pytest.fixture
def domain(isolated_domain):
    rclpy.init(args=[])
    yield isolated_domain
    rclpy.try_shutdown()


def stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class Observer(Node):
    """What the graph says, with monotonic arrival times (the injector's clock too)."""

    def __init__(self, streams=("axis", "readings", "references", "motion")):
        """``streams``: which of the flooded streams to record besides the controller's state
        and /diagnostics (each recorded stream costs this process its flood, and a flooded
        observer's arrival times say more about the observer than about the graph)."""
        super().__init__("hmt_fault_injection_observer")
        self.states, self.motion, self.axis, self.readings, self.references = [], [], [], [], []
        self.diagnostics = []  # (arrival, name, level, {key: value})
        self.max_state_step = -1
        # (arrival, step, stamp s): controller states beyond every step before; the stamp is
        # that of the readings the step was computed from (the driver's instant).
        self.real_states = []
        now = time.monotonic
        self.create_subscription(ControllerState, "/hmt/controller_state", self.on_state, LIVE)
        if "motion" in streams:
            self.create_subscription(
                MotionCommand,
                "/hmt/motion_command",
                lambda m: self.motion.append((now(), m)),
                LIVE,
            )
        for stream, kind, topic in (
            ("axis", AxisCommand, "/hmt/axis_command"),
            ("readings", JointState, "/hmt/joint_states"),
            ("references", TaskSpaceReference, "/hmt/reference"),
        ):
            if stream in streams:
                store = getattr(self, stream)
                self.create_subscription(
                    kind, topic, lambda m, store=store: store.append((now(), m)), LIVE
                )
        self.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, 500)
        self.executor_ = EventsExecutor()
        self.executor_.add_node(self)

    def on_state(self, msg):
        t = time.monotonic()
        self.states.append((t, msg))
        if msg.step_index > self.max_state_step:
            self.max_state_step = msg.step_index
            stamp_s = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            self.real_states.append((t, msg.step_index, stamp_s))

    def on_diagnostics(self, msg):
        t = time.monotonic()
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            level = status.level  # a byte in rclpy
            level = level[0] if isinstance(level, bytes) else int(level)
            self.diagnostics.append((t, status.name, level, values))

    def spin_for(self, seconds: float, graph=None) -> None:
        self.spin_until(lambda: False, seconds, graph)

    def spin_until(self, predicate, timeout_s: float, graph=None) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.executor_.spin_once(timeout_sec=0.005)
            if predicate():
                return True
            if graph is not None:
                assert not graph.dead(), f"node died: {graph.dead()}"
        return False

    def mode(self):
        return self.states[-1][1].mode if self.states else None

    def diag(self, name: str, since: float = -math.inf, until: float = math.inf):
        return [(t, lv, v) for t, n, lv, v in self.diagnostics if n == name and since <= t < until]

    def last_value(self, name: str, key: str, until: float = math.inf, default=None):
        found = [v[key] for t, _, v in self.diag(name, until=until) if key in v]
        return found[-1] if found else default

    def counter(self, name: str, keys, until: float = math.inf) -> int:
        return sum(int(self.last_value(name, k, until, "0")) for k in keys)

    def running(self, n_states: int) -> bool:
        live = [m for _, m in self.states if m.mode == ControllerState.MODE_RUNNING]
        return len(live) > n_states

    def close(self):
        self.executor_.remove_node(self)
        self.executor_.shutdown()
        self.destroy_node()


def launch(env, log_dir, **arguments):
    """(graph, node specs) of the launch file with these arguments, started."""
    _, nodes = parse_launch(default_launch_file(), {k: str(v) for k, v in arguments.items()})
    return Graph(nodes, env=env, log_dir=log_dir).start(), nodes


def shipped_gains(trajectory: str) -> str:
    return str(
        FilePath(get_package_share_directory("hybrid_mt_bringup"))
        / "config"
        / f"gains_{trajectory}.yaml"
    )


def long_realtime_path(tmp_path, duration_s: float) -> dict:
    """Launch arguments of a realtime run on the bench's circle (a 10 s lap repeated). The
    shipped gains of trajectory one track it without a HOLD in the in-process simulator with
    every allocation strategy (the bench's circle_gains would cost a 66 s tuning here)."""
    csv = _circle_csv(tmp_path / "circle.csv", duration_s)
    return {
        "trajectory": str(csv.resolve()),
        "clock_mode": "realtime",
        "gains_file": shipped_gains("one"),
    }


class observer_niceness:
    """Every thread of this (the observer's) process at ``nice`` while a latency is measured, so
    its arrival times are as prompt as the graph's own; ``restore`` puts the old value back."""

    def __init__(self, nice: int) -> None:
        self.before = os.getpriority(os.PRIO_PROCESS, 0)
        self.set(nice)

    @staticmethod
    def set(nice: int) -> None:
        for tid in os.listdir("/proc/self/task"):
            try:
                os.setpriority(os.PRIO_PROCESS, int(tid), nice)
            except (PermissionError, ProcessLookupError):
                pass

    def restore(self) -> None:
        self.set(self.before)


def quantile(values, q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, math.ceil(q * len(ordered)) - 1))]


def p99(values) -> float:
    return quantile(values, 0.99)


def p90(values) -> float:
    return quantile(values, 0.90)


#: The loop nodes' nice value in the timed tests, as the bench runs them: ahead of other work on
#: the host, as a controller is run (the latencies then are the graph's, not the host's queue).
LOOP_NICENESS = -10


# -- 1. allocation service killed: the breaker -------------------------------------------------
#: Commands at the fallback, reading -> command (observer arrivals): the median may exceed that of
#: the same run's commands with the service answering (before the kill) by at most this, ms. A
#: splitter that waited out the 5 ms budget each period instead of taking the fallback at once
#: would add about 5 ms. Compared within one run, as the machine's speed varies between runs
#: (absolute medians measured here 2.4-7.0 ms, both sides alike; they are printed).
FALLBACK_LATENCY_EXCESS_MS = 1.0
#: The feedback watchdog of the breaker and flood tests' machine file, periods (machine.yaml: 3).
#: These tests are about the breaker and the input gate. On this shared VM a vCPU is now and then
#: taken away for a few hundred ms (steal time in /proc/stat; instrumented runs saw the
#: controller's own timers stop for 343 ms while the driver kept publishing), and the 60 ms
#: watchdog then holds the path, rightly, and ends what the test measures. The watchdog's own
#: faults are test_killed_driver_* and test_killed_trajectory_generator_*.
BREAKER_TEST_FEEDBACK_TIMEOUT_PERIODS = 50


def patient_machine_file(machine_variant) -> str:
    """The default machine file with the feedback watchdog at
    BREAKER_TEST_FEEDBACK_TIMEOUT_PERIODS."""
    watchdog = "feedback_timeout_periods: {} "
    path, _ = machine_variant(
        (watchdog.format(3), watchdog.format(BREAKER_TEST_FEEDBACK_TIMEOUT_PERIODS))
    )
    return str(path)


#: The loop composed in one process (composed_graph), the service left to a process of its own
#: so that it can be killed and restarted alone.
COMPOSED_BUT_THE_SERVICE = {"composed": "true", "composed_exclude": "mu_allocator"}


@pytest.mark.parametrize("mode", [{}, COMPOSED_BUT_THE_SERVICE], ids=["processes", "composed"])
def test_killed_allocation_service_opens_the_breaker_and_its_restart_closes_it(
    mode, domain, tmp_path, machine_variant
):
    graph, nodes = launch(
        domain,
        tmp_path / "logs",
        allocation_strategy="ga",
        process_niceness=LOOP_NICENESS,
        machine_file=patient_machine_file(machine_variant),
        **long_realtime_path(tmp_path, 40.0),
        **mode,
    )
    obs = Observer(("axis", "readings"))
    restarted = None
    niceness = observer_niceness(LOOP_NICENESS)
    try:
        # Killed while the service answers: the last 10 periods served by it, so the breaker is
        # closed. (On this loaded host a live answer now and then misses the 5 ms budget and the
        # breaker is open for a probe period; killed then, the breaker would not change.)
        assert obs.spin_until(
            lambda: (
                obs.running(130)
                and len(obs.axis) >= 10
                and all(
                    m.allocation_source == AxisCommand.ALLOCATION_SERVICE
                    for _, m in obs.axis[-10:]
                )
            ),
            60,
            graph,
        ), "graph did not start, or the service did not answer 10 periods in a row"
        killed_at = time.monotonic()
        graph.processes["mu_allocator"].send_signal(signal.SIGKILL)
        obs.spin_for(3.0)  # 150 periods without the service
        (spec,) = [s for s in nodes if s.name == "mu_allocator"]
        restart_at = time.monotonic()
        restarted = Graph([spec], env=domain, log_dir=tmp_path / "restart").start()
        back = obs.spin_until(
            lambda: any(
                t > restart_at and m.allocation_source == AxisCommand.ALLOCATION_SERVICE
                for t, m in obs.axis[-5:]
            ),
            30,
        )
        back_at = time.monotonic()
        obs.spin_for(1.5)
        assert set(graph.dead()) == {"mu_allocator"}, graph.dead()
        assert not restarted.dead(), restarted.dead()

        axis_by_stamp = {}
        for t, m in obs.axis:
            if m.header.frame_id == FRAME:
                axis_by_stamp.setdefault(stamp_ns(m.header.stamp), (t, m))
        window = [(t, r) for t, r in obs.readings if killed_at <= t < restart_at]
        missed = [r for _, r in window if stamp_ns(r.header.stamp) not in axis_by_stamp]
        assert len(missed) <= 1, f"{len(missed)} of {len(window)} periods had no axis command"
        answered = [
            (t, axis_by_stamp[stamp_ns(r.header.stamp)])
            for t, r in window
            if stamp_ns(r.header.stamp) in axis_by_stamp
        ]
        first_fallback = next(
            i
            for i, (_, (_, m)) in enumerate(answered)
            if m.allocation_source == AxisCommand.ALLOCATION_FALLBACK
        )
        later = answered[first_fallback + 1 :]
        assert len(later) > 100
        assert all(
            m.allocation_source == AxisCommand.ALLOCATION_FALLBACK and (m.mu_x, m.mu_y) == (1, 1)
            for _, (_, m) in later
        )
        assert back, "no command from the service within 30 s of its restart"
        opened = [
            (t, v)
            for t, _, v in obs.diag(SPLITTER, since=killed_at)
            if v.get("allocation_breaker") == "open"
        ]
        assert opened, "no /diagnostics with allocation_breaker open"
        assert int(opened[0][1]["breaker_trips"]) >= 1
        # Published at once when it opens, in the callback that sends the first fallback command
        # (the 1 Hz heartbeat would come up to 1 s later): measured from that command's arrival,
        # so a stall of the splitter's process delays both alike.
        first_fallback_at = answered[first_fallback][1][0]
        assert opened[0][0] - first_fallback_at <= 0.1, (opened[0][0], first_fallback_at)
        closed = [
            (t, v)
            for t, _, v in obs.diag(SPLITTER, since=restart_at)
            if v.get("allocation_breaker") == "closed"
        ]
        assert closed, "no /diagnostics with allocation_breaker closed after the restart"
        assert int(closed[-1][1]["breaker_probes"]) >= 1
        assert all(m.mode == ControllerState.MODE_RUNNING for t, m in obs.states if t > killed_at)
        # Observer arrival of the axis command minus that of its reading; before the kill (the
        # service answering) for comparison. Measured here: see the module's notes.
        before = [
            (ta - tr) * 1e3
            for tr, r in obs.readings
            if tr < killed_at and stamp_ns(r.header.stamp) in axis_by_stamp
            for ta, _ in [axis_by_stamp[stamp_ns(r.header.stamp)]]
        ][-150:]
        latency_ms = sorted((ta - tr) * 1e3 for tr, (ta, _) in later)
        summary = (
            f"breaker: fallback latency median {latency_ms[len(latency_ms) // 2]:.2f} ms "
            f"p99 {p99(latency_ms):.2f} ms max {latency_ms[-1]:.2f} ms over {len(latency_ms)} "
            f"(with the service before the kill: median {sorted(before)[len(before) // 2]:.2f} "
            f"p99 {p99(before):.2f} max {max(before):.2f}); missed {len(missed)}; "
            f"back {back_at - restart_at:.2f} s after the restart; opened "
            f"{(opened[0][0] - killed_at) * 1e3:.0f} ms after the kill"
        )
        print(summary)
        median_before = sorted(before)[len(before) // 2]
        assert latency_ms[len(latency_ms) // 2] <= median_before + FALLBACK_LATENCY_EXCESS_MS, (
            summary
        )
    finally:
        obs.close()
        niceness.restore()
        if restarted is not None:
            restarted.stop()
        graph.stop()


# -- 2. liveness: the reference stops coming ---------------------------------------------------
def test_killed_trajectory_generator_holds_with_the_missing_step_and_never_sits_silent(
    domain, tmp_path
):
    graph, _ = launch(
        domain,
        tmp_path / "logs",
        trajectory="one",
        clock_mode="realtime",
        allocation_strategy="fixed",
    )
    obs = Observer(("references", "motion"))
    try:
        assert obs.spin_until(lambda: obs.running(130), 60, graph), "graph did not start"
        killed_at = time.monotonic()
        graph.processes["trajectory_generator"].send_signal(signal.SIGKILL)
        assert obs.spin_until(lambda: obs.mode() == ControllerState.MODE_HOLD, 10), "no HOLD"
        obs.spin_for(0.3)
        hold_at, hold = next((t, m) for t, m in obs.states if m.mode == ControllerState.MODE_HOLD)
        last_reference = max(m.step_index for _, m in obs.references)
        prefix = f"reference for step {last_reference + 1} missing for "
        assert hold.hold_reason.startswith(prefix), (hold.hold_reason, prefix)
        k = int(hold.hold_reason[len(prefix) :].split()[0])
        assert k >= 1
        # After the kill the controller runs on the samples it has (the generator runs 10
        # ahead of its clock, and further ahead of the controller by the start handshake: it
        # starts on its first subscriber), then k periods without one, then holds.
        step_at_kill = max(m.step_index for t, m in obs.states if t <= killed_at)
        ahead = last_reference - step_at_kill
        last_used_at = max(
            t for t, m in obs.states if m.step_index == last_reference and t < hold_at
        )
        delay_s = hold_at - killed_at
        late_s = hold_at - last_used_at
        assert late_s <= (k + 1) * PERIOD_S + 0.04, (late_s, hold.hold_reason)
        assert delay_s <= (ahead + k + 1) * PERIOD_S + 0.06, (delay_s, ahead, hold.hold_reason)
        # Never RUNNING without commands: motion commands keep coming until the HOLD state.
        stream = [t for t, m in obs.motion if killed_at <= t <= hold_at] + [hold_at]
        gaps_ms = [(b - a) * 1e3 for a, b in zip(stream, stream[1:])]
        assert max(gaps_ms) <= 3 * PERIOD_S * 1e3, gaps_ms
        assert all(m.mode == ControllerState.MODE_RUNNING for t, m in obs.states if t < hold_at)
        print(
            f"reference missing: {ahead} samples ahead at the kill, HOLD {delay_s * 1e3:.0f} ms "
            f"after the kill and {late_s * 1e3:.1f} ms after the state of the last sample, "
            f"k = {k}, max gap {max(gaps_ms):.1f} ms"
        )
    finally:
        obs.close()
        graph.stop()


# -- 3. floods on every input ------------------------------------------------------------------
#: topic -> (node, counters that count what it dropped, share of the flood they must count:
#: the rest may be lost in the DDS reader queues, KEEP_LAST 100, depth 1 for the latched path;
#: measured shares in the module's notes). Bool(false) on /hmt/estop is not a fault: not counted.
FLOOD_COUNTERS = {
    "/hmt/reference": (CONTROLLER, ("rejected_reference", "duplicates_dropped"), 0.25),
    "/hmt/joint_states": (CONTROLLER, ("rejected_joint_states", "duplicates_dropped"), 0.25),
    "/hmt/motion_command": (SPLITTER, ("rejected_motion_command", "duplicates_dropped"), 0.25),
    "/hmt/axis_command": (DRIVER, ("commands_rejected",), 0.25),
    "/hmt/planned_path": (CONTROLLER, ("rejected_planned_path", "duplicates_dropped"), 0.2),
    "/hmt/estop": (None, (), 0.0),
}
FLOOD_RATE_HZ = 5000.0
FLOOD_S = 1.0
FLOOD_GAP_S = 1.5  # > the 1 s diagnostics period: a status between two floods
#: Control period while a flood lasts: intervals between the instants (the readings' stamps, the
#: driver's clock) of the successive steps the controller computed, from its states (a topic no
#: flood touches): a period the driver's timer stretched, or an instant the controller skipped,
#: shows; the observer's own scheduling does not. The commands' side of the loop, splitter and
#: card included, is the driver's overrun count over the same flood. A timing bound, so it is
#: compared within the run (timings on these shared machines are compared in one run): a flood's
#: p90 may exceed the p90 of the second before it by at most FLOOD_PERIOD_EXCESS_MS, and its
#: median must stay within FLOOD_MEDIAN_SLACK_MS of the period. The p90, not the p99: over the
#: about 58 intervals of a flood the p99 is the largest one, which one stall of the host decides
#: (the quiet seconds themselves had p99 20.6-39.2 ms here). As an absolute bound, p99 <= 25 ms,
#: it held in 8 runs at 20.1-23.5 ms and failed a fresh-clone run at 25.7-39.5 ms on every flood.
#: Measured with this rule (3 runs, 18 floods): p90 20.0-22.7 ms, the second before 20.1-22.7 ms,
#: a flood at most 1.8 ms above its quiet second.
FLOOD_PERIOD_EXCESS_MS = 5.0
FLOOD_MEDIAN_SLACK_MS = 1.0


# Processes only: composed (one thread for the whole loop) a 5000/s flood of readings or
# references doubles the period (p90 40 ms, measured; docs/graph.md), which is why the launch
# file's default is a process per node.
def test_floods_of_replays_on_every_input_are_counted_and_do_not_take_the_period(
    domain, tmp_path, start_peer, machine_variant
):
    graph, _ = launch(
        domain,
        tmp_path / "logs",
        allocation_strategy="fixed",
        process_niceness=LOOP_NICENESS,
        # A flood that takes the period shows in the period and the steps below; the watchdog
        # would also trip on the host's own stalls (patient_machine_file).
        machine_file=patient_machine_file(machine_variant),
        **long_realtime_path(tmp_path, 40.0),
    )
    obs = Observer(())
    try:
        assert obs.spin_until(lambda: obs.running(130), 60, graph), "graph did not start"
        injector = start_peer(
            "fault_injector.py", "flood", FLOOD_RATE_HZ, FLOOD_S, FLOOD_GAP_S, *FLOOD_COUNTERS
        )
        obs.spin_until(lambda: injector.process.poll() is not None, 90, graph)
        rc, records, err = injector.finish(10)
        assert rc == 0, (records, err[-2000:])
        obs.spin_for(1.2, graph)  # the last status after the last flood
        assert not graph.dead(), graph.dead()
        floods = {r["topic"]: r for r in records}
        assert list(floods) == list(FLOOD_COUNTERS), records
        report, failures = [], []
        for topic, (node, keys, share) in FLOOD_COUNTERS.items():
            f = floods[topic]
            start, end = f["start"], f["end"]
            during = [(s, at) for t, s, at in obs.real_states if start - 0.1 <= t <= end + 0.1]
            steps = [s for s, _ in during]
            instants = [at for _, at in during]
            intervals_ms = [(b - a) * 1e3 for a, b in zip(instants, instants[1:])] or [math.inf]
            modes = {m.mode for t, m in obs.states if start <= t <= end + 0.3}
            advanced = steps[-1] - steps[0] if steps else 0
            expected = (end - start + 0.2) / PERIOD_S
            line = (
                f"{topic}: {f['sent']} at {f['rate_hz']:.0f}/s, period p99 "
                f"{p99(intervals_ms):.1f} ms max {max(intervals_ms):.1f} ms, "
                f"{advanced} steps of {expected:.0f}"
            )
            overruns = obs.counter(DRIVER, ("commands_overrun",), until=end + FLOOD_GAP_S) - (
                obs.counter(DRIVER, ("commands_overrun",), until=start)
            )
            line += f", {overruns} overruns"
            if node is not None:
                before = obs.counter(node, keys, until=start)
                after = obs.counter(node, keys, until=end + FLOOD_GAP_S)
                line += f", counted {after - before} ({(after - before) / f['sent']:.0%})"
                if after - before < share * f["sent"]:
                    failures.append(f"{topic}: not counted")
            quiet = [at for t, _, at in obs.real_states if start - 1.0 <= t < start - 0.05]
            quiet_ms = [(b - a) * 1e3 for a, b in zip(quiet, quiet[1:])] or [math.inf]
            line += (
                f", p90 {p90(intervals_ms):.1f} ms; the second before it: p90 "
                f"{p90(quiet_ms):.1f} ms, p99 {p99(quiet_ms):.1f} ms"
            )
            report.append(line)
            # The achieved rate (Python, publishing in bursts of 25 without spinning).
            if f["rate_hz"] < 0.9 * FLOOD_RATE_HZ:
                failures.append(f"{topic}: injector reached only {f['rate_hz']:.0f}/s")
            if p90(intervals_ms) > p90(quiet_ms) + FLOOD_PERIOD_EXCESS_MS:
                failures.append(
                    f"{topic}: period p90 {p90(intervals_ms):.1f} ms, quiet {p90(quiet_ms):.1f} ms"
                )
            median_ms = sorted(intervals_ms)[len(intervals_ms) // 2]
            if median_ms > PERIOD_S * 1e3 + FLOOD_MEDIAN_SLACK_MS:
                failures.append(f"{topic}: period median {median_ms:.1f} ms")
            if modes != {ControllerState.MODE_RUNNING}:
                failures.append(f"{topic}: modes {modes}")
            # No freeze: the step advances with the period through the flood.
            if advanced < 0.8 * expected:
                failures.append(f"{topic}: {advanced} steps of {expected:.0f}")
        print("floods:\n" + "\n".join(report))
        assert not failures, "\n".join(failures + report)
        total_before = int(
            obs.last_value(CONTROLLER, "inputs_rejected", floods["/hmt/reference"]["start"], "0")
        )
        assert int(obs.last_value(CONTROLLER, "inputs_rejected", default="0")) > total_before
        assert obs.mode() == ControllerState.MODE_RUNNING
    finally:
        obs.close()
        graph.stop()


# -- 4. the card driver killed -----------------------------------------------------------------
def test_killed_driver_holds_within_100_ms_of_the_last_reading_and_says_so_at_once(
    domain, tmp_path
):
    graph, _ = launch(
        domain,
        tmp_path / "logs",
        trajectory="one",
        clock_mode="realtime",
        allocation_strategy="fixed",
    )
    obs = Observer(("readings",))
    try:
        assert obs.spin_until(lambda: len(obs.states) > 130, 60, graph), "graph did not start"
        graph.processes["pci8134_sim"].send_signal(signal.SIGKILL)
        assert obs.spin_until(lambda: obs.mode() == ControllerState.MODE_HOLD, 10), "no HOLD"
        hold_at, hold = next((t, m) for t, m in obs.states if m.mode == ControllerState.MODE_HOLD)

        def errors():
            return [
                t for t, level, v in obs.diag(CONTROLLER) if level == 2 and v.get("mode") == "HOLD"
            ]

        assert obs.spin_until(lambda: errors(), 3), "no ERROR diagnostics with mode HOLD"
        last_reading_at = max(t for t, _ in obs.readings)
        assert "feedback lost" in hold.hold_reason, hold.hold_reason
        held_ms = (hold_at - last_reading_at) * 1e3
        diag_ms = (errors()[0] - hold_at) * 1e3
        print(
            f"driver killed: HOLD {held_ms:.1f} ms after the last reading, ERROR diagnostics "
            f"{diag_ms:.1f} ms after the HOLD state"
        )
        assert held_ms <= 100.0, hold.hold_reason
        assert diag_ms <= 20.0
    finally:
        obs.close()
        graph.stop()


# -- 5. wrong frame on every stamped input -----------------------------------------------------
def lockstep_run(env, log_dir, start_peer=None):
    """A lockstep run of trajectory one (fixed allocation), started by the observer once it
    (and the injector, if any) is matched; returns (axis by step, states by step, observer,
    injector records)."""
    graph, _ = launch(
        env,
        log_dir,
        trajectory="one",
        allocation_strategy="fixed",
        lockstep_autostart="false",
    )
    obs = Observer(("axis",))
    injector = start_peer("fault_injector.py", "wrong_frame", WRONG_FRAME) if start_peer else None
    client = obs.create_client(Trigger, "/hmt/start")
    try:
        injected = injector is not None

        def matched():
            topics = {
                "/hmt/axis_command": 1 + injected,
                "/hmt/motion_command": 1 + injected,
                "/hmt/reference": 1 + injected,
                "/hmt/planned_path": 1 + injected,
                "/hmt/controller_state": 1,
            }
            return (
                client.service_is_ready()
                and all(obs.count_publishers(t) >= n for t, n in topics.items())
                and obs.count_subscribers("/hmt/joint_states") >= 1 + injected  # controller
            )

        assert obs.spin_until(matched, 60, graph), "graph (or injector) did not come up"
        obs.spin_for(1.0)  # the nodes match the injector too
        future = client.call_async(Trigger.Request())
        assert obs.spin_until(future.done, 20, graph) and future.result().success
        assert obs.spin_until(
            lambda: obs.mode() in (ControllerState.MODE_FINISHED, ControllerState.MODE_HOLD),
            180,
            graph,
        ), "the run did not end"
        assert obs.mode() == ControllerState.MODE_FINISHED, obs.states[-1][1].hold_reason
        records = []
        if injected:
            obs.spin_until(lambda: injector.process.poll() is not None, 30, graph)
            rc, records, err = injector.finish(10)
            assert rc == 0, (records, err[-2000:])
        obs.spin_for(1.2, graph)
        axis = {}
        for _, m in obs.axis:
            if m.header.frame_id == FRAME:
                axis.setdefault(m.step_index, m)
        states = {}
        for _, m in obs.states:
            states.setdefault(m.step_index, m)
        return axis, states, obs, records
    finally:
        obs.destroy_client(client)
        obs.close()
        graph.stop()


#: Share of the injected axis commands for the current step that reached the driver before the
#: splitter's (and were rejected for their frame): without the check each would have replaced
#: the real command of its step. Measured: see the module's notes.
AXIS_RACE_WON = 0.25


def axis_key(m: AxisCommand):
    return (
        tuple(m.leg_command),
        tuple(m.base_command),
        m.mu_x,
        m.mu_y,
        m.allocation_source,
        m.stop,
        stamp_ns(m.header.stamp),
    )


def state_key(m: ControllerState):
    v = lambda t: (t.x, t.y, t.z, t.alpha, t.beta, t.gamma)  # noqa: E731
    return (m.mode, v(m.reference_pose), v(m.actual_pose), m.position_path_distance_mm)


def test_wrong_frame_on_every_stamped_input_is_rejected_and_changes_no_command(
    domain, tmp_path, start_peer
):
    clean_axis, clean_states, _, _ = lockstep_run(domain, tmp_path / "clean")
    axis, states, obs, records = lockstep_run(domain, tmp_path / "injected", start_peer)
    assert sorted(clean_axis) == list(range(500))
    assert sorted(axis) == list(range(500))
    different = [n for n in range(500) if axis_key(axis[n]) != axis_key(clean_axis[n])]
    assert not different, f"{len(different)} axis commands differ, first at step {different[:5]}"
    assert sorted(states) == sorted(clean_states)
    changed = [n for n in clean_states if state_key(states[n]) != state_key(clean_states[n])]
    assert not changed, f"{len(changed)} controller states differ, first at {changed[:5]}"

    counts = next(r["counts"] for r in records if r.get("phase") == "done")
    assert counts["axis"] >= 490 and counts["motion"] >= 900 and counts["reference"] >= 1400
    seen = {
        name: {v.get("last_rejection", "") for _, _, v in obs.diag(name)}
        for name in (CONTROLLER, SPLITTER, DRIVER)
    }

    def reason(topic):
        return f"{topic} header.frame_id: expected '{FRAME}', got '{WRONG_FRAME}'"

    for name, topic in (
        (CONTROLLER, "/hmt/reference"),
        (CONTROLLER, "/hmt/planned_path"),
        (SPLITTER, "/hmt/motion_command"),
        (DRIVER, "/hmt/axis_command"),
    ):
        assert any(reason(topic) in text for text in seen[name]), (topic, seen[name])
    # The counters: an injected message that reaches a node after the real one of its step is
    # a duplicate there (dropped before any check, counted as such); one that comes first is
    # the one a missing frame check would have let through. Measured: see the module's notes.
    got = {
        "reference": obs.counter(CONTROLLER, ("rejected_reference",)),
        "path": obs.counter(CONTROLLER, ("rejected_planned_path",)),
        "motion": obs.counter(SPLITTER, ("rejected_motion_command",)),
        "axis": obs.counter(DRIVER, ("commands_rejected",)),
    }
    summary = f"wrong frame: injected {counts}, rejected {got}"
    print(summary)
    # The reference for n + 11, n + 12 and the motion command for n + 2 always come before the
    # real ones (half of what is sent); the axis command for step n races the real one.
    assert got["reference"] >= 0.45 * counts["reference"], summary
    assert got["motion"] >= 0.45 * counts["motion"], summary
    assert got["path"] >= 0.9 * counts["path"], summary
    assert got["axis"] >= 0.9 * counts["axis"], summary
    # The test can fail: the injected axis command of a step mostly reaches the observer (and
    # so the driver, on the same host) before the splitter's; without the frame check the driver
    # would have taken it and advanced, and the real one would have been a repeat.
    first = {}
    for t, m in obs.axis:
        first.setdefault((m.step_index, m.header.frame_id), t)
    won = sum(1 for n in range(500) if first.get((n, WRONG_FRAME), math.inf) < first[(n, FRAME)])
    assert won >= AXIS_RACE_WON * 500, f"{won} of 500 injected axis commands came first"
    print(f"wrong frame: {won} of 500 injected axis commands came before the real one")


# -- 6. a planned path with a NaN --------------------------------------------------------------
def test_a_planned_path_with_a_nan_is_rejected_and_the_real_path_kept(
    domain, tmp_path, start_peer
):
    graph, _ = launch(
        domain,
        tmp_path / "logs",
        trajectory="one",
        clock_mode="realtime",
        allocation_strategy="fixed",
    )
    obs = Observer(())
    try:
        assert obs.spin_until(
            lambda: (
                obs.running(60)
                and obs.states[-1][1].position_path_distance_mm > 0
                and obs.diag(CONTROLLER)
            ),
            60,
            graph,
        ), "graph did not start"
        before = obs.counter(CONTROLLER, ("rejected_planned_path",))
        injector = start_peer("fault_injector.py", "nan_path", 5)
        rc, records, err = injector.finish(60)
        assert rc == 0, (records, err[-2000:])
        assert obs.spin_until(
            lambda: obs.counter(CONTROLLER, ("rejected_planned_path",)) > before, 3, graph
        ), "the NaN path was not counted"
        counted_at = obs.diag(CONTROLLER)[-1][0]
        why = obs.last_value(CONTROLLER, "last_rejection", default="")
        assert "planned_path" in why or "planned path" in why, why
        assert "finite" in why, why
        assert obs.spin_until(
            lambda: len([1 for t, _ in obs.states if t > counted_at]) >= 25, 5, graph
        )
        after = [m.position_path_distance_mm for t, m in obs.states if t > counted_at][:25]
        assert all(math.isfinite(d) and d > 0 for d in after), after
        assert obs.mode() == ControllerState.MODE_RUNNING
    finally:
        obs.close()
        graph.stop()
