"""The host stall monitor (hybrid_mt_bringup.stall_monitor): gap recording, the attribution of
the driver's missed instants to gaps, and one short run of the real process."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hybrid_mt_bringup.stall_monitor import (
    LATE,
    OVERRUN,
    SLACK_S,
    GapRecorder,
    attribute,
    event_windows,
    gaps_in,
    parse_miss_events,
    reported_in_window,
    run,
)

WINDOWS = event_windows(control_period_s=0.02, command_wait_s=0.008)
T0 = 1000.0


def test_windows_are_the_command_wait_and_the_control_period():
    assert WINDOWS == {LATE: 0.008, OVERRUN: 0.02}


def test_a_gap_overlapping_the_window_explains_the_event():
    gaps = [(T0 + 0.005, T0 + 0.015)]  # inside the late window's 8 ms
    result = attribute([(LATE, T0), (OVERRUN, T0)], gaps, WINDOWS)
    assert result.explained == {LATE: 1, OVERRUN: 1}
    assert result.unexplained == {LATE: 0, OVERRUN: 0} and result.unexplained_events == []


def test_a_gap_covering_the_whole_window_explains_it():
    result = attribute([(LATE, T0)], [(T0 - 0.05, T0 + 0.05)], WINDOWS)
    assert result.explained[LATE] == 1


def test_a_gap_just_outside_the_window_does_not():
    after_late = T0 + 0.008 + SLACK_S + 1e-4  # starts just after the late window closes
    before = T0 - SLACK_S - 1e-4  # ends just before the window (slack included) opens
    gaps = [(after_late, after_late + 0.005), (before - 0.005, before)]
    result = attribute([(LATE, T0)], gaps, WINDOWS)
    assert result.explained[LATE] == 0 and result.unexplained_events == [(LATE, T0)]
    # The same gap after the late window is inside the overrun's 20 ms window.
    assert attribute([(OVERRUN, T0)], gaps, WINDOWS).explained[OVERRUN] == 1


def test_slack_and_touching_edges():
    edge = T0 + 0.008 + SLACK_S
    assert attribute([(LATE, T0)], [(edge, edge + 0.004)], WINDOWS).explained[LATE] == 1
    # A stall that ends just before the readings go out (within the slack) explains them.
    assert attribute([(LATE, T0)], [(T0 - 0.02, T0 - 0.001)], WINDOWS).explained[LATE] == 1
    no_slack = attribute([(LATE, T0)], [(edge, edge + 0.004)], WINDOWS, slack_s=0)
    assert no_slack.explained[LATE] == 0


def test_short_gaps_do_not_count():
    short = [(T0 + 0.001, T0 + 0.0025)]  # 1.5 ms: below the 2 ms that can matter
    assert attribute([(LATE, T0)], short, WINDOWS).unexplained[LATE] == 1
    assert attribute([(LATE, T0)], short, WINDOWS, min_gap_s=0.001).explained[LATE] == 1


def test_no_gaps_leaves_every_event_unexplained():
    events = [(OVERRUN, T0 + 0.02), (LATE, T0), (LATE, T0 + 0.02)]
    result = attribute(events, [], WINDOWS)
    assert result.explained == {LATE: 0, OVERRUN: 0}
    assert result.unexplained == {LATE: 2, OVERRUN: 1}
    assert result.unexplained_events == [(LATE, T0), (LATE, T0 + 0.02), (OVERRUN, T0 + 0.02)]
    assert attribute([], [], WINDOWS).unexplained == {LATE: 0, OVERRUN: 0}


def test_one_gap_explains_several_events_and_not_a_later_one():
    gap = [(T0 + 0.01, T0 + 0.05)]  # a 40 ms stall across two instants
    events = [(LATE, T0 + 0.02), (OVERRUN, T0 + 0.02), (LATE, T0 + 0.04), (LATE, T0 + 0.2)]
    result = attribute(events, gap, WINDOWS)
    assert result.explained == {LATE: 2, OVERRUN: 1}
    assert result.unexplained_events == [(LATE, T0 + 0.2)]


def test_many_gaps_in_any_order():
    # A long early gap must still be found past later, shorter ones (sorted by start).
    gaps = [(T0 + 0.3, T0 + 0.305), (T0 - 1.0, T0 + 0.1), (T0 + 0.2, T0 + 0.204)]
    events = [(LATE, T0 + 0.09), (LATE, T0 + 0.15), (LATE, T0 + 0.299)]
    result = attribute(events, gaps, WINDOWS)
    assert result.unexplained_events == [(LATE, T0 + 0.15)]


def test_unknown_kind_is_an_error():
    with pytest.raises(ValueError, match="stall"):
        attribute([("stall", T0)], [], WINDOWS)


def test_parse_miss_events():
    text = "late:12345.678901 overrun:12345.698902  late:12345.678901 bad late:x :1.0"
    assert parse_miss_events(text) == {(LATE, 12345.678901), (OVERRUN, 12345.698902)}
    assert parse_miss_events("") == set() and parse_miss_events(None) == set()


def test_reported_in_window_leaves_out_the_start_up_and_a_driver_without_the_key():
    startup = {(LATE, 1.0), (OVERRUN, 1.0)}
    first = startup | {(LATE, 5.0)}
    second = {(OVERRUN, 1.0), (LATE, 5.0), (LATE, 6.0)}  # the oldest pushed out of its 256
    assert reported_in_window(startup, [first, second]) == {(LATE, 5.0), (LATE, 6.0)}
    assert reported_in_window(None, [first]) == first
    assert reported_in_window(startup, [startup]) == set()
    assert reported_in_window(startup, [first, None]) is None
    assert reported_in_window(startup, []) is None


def test_gap_recorder_keeps_only_long_intervals():
    rec = GapRecorder(period_s=0.001, min_gap_s=0.002)
    times = [0.0, 0.001, 0.002, 0.0049, 0.010, 0.011, 0.0111, 0.050, 0.051]
    for t in times:
        rec.sample(t)
    # 2.9 ms apart is not a gap (<= 1 + 2 ms); 5.1 ms and 38.9 ms are.
    assert rec.gaps == [(0.0049, 0.010), (0.0111, 0.050)]
    assert rec.samples == len(times) and rec.dropped == 0
    assert rec.longest == (0.0111, 0.050)
    summary = rec.summary()
    assert summary["duration_s"] == pytest.approx(0.051)
    assert summary["longest_gap_s"] == pytest.approx(0.0389)
    assert summary["gap_count"] == 2 and summary["gaps"] == [[0.0049, 0.010], [0.0111, 0.050]]


def test_gap_recorder_memory_is_bounded():
    rec = GapRecorder(period_s=0.001, min_gap_s=0.002, max_gaps=3)
    for k in range(10):
        rec.sample(k * 0.01)  # every interval is a 10 ms gap
    assert len(rec.gaps) == 3 and rec.dropped == 6 and rec.summary()["gap_count"] == 9


def test_run_samples_until_stopped():
    clock = iter([0.0, 0.001, 0.002, 0.020, 0.021])
    slept = []
    rec = GapRecorder(period_s=0.001, min_gap_s=0.002)
    run(rec, stop=lambda: rec.samples >= 5, clock=lambda: next(clock), sleep=slept.append)
    assert rec.samples == 5 and slept == [0.001] * 4 and rec.gaps == [(0.002, 0.020)]


def test_gaps_in_window():
    gaps = [(1.0, 1.01), (2.0, 2.001), (3.0, 3.05), (5.0, 5.1)]
    assert gaps_in(gaps, 1.005, 4.0) == [(1.0, 1.01), (3.0, 3.05)]


def test_the_real_process(tmp_path):
    out = tmp_path / "stalls.json"
    env = dict(os.environ)
    package_root = str(Path(__file__).resolve().parents[1])  # this tree's module
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [package_root, env.get("PYTHONPATH")]))
    proc = subprocess.Popen(
        [sys.executable, "-m", "hybrid_mt_bringup.stall_monitor", "--output", str(out)],
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        started = proc.stderr.readline()  # its handlers are in place once it says so
        assert "stall_monitor: sampling every 1 ms" in started
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=2) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
    data = json.loads(out.read_text())
    assert data["samples"] > 100 and data["duration_s"] > 0.3
    assert data["priority"].startswith(("SCHED_FIFO", "nice"))
    assert data["gap_count"] == len(data["gaps"]) + data["gaps_dropped"]
    assert all(end - start > 0.003 for start, end in data["gaps"])
