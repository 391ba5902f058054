"""A bench figure (name, value, unit, target, met) as bench.json records it, and the timing every
bench takes."""

from __future__ import annotations

import time
from typing import Callable

Figure = dict


def figure(
    name: str,
    value: float | None,
    unit: str,
    target: str | None = None,
    met: bool | None = None,
    **extra,
) -> Figure:
    return {
        "name": name,
        "value": None if value is None else float(value),
        "unit": unit,
        "target": target,
        "met": met,
        **extra,
    }


def best_time(fn: Callable[[], object], repeats: int) -> float:
    """Smallest wall time of ``repeats`` calls (s): the least disturbed measurement."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best
