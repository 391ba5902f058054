"""The recorder's step-stream policy: one message per step, re-sends counted, nothing lost."""

import pytest

from hybrid_mt_bringup.recording_policy import KEEP, RESENT, StepStreamFilter


def stamp(n):
    return divmod(n * 20_000_000, 1_000_000_000)


def test_a_lockstep_reference_with_lookahead_and_resends_keeps_one_sample_per_step():
    # The generator publishes 10 samples ahead; a repeated /clock n makes it re-send sample n.
    f = StepStreamFilter()
    published = list(range(11)) + [0] + [11, 12] + [2, 2] + list(range(13, 30)) + [29]
    kept = [n for n in published if f.admit("/r", stamp(n), b"sample %d" % n) == KEEP]
    assert kept == list(range(30))
    counts = f.counts("/r")
    assert (counts.recorded, counts.resent, counts.not_increasing) == (30, 4, 0)


def test_an_old_stamp_with_new_content_is_recorded_and_counted():
    f = StepStreamFilter()
    assert f.admit("/s", stamp(5), b"running") == KEEP
    assert f.admit("/s", stamp(5), b"hold") == KEEP  # a HOLD state at the last period's stamp
    assert f.admit("/s", stamp(4), b"late") == KEEP
    assert f.admit("/s", stamp(5), b"running") == RESENT  # either content kept at 5 matches
    assert f.admit("/s", stamp(5), b"hold") == RESENT
    assert f.admit("/s", stamp(6), b"running") == KEEP
    counts = f.counts("/s")
    assert (counts.recorded, counts.resent, counts.not_increasing) == (4, 2, 2)


def test_topics_are_independent_and_the_memory_is_bounded():
    f = StepStreamFilter(stamps_kept=3)
    for n in range(5):
        assert f.admit("/a", stamp(n), b"x") == KEEP
    assert f.admit("/b", stamp(0), b"x") == KEEP  # another topic: its own stamps
    assert f.admit("/a", stamp(4), b"x") == RESENT
    # Stamp 1 is no longer remembered: a copy of it is recorded (not silently dropped).
    assert f.admit("/a", stamp(1), b"x") == KEEP
    assert f.counts("/a").not_increasing == 1
    assert f.counts("/nothing").recorded == 0
    with pytest.raises(ValueError, match="stamps_kept is 0"):
        StepStreamFilter(stamps_kept=0)
