"""The period stage timer (hybrid_mt_control.period_timing): each stage gets the time since the
mark before, a period not ended is not kept, and the ring keeps the latest periods."""

import time

import numpy as np
import pytest

from hybrid_mt_control.period_timing import StageTimer


def test_each_stage_gets_the_time_since_the_mark_before_and_the_period_their_sum():
    timer = StageTimer(("decode", "law"))
    assert timer.summary() == {}
    timer.begin()
    time.sleep(0.002)
    timer.mark("decode")
    time.sleep(0.004)
    timer.mark("law")
    timer.end()
    (row,) = timer.kept_ms()
    assert row[0] >= 2.0 and row[1] >= 4.0
    assert row[2] == pytest.approx(row[0] + row[1])
    summary = timer.summary()
    assert summary["timed_periods"] == "1"
    assert float(summary["period_ms_median"]) == pytest.approx(row[2], abs=1e-4)


def test_a_period_not_ended_is_not_kept_and_the_ring_keeps_the_latest():
    timer = StageTimer(("law",), periods=3)
    timer.begin()
    timer.mark("law")  # a hold: never ended
    for _ in range(5):
        timer.begin()
        timer.mark("law")
        timer.end()
    assert timer.count == 5 and timer.kept_ms().shape == (3, 2)
    assert np.all(timer.kept_ms() >= 0.0)


def test_stage_names_must_be_distinct():
    with pytest.raises(ValueError, match="distinct"):
        StageTimer(("law", "law"))


def test_a_realtime_generator_is_due_samples_by_the_clock_not_by_its_ticks():
    from hybrid_mt_control.period_timing import samples_due

    assert samples_due(0.0, 0.02, 10, 501) == 10  # the first tick: the lookahead
    assert samples_due(0.0199, 0.02, 10, 501) == 11  # a tick a little early is on time
    assert samples_due(0.0205, 0.02, 10, 501) == 11
    # Held up 0.1 s (five ticks skipped by the timer): the next tick catches up.
    assert samples_due(0.12, 0.02, 10, 501) == 16
    assert samples_due(100.0, 0.02, 10, 501) == 500  # never past the last sample
    assert samples_due(-1.0, 0.02, 10, 501) == 10
