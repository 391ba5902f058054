"""Where a control period's time goes, ROS-free: the wall time of each named stage of the last
periods, kept in a preallocated ring (no allocation per period), and their median and p99 for
/diagnostics and the bench (docs/graph.md, the realtime budget)."""

from __future__ import annotations

import time

import numpy as np

#: Periods kept: 120 s of a 20 ms loop (the bench's realtime window).
PERIODS_KEPT = 6000


class StageTimer:
    """``begin()`` at a period's start, ``mark(stage)`` as each stage ends (its time is the
    time since the mark before), ``end()`` to keep the period. A period not ended (a rejected
    reading, a hold) is not kept. ``total`` is the sum of the stages."""

    def __init__(self, stages: tuple[str, ...], periods: int = PERIODS_KEPT) -> None:
        if not stages or len(set(stages)) != len(stages):
            raise ValueError(f"stages must be distinct names, got {stages}")
        self.stages = stages
        self._column = {name: k for k, name in enumerate(stages)}
        self._ns = np.zeros((periods, len(stages)), dtype=np.int64)
        self._row = np.zeros(len(stages), dtype=np.int64)
        self._last = 0
        self.count = 0  # periods ended since the start

    def begin(self) -> None:
        self._row[:] = 0
        self._last = time.perf_counter_ns()

    def mark(self, stage: str) -> None:
        now = time.perf_counter_ns()
        self._row[self._column[stage]] += now - self._last
        self._last = now

    def end(self) -> None:
        self._ns[self.count % self._ns.shape[0]] = self._row
        self.count += 1

    def kept_ms(self) -> np.ndarray:
        """[periods kept, stages + 1] in ms; the last column is the period's total."""
        rows = self._ns[: min(self.count, self._ns.shape[0])] * 1e-6
        return np.column_stack([rows, rows.sum(axis=1)])

    def summary(self) -> dict[str, str]:
        """``<stage>_ms_median`` and ``_ms_p99`` for each stage and ``period``, over the
        periods kept (empty before the first); values formatted for /diagnostics."""
        if self.count == 0:
            return {}
        kept = self.kept_ms()
        median = np.median(kept, axis=0)
        p99 = np.percentile(kept, 99, axis=0)
        out = {"timed_periods": str(kept.shape[0])}
        for k, name in enumerate((*self.stages, "period")):
            out[f"{name}_ms_median"] = f"{median[k]:.4f}"
            out[f"{name}_ms_p99"] = f"{p99[k]:.4f}"
        return out


def samples_due(elapsed_s: float, period_s: float, lookahead: int, n_samples: int) -> int:
    """The last reference sample a realtime generator should have published ``elapsed_s``
    after its first: ``lookahead`` ahead, plus one per period of the clock, not per timer tick
    (an rcl timer held up skips the ticks it missed, and counting ticks would lose that lead
    for good: a start-up under load held the controller on a missing reference)."""
    periods = int(max(elapsed_s, 0.0) / period_s + 0.5)  # a tick a little early or late is on time
    return min(lookahead + periods, n_samples - 1)
