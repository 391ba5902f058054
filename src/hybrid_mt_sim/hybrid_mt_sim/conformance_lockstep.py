"""The conformance checks of a driver in lockstep (it owns time: /clock advances one period per
accepted command); all exact."""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.qos import ReliabilityPolicy

from hybrid_mt_sim.conformance import (
    DriverSession,
    Skip,
)
from hybrid_mt_sim.conformance_shared import (
    BASE_PATTERN,
    LEG_PATTERN,
    _assert_counts_equal,
    _signs,
    check_endpoint_qos,
    check_joint_states_format,
)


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
