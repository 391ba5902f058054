"""Host stall monitor, and the attribution of the card driver's missed instants to host stalls.

Run as its own process while something else is measured (the realtime section of ``make bench``
does)::

    python -m hybrid_mt_bringup.stall_monitor --output FILE [--period-ms 1] [--min-gap-ms 2]

It raises its own priority (SCHED_FIFO 50, else nice -20, else it stays as it is), then reads
``time.monotonic()`` (CLOCK_MONOTONIC, one clock for every process on the host, so its times
compare with the driver's) every ``--period-ms`` in a sleep loop, until SIGTERM or SIGINT. Each
pair of consecutive samples further apart than the period plus ``--min-gap-ms`` is a gap: a
time in which even this high-priority, nearly idle process did not run, i.e. a stall of the
whole host (the hypervisor, the kernel), not of one busy process. On exit it writes JSON: the
priority it got, samples, duration, the longest interval between samples and every gap as
``[start_s, end_s]`` (the two samples around it; at most ``MAX_GAPS`` kept, the rest counted).

:func:`attribute` says which of the driver's late commands and overruns coincide with a gap.
The module imports nothing of ROS.
"""

from __future__ import annotations

import argparse
import bisect
import json
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

#: SCHED_FIFO priority the monitor asks for: it preempts every SCHED_OTHER process (the graph's
#: nodes and the bench's busy loop, whatever their nice value).
FIFO_PRIORITY = 50
#: Gaps kept in memory (and in the JSON); gaps beyond it are only counted.
MAX_GAPS = 100_000
#: Default sampling period and the least excess over it that makes a gap, s.
PERIOD_S = 0.001
MIN_GAP_S = 0.002
#: Slack either side of an event's window when matching gaps, s: the monitor's samples, the
#: driver's timer and its time stamps each wake up to about a millisecond apart. Before the
#: window too: a stall that ends just before an instant's readings go out is the one that made
#: them late (the driver's timer then catches up on its grid, shortening the period).
SLACK_S = 0.002
#: Kinds of the driver's events (``miss_events`` on /diagnostics).
LATE, OVERRUN = "late", "overrun"


# --- the gap recorder (pure) -------------------------------------------------------------------


class GapRecorder:
    """Feed it sample times (s, increasing); it keeps the intervals longer than
    ``period_s + min_gap_s`` as gaps ``(start_s, end_s)``, the longest interval of all, and counts
    samples. Memory is bounded: gaps past ``max_gaps`` are counted in ``dropped``, not kept."""

    def __init__(
        self, period_s: float = PERIOD_S, min_gap_s: float = MIN_GAP_S, max_gaps: int = MAX_GAPS
    ) -> None:
        self.period_s = period_s
        self.min_gap_s = min_gap_s
        self.max_gaps = max_gaps
        self.threshold_s = period_s + min_gap_s
        self.samples = 0
        self.first_s: float | None = None
        self.last_s: float | None = None
        self.gaps: list[tuple[float, float]] = []
        self.dropped = 0
        self.longest: tuple[float, float] | None = None

    def sample(self, now_s: float) -> None:
        last = self.last_s
        self.samples += 1
        self.last_s = now_s
        if last is None:
            self.first_s = now_s
            return
        interval = now_s - last
        if self.longest is None or interval > self.longest[1] - self.longest[0]:
            self.longest = (last, now_s)
        if interval > self.threshold_s:
            if len(self.gaps) < self.max_gaps:
                self.gaps.append((last, now_s))
            else:
                self.dropped += 1

    @property
    def duration_s(self) -> float:
        if self.first_s is None or self.last_s is None:
            return 0.0
        return self.last_s - self.first_s

    def summary(self) -> dict:
        longest = self.longest
        return {
            "period_s": self.period_s,
            "min_gap_s": self.min_gap_s,
            "samples": self.samples,
            "started_at_s": self.first_s,
            "ended_at_s": self.last_s,
            "duration_s": self.duration_s,
            "longest_gap_s": 0.0 if longest is None else longest[1] - longest[0],
            "longest_gap": None if longest is None else list(longest),
            "gap_count": len(self.gaps) + self.dropped,
            "gaps_dropped": self.dropped,
            "max_gaps": self.max_gaps,
            "gaps": [list(g) for g in self.gaps],
        }


# --- attribution (pure) ------------------------------------------------------------------------


def event_windows(control_period_s: float, command_wait_s: float) -> dict[str, float]:
    """How long after an instant's readings go out each kind of miss can be caused, s: a late
    command missed the ``command_wait_s`` compute window; an overrun was not in by the next
    instant, one ``control_period_s`` later (MachineConfig's fields of the same names)."""
    return {LATE: command_wait_s, OVERRUN: control_period_s}


@dataclass
class Attribution:
    """Per kind, how many events a gap explains and how many it does not; the unexplained
    events themselves, ``(kind, opened_at_s)`` in time order."""

    explained: dict[str, int] = field(default_factory=dict)
    unexplained: dict[str, int] = field(default_factory=dict)
    unexplained_events: list[tuple[str, float]] = field(default_factory=list)


