"""Loop-wise offline tuning of the CCPM gains by the GA (Chin & Chen 2007, Sec. 3.2), ROS-free.

US first (Kc of the trajectory's active axes, Ke = Kv = 0), then CCS (Ke, with the US Kc
fixed), then CCPM (Kv, with Kc and Ke fixed). Each level is one GA run (``engine.run_ga``) whose
cost function simulates the whole population at once (``closed_loop.simulate``).

The cost is the paper's IAE: position IAE (mm) on trajectory one, orientation IAE (rad) on
trajectory two, and on trajectory three, which moves both, IAE_position + w IAE_orientation with
w = ``orientation_weight_mm_per_rad`` (default: the platform radius, 120 mm/rad, i.e. the
orientation error measured as the arc it sweeps at the platform joints). Only the gains of the
axes a trajectory moves are tuned (one: x, y, z; two: alpha, beta, as in the paper; three: x, y,
z, alpha, beta); the others stay zero, as in Tables 3, 5 and 7.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Callable, Optional

import numpy as np

from hybrid_mt_control.control_law import (
    GAIN_AXES,
    LEVEL_CCPM,
    LEVEL_CCS,
    LEVEL_NAMES,
    LEVEL_US,
    Gains,
)
from hybrid_mt_control.trajectories import Trajectory
from hybrid_mt_ga.closed_loop import MachineModel, SimulationResult, simulate
from hybrid_mt_ga.engine import GAResult, GenerationRecord, run_ga
from hybrid_mt_ga.genome import GASettings, GenomeLayout, VariableSpec

__all__ = [
    "DEFAULT_RANGES",
    "GainRanges",
    "LevelOutcome",
    "TuningOutcome",
    "tune_level",
    "tune_loopwise",
    "tuning_cost",
]

LEVEL_GAIN = {LEVEL_US: "kc", LEVEL_CCS: "ke", LEVEL_CCPM: "kv"}
BITS_PER_GAIN = 20
#: A tuned gain within this fraction of its search span from a bound "ended on the bound".
ON_BOUND_FRACTION = 0.01


@dataclass(frozen=True)
class GainRanges:
    """Search range [lower, upper] per gain family, per axis (x, y, z, alpha, beta, gamma)."""

    kc: tuple[tuple[float, ...], tuple[float, ...]]
    ke: tuple[tuple[float, ...], tuple[float, ...]]
    kv: tuple[tuple[float, ...], tuple[float, ...]]

    def bounds(self, family: str) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = getattr(self, family)
        return np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)


#: Default search ranges (x, y, z, alpha, beta, gamma), chosen from sweeps of this model so that
#: tuned gains are interior (docs/tuning.md): the x-y loops tolerate Kc far beyond the z and
#: orientation loops (whose legs see the 50 ms card hold); Ke beyond about 300 destabilises every
#: loop. The paper's ranges (Kc, Ke 0..5, Kv 0..2000) are in its own, unstated command units.
DEFAULT_RANGES = GainRanges(
    kc=((0.0,) * 6, (20.0, 20.0, 5.0, 5.0, 5.0, 5.0)),
    ke=((0.0,) * 6, (300.0,) * 6),
    kv=((0.0,) * 6, (1000.0,) * 6),
)


def tuning_cost(
    result: SimulationResult, trajectory: Trajectory, orientation_weight_mm_per_rad: float
) -> np.ndarray:
    """The GA's cost [P] for a simulated population (see module docstring)."""
    moves_position = any(a in trajectory.active_axes for a in ("x", "y", "z"))
    moves_orientation = any(a in trajectory.active_axes for a in ("alpha", "beta", "gamma"))
    cost = np.zeros_like(result.iae_position)
    if moves_position:
        cost = cost + result.iae_position
    if moves_orientation:
        cost = cost + orientation_weight_mm_per_rad * result.iae_orientation
    return cost


@dataclass
class LevelOutcome:
    """One tuned level: gains after it, indices of the best gain set, GA bookkeeping."""

    level: int
    gains: Gains
    iae_position_mm: float
    iae_orientation_rad: float
    er_max_position_mm: float
    er_max_orientation_rad: float
    best_cost: float
    evaluations: int
    wall_time_s: float
    gains_on_bound: list[str]
    stop_reason: str
    history: list[GenerationRecord] = field(repr=False, default_factory=list)

    def summary(self) -> dict:
        return {
            "level": LEVEL_NAMES[self.level],
            "gains": self.gains.as_dict(),
            "iae_position_mm": self.iae_position_mm,
            "iae_orientation_rad": self.iae_orientation_rad,
            "er_max_position_mm": self.er_max_position_mm,
            "er_max_orientation_rad": self.er_max_orientation_rad,
            "best_cost": self.best_cost,
            "evaluations": self.evaluations,
            "wall_time_s": self.wall_time_s,
            "gains_on_bound": self.gains_on_bound,
            "stop_reason": self.stop_reason,
            "history_best_cost": [r.best_cost for r in self.history],
            "history_mean_cost": [r.mean_cost for r in self.history],
        }


