"""tune_offline's progress on stderr: per generation the best cost and the mean over the finite
costs and how many members diverged; a bar per level rewritten in place on a terminal, otherwise
one line per generation."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence


@dataclass(frozen=True)
class GenerationStats:
    """What a progress line says of one generation. A diverged member (or one out of a check)
    has no finite cost, so the statistics are over the finite costs only: ``best_cost`` is
    their lowest and ``mean_cost`` their mean, both NaN when every member diverged (and then
    never printed)."""

    members: int
    diverged: int
    best_cost: float
    mean_cost: float
    best_cost_so_far: float = math.inf

    @property
    def all_diverged(self) -> bool:
        return self.diverged >= self.members

    @classmethod
    def from_costs(
        cls, costs: Sequence[float], best_cost_so_far: float = math.inf
    ) -> GenerationStats:
        finite = [float(c) for c in costs if math.isfinite(c)]
        return cls(
            members=len(costs),
            diverged=len(costs) - len(finite),
            best_cost=min(finite) if finite else math.nan,
            mean_cost=sum(finite) / len(finite) if finite else math.nan,
            best_cost_so_far=best_cost_so_far,
        )

    @classmethod
    def from_record(cls, record, members: int) -> GenerationStats:
        """From an engine.GenerationRecord (its mean is already over the finite costs)."""
        finite = record.n_finite > 0
        return cls(
            members=members,
            diverged=members - record.n_finite,
            best_cost=record.best_cost if finite else math.nan,
            mean_cost=record.mean_cost if finite else math.nan,
            best_cost_so_far=record.best_cost_so_far,
        )


def progress_text(stats: GenerationStats) -> str:
    """The statistics part of a progress line; no NaN or inf ever reaches it."""
    if stats.all_diverged:
        text = f"all diverged ({stats.diverged} of {stats.members})"
    else:
        mean = "mean of finite" if stats.diverged else "mean"
        text = (
            f"best cost {stats.best_cost:.6g}  {mean} {stats.mean_cost:.6g}  "
            f"{stats.diverged} of {stats.members} diverged"
        )
    if math.isfinite(stats.best_cost_so_far):
        return f"{text}  best so far {stats.best_cost_so_far:.6g}"
    return f"{text}  no finite cost so far"


def progress_line(level: str, generation: int, generations: int, stats: GenerationStats) -> str:
    """One plain log line per generation (``generation`` counts from 1)."""
    return f"  {level:>4}  generation {generation:3d}/{generations}  {progress_text(stats)}"


BAR_WIDTH = 20  # characters of the terminal bar


def progress_bar(level: str, generation: int, generations: int, stats: GenerationStats) -> str:
    """The terminal form: a bar rewritten in place (carriage return, then erase to line end)."""
    filled = BAR_WIDTH * generation // max(generations, 1)
    bar = "#" * filled + "." * (BAR_WIDTH - filled)
    return f"\r  {level:>4} [{bar}] {generation:3d}/{generations}  {progress_text(stats)}\x1b[K"


class Progress:
    """The tuning callback that reports each generation to ``stream``: on a terminal one bar
    per level rewritten in place, otherwise (a log, a pipe) one plain line per generation."""

    def __init__(self, stream, generations: int, members: int, tty: bool | None = None):
        self.stream, self.generations, self.members = stream, generations, members
        self.tty = stream.isatty() if tty is None else tty
        self.open = False  # a bar without its newline yet
        from hybrid_mt_control.gains import LEVEL_NAMES

        self.level_names = LEVEL_NAMES

    def __call__(self, level: int, generation: int, record) -> None:
        stats = GenerationStats.from_record(record, self.members)
        name, done = self.level_names[level], generation + 1
        if self.tty:
            self.stream.write(progress_bar(name, done, self.generations, stats))
            self.open = done < self.generations
            if not self.open:
                self.stream.write("\n")
        else:
            self.stream.write(progress_line(name, done, self.generations, stats) + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End a bar left open (a level that stopped early) before other output."""
        if self.open:
            self.stream.write("\n")
            self.stream.flush()
            self.open = False