def attribute(
    events: Iterable[tuple[str, float]],
    gaps: Iterable[Sequence[float]],
    window_s: Mapping[str, float],
    slack_s: float = SLACK_S,
    min_gap_s: float = MIN_GAP_S,
) -> Attribution:
    """Match the driver's missed instants with host stalls.

    ``events``: ``(kind, opened_at_s)``, the monotonic time the instant's readings went out.
    ``gaps``: ``(start_s, end_s)`` from :class:`GapRecorder` (the same clock); only gaps at
    least ``min_gap_s`` long count. ``window_s``: kind -> window length (:func:`event_windows`);
    every event's kind must be in it. An event is *explained* when a counted gap overlaps its
    window ``[opened_at_s - slack_s, opened_at_s + window_s[kind] + slack_s]`` (touching counts).
    """
    kept = sorted((float(g[0]), float(g[1])) for g in gaps if g[1] - g[0] >= min_gap_s)
    starts = [g[0] for g in kept]
    reach = []  # reach[i]: the latest end among the gaps up to i (sorted by start)
    latest = float("-inf")
    for _, end in kept:
        latest = max(latest, end)
        reach.append(latest)
    result = Attribution(
        explained={kind: 0 for kind in window_s}, unexplained={kind: 0 for kind in window_s}
    )
    for kind, opened_at in sorted(events, key=lambda e: (e[1], e[0])):
        if kind not in window_s:
            raise ValueError(f"event kind {kind!r} has no window (known: {sorted(window_s)})")
        low, high = opened_at - slack_s, opened_at + window_s[kind] + slack_s
        n = bisect.bisect_right(starts, high)  # gaps that start by the window's end
        if n and reach[n - 1] >= low:
            result.explained[kind] += 1
        else:
            result.unexplained[kind] += 1
            result.unexplained_events.append((kind, opened_at))
    return result


def parse_miss_events(text: str | None) -> set[tuple[str, float]]:
    """The driver's ``miss_events`` value (``kind:opened_at_s`` items separated by spaces) as a
    set of ``(kind, opened_at_s)``; None or an empty string gives an empty set, malformed items
    are skipped."""
    events: set[tuple[str, float]] = set()
    for item in (text or "").split():
        kind, sep, at = item.partition(":")
        if not sep or not kind:
            continue
        try:
            events.add((kind, float(at)))
        except ValueError:
            continue
    return events


def reported_in_window(
    before: set[tuple[str, float]] | None, during: Sequence[set[tuple[str, float]] | None]
) -> set[tuple[str, float]] | None:
    """The events the driver reported in a window: the union of its reports in it (``during``,
    each the set of :func:`parse_miss_events`) less those its last report before the window
    already carried (``before``; the start-up's). None when a report in the window has no
    ``miss_events`` (a driver without the key), or there is none."""
    union: set[tuple[str, float]] = set()
    for events in during:
        if events is None:
            return None
        union |= events
    return union - (before or set()) if during else None


def gaps_in(
    gaps: Iterable[Sequence[float]], start_s: float, end_s: float, min_gap_s: float = MIN_GAP_S
) -> list[tuple[float, float]]:
    """The gaps at least ``min_gap_s`` long that overlap ``[start_s, end_s]``."""
    return [
        (float(g[0]), float(g[1]))
        for g in gaps
        if g[1] - g[0] >= min_gap_s and g[0] <= end_s and g[1] >= start_s
    ]


# --- the process -------------------------------------------------------------------------------


def raise_priority() -> str:
    """SCHED_FIFO at ``FIFO_PRIORITY``, else nice -20, else as it is; says which it got."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))
        return f"SCHED_FIFO {FIFO_PRIORITY}"
    except (AttributeError, OSError):
        pass
    try:
        os.setpriority(os.PRIO_PROCESS, 0, -20)
    except (AttributeError, OSError):
        pass
    try:
        return f"nice {os.getpriority(os.PRIO_PROCESS, 0)}"
    except (AttributeError, OSError):
        return "unknown"


def run(
    recorder: GapRecorder,
    stop: Callable[[], bool],
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> None:
    """Sample ``clock`` every ``recorder.period_s`` (sleeping in between) until ``stop()``."""
    period = recorder.period_s
    recorder.sample(clock())
    while not stop():
        sleep(period)
        recorder.sample(clock())


def write_json(path: Path, data: dict) -> None:
    """Write ``data`` to ``path`` at once (a reader never sees half a file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    partial.write_text(json.dumps(data))
    os.replace(partial, path)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m hybrid_mt_bringup.stall_monitor",
        description="Record host stalls: sample CLOCK_MONOTONIC every PERIOD ms at the highest "
        "priority this process can get (SCHED_FIFO 50, else nice -20) until SIGTERM or SIGINT, "
        "then write JSON with every interval longer than PERIOD + MIN_GAP ms between two "
        "samples, as [start_s, end_s] in time.monotonic() seconds of this host.",
    )
    parser.add_argument("--output", type=Path, required=True, help="JSON file written on exit")
    parser.add_argument(
        "--period-ms", type=float, default=PERIOD_S * 1e3, help="sampling period (default 1)"
    )
    parser.add_argument(
        "--min-gap-ms",
        type=float,
        default=MIN_GAP_S * 1e3,
        help="least excess over the period that is a gap (default 2)",
    )
    args = parser.parse_args(argv)
    if not (args.period_ms > 0 and args.min_gap_ms > 0):
        parser.error("--period-ms and --min-gap-ms must be > 0")
    stopping = []
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stopping.append(True))
    priority = raise_priority()
    recorder = GapRecorder(args.period_ms * 1e-3, args.min_gap_ms * 1e-3)
    print(
        f"stall_monitor: sampling every {args.period_ms:g} ms at {priority}",
        file=sys.stderr,
        flush=True,
    )
    try:
        run(recorder, lambda: bool(stopping))
    finally:
        write_json(args.output, {"priority": priority, "pid": os.getpid(), **recorder.summary()})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