@dataclass
class TuningOutcome:
    trajectory: str
    seed: int | None  # None: a fresh, unrecorded random stream
    levels: list[LevelOutcome]

    @property
    def gains(self) -> Gains:
        return self.levels[-1].gains

    @property
    def evaluations(self) -> int:
        return sum(level.evaluations for level in self.levels)

    @property
    def wall_time_s(self) -> float:
        return sum(level.wall_time_s for level in self.levels)

    @property
    def cancelled(self) -> bool:
        return any(level.stop_reason == "cancelled" for level in self.levels)


def tuned_axes(trajectory: Trajectory) -> list[int]:
    """Indices into GAIN_AXES of the axes whose gains are tuned on ``trajectory``."""
    return [i for i, axis in enumerate(GAIN_AXES) if axis in trajectory.active_axes]


def tune_level(
    trajectory: Trajectory,
    level: int,
    fixed: Gains,
    ranges: GainRanges = DEFAULT_RANGES,
    settings: GASettings = GASettings(),
    machine: MachineModel | None = None,
    bits_per_gain: int = BITS_PER_GAIN,
    orientation_weight_mm_per_rad: float | None = None,
    callback: Optional[Callable[[int, GenerationRecord], Optional[bool]]] = None,
) -> LevelOutcome:
    """Tune the gain family of ``level`` (Kc for US, Ke for CCS, Kv for CCPM) with the others
    held at ``fixed`` (a single gain set); returns the best gains found (the best ever seen)."""
    machine = machine or MachineModel()
    weight = (
        machine.geometry.platform_radius_mm
        if orientation_weight_mm_per_rad is None
        else float(orientation_weight_mm_per_rad)
    )
    family = LEVEL_GAIN[level]
    axes = tuned_axes(trajectory)
    lo, hi = ranges.bounds(family)
    layout = GenomeLayout(
        [VariableSpec(f"{family}_{GAIN_AXES[i]}", bits_per_gain, lo[i], hi[i]) for i in axes]
    )
    base = fixed.at_level(level)

    def population_gains(values: np.ndarray) -> Gains:
        arrays = {
            name: np.repeat(getattr(base, name)[None], values.shape[0], axis=0)
            for name in ("kc", "ke", "kv")
        }
        arrays[family][:, axes] = values
        return Gains(**arrays)

    def cost(values: np.ndarray) -> np.ndarray:
        result = simulate(trajectory, population_gains(values), machine)
        return tuning_cost(result, trajectory, weight)

    started = time.perf_counter()
    ga: GAResult = run_ga(cost, layout, settings, callback=callback)
    best = population_gains(ga.best_values[None]).member(0)
    final = simulate(trajectory, best, machine)
    wall = time.perf_counter() - started
    # The GA cannot tell a bound from a point a hair inside it: within 1 % of the span counts.
    on_bound = [
        name
        for name, value, spec in zip(layout.names, ga.best_values, layout.variables)
        if min(value - spec.lower, spec.upper - value)
        <= ON_BOUND_FRACTION * (spec.upper - spec.lower)
    ]
    return LevelOutcome(
        level=level,
        gains=best,
        iae_position_mm=float(final.iae_position[0]),
        iae_orientation_rad=float(final.iae_orientation[0]),
        er_max_position_mm=float(final.er_max_position[0]),
        er_max_orientation_rad=float(final.er_max_orientation[0]),
        best_cost=float(ga.best_cost),
        evaluations=int(ga.evaluations) + 1,
        wall_time_s=wall,
        gains_on_bound=on_bound,
        stop_reason=ga.stop_reason.value,
        history=list(ga.history),
    )


def tune_loopwise(
    trajectory: Trajectory,
    up_to_level: int = LEVEL_CCPM,
    ranges: GainRanges = DEFAULT_RANGES,
    settings: GASettings = GASettings(),
    machine: MachineModel | None = None,
    bits_per_gain: int = BITS_PER_GAIN,
    start_level: int = LEVEL_US,
    fixed: Gains | None = None,
    orientation_weight_mm_per_rad: float | None = None,
    callback: Optional[Callable[[int, int, GenerationRecord], Optional[bool]]] = None,
) -> TuningOutcome:
    """US, then CCS with Kc fixed, then CCPM with Kc and Ke fixed (Sec. 3.2).

    ``start_level`` above US needs ``fixed`` with the gains of the levels below. Each level's GA
    uses ``settings`` with its seed offset by the level (seed, seed + 1, seed + 2) so the three
    runs draw independent streams and the whole tuning is reproducible from one seed.
    ``callback(level, generation, record)`` returning False cancels: the level in progress
    returns its best so far and no further level runs.
    """
    machine = machine or MachineModel()
    gains = fixed if fixed is not None else Gains.zeros()
    if start_level != LEVEL_US and fixed is None:
        raise ValueError("start_level above US needs the fixed gains of the lower levels")
    levels: list[LevelOutcome] = []
    for level in range(start_level, up_to_level + 1):
        level_settings = replace(
            settings, seed=None if settings.seed is None else settings.seed + level
        )
        level_callback = None if callback is None else (lambda g, r, _l=level: callback(_l, g, r))
        outcome = tune_level(
            trajectory,
            level,
            gains,
            ranges,
            level_settings,
            machine,
            bits_per_gain,
            orientation_weight_mm_per_rad,
            level_callback,
        )
        levels.append(outcome)
        gains = outcome.gains
        if outcome.stop_reason == "cancelled":
            break
    return TuningOutcome(trajectory.name, settings.seed, levels)
