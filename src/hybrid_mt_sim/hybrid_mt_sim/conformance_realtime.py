"""The conformance checks of a driver in realtime (readings every control period of wall time, the
watchdog, stop commands); generous bounds, CI machines are noisy."""

from __future__ import annotations

import math
import time

import numpy as np

from hybrid_mt_sim.conformance import (
    DriverSession,
    Skip,
)
from hybrid_mt_sim.conformance_shared import (
    BASE_PATTERN,
    LEG_PATTERN,
    _signs,
    check_endpoint_qos,
    check_joint_states_format,
)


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
