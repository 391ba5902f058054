"""Seed campaigns: independent loop-wise tunings of one path or family, one per seed, their best
and their spread over the seeds, ROS-free."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Optional

import numpy as np

from hybrid_mt_control.control_law import LEVEL_NAMES
from hybrid_mt_ga.genome import GASettings
from hybrid_mt_ga.tuning import (
    DEFAULT_LAW,
    Paths,
    TuningOutcome,
    check_law,
    family_name,
    tune_loopwise,
)

__all__ = ["SPREAD_FIGURES", "SeedCampaign", "tune_seeds"]


#: The figures a seed campaign spreads, per level.
SPREAD_FIGURES = (
    "iae_position_mm",
    "er_max_position_mm",
    "iae_orientation_rad",
    "er_max_orientation_rad",
    "iae_orientation_ab_rad",
    "er_max_orientation_ab_rad",
)


@dataclass
class SeedCampaign:
    """Independent tunings of one trajectory, one per seed (in the order given)."""

    trajectory: str
    outcomes: list[TuningOutcome]

    @property
    def seeds(self) -> list[int | None]:
        return [o.seed for o in self.outcomes]

    @property
    def best(self) -> TuningOutcome:
        """The tuning whose last level has the lowest cost (the first of equals)."""
        return min(self.outcomes, key=lambda o: o.levels[-1].best_cost)

    def spread(self) -> list[dict]:
        """Per level reached by every seed: each figure's value for the best seed and its
        median, min and max over the seeds."""
        depth = min(len(o.levels) for o in self.outcomes)
        best = self.best
        rows = []
        for i in range(depth):
            row: dict = {"level": LEVEL_NAMES[self.outcomes[0].levels[i].level]}
            for name in SPREAD_FIGURES:
                values = np.array([getattr(o.levels[i], name) for o in self.outcomes])
                row[name] = {
                    "best": float(getattr(best.levels[i], name)),
                    "median": float(np.median(values)),
                    "min": float(values.min()),
                    "max": float(values.max()),
                }
            row["incumbent_kept"] = sum(o.levels[i].incumbent_kept for o in self.outcomes)
            row["diverged_generations"] = [o.levels[i].diverged_generations for o in self.outcomes]
            rows.append(row)
        return rows


def tune_seeds(
    trajectory: Paths,
    seeds: list[int],
    settings: GASettings = GASettings(),
    on_seed: Optional[Callable[[int, TuningOutcome], None]] = None,
    law: str = DEFAULT_LAW,
    **loopwise,
) -> SeedCampaign:
    """``tune_loopwise`` once per seed (each with ``settings`` but that seed, and ``law``);
    ``on_seed(seed, outcome)`` after each. Cancelling one tuning (its callback) ends the campaign
    there."""
    check_law(law)
    if not seeds:
        raise ValueError("a seed campaign needs at least one seed")
    outcomes = []
    for seed in seeds:
        outcome = tune_loopwise(
            trajectory, settings=replace(settings, seed=seed), law=law, **loopwise
        )
        outcomes.append(outcome)
        if on_seed is not None:
            on_seed(seed, outcome)
        if outcome.cancelled:
            break
    return SeedCampaign(family_name(trajectory), outcomes)
