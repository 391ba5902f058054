"""Goals of the TuneGains action (/hmt/tune_gains): defaults and validation, ROS-free.

A rejected ROS 2 action goal carries no reason, so the same function decides validity on both
sides: the ``gain_tuner`` server calls :func:`resolve_goal` in its goal callback (rejecting and
logging the reason), and the ``tune_gains`` client calls it before sending (printing the reason
and exiting 2). docs/tuning-action.md is the contract in prose.

:func:`resolve_goal` takes anything with the fields of ``TuneGains.Goal`` (the message itself,
or a :class:`GoalFields`), applies the "zero or empty means the paper default" rule and returns
a :class:`TuningJob`, whose :meth:`TuningJob.run` is the exact ``tune_loopwise`` call the server
makes. An invalid goal raises :class:`GoalError`; its text is the reason. A goal names one path
(``trajectory``) or a family (``trajectories``: one gains set tuned over them all).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np

from hybrid_mt_control.control_law import (
    GAIN_AXES,
    LEVEL_CCPM,
    LEVEL_CCS,
    LEVEL_NAMES,
    LEVEL_US,
    Gains,
)
from hybrid_mt_control.trajectories import (
    PAPER_TRAJECTORIES,
    Trajectory,
    TrajectoryError,
    UnknownTrajectoryError,
    check_feasibility,
)
from hybrid_mt_control.trajectory_loading import load_trajectory
from hybrid_mt_ga.closed_loop import MachineModel
from hybrid_mt_ga.engine import GenerationRecord
from hybrid_mt_ga.genome import MAX_BITS_PER_VARIABLE, GASettings, GenomeLayout, VariableSpec
from hybrid_mt_ga.tuning import (
    BITS_PER_GAIN,
    DEFAULT_LAW,
    DEFAULT_RANGES,
    LAW_PROFILES,
    GainRanges,
    LevelOutcome,
    TuningOutcome,
    family_name,
    moved_axes,
    path_speed_mm_per_s,
    tune_loopwise,
    tuned_axes,
    tuned_families,
)

__all__ = [
    "DEFAULTS",
    "FAMILIES",
    "GOAL_LEVELS",
    "LEVEL_ALL",
    "MAX_POPULATION",
    "GainArrays",
    "GoalError",
    "GoalFields",
    "TuningJob",
    "goal_label",
    "resolve_goal",
]

#: TuneGains.Goal.LEVEL_ALL (tune US, CCS and CCPM in turn).
LEVEL_ALL = 255
#: Goal control_level -> highest level tuned.
GOAL_LEVELS = {
    LEVEL_US: LEVEL_US,
    LEVEL_CCS: LEVEL_CCS,
    LEVEL_CCPM: LEVEL_CCPM,
    LEVEL_ALL: LEVEL_CCPM,
}
FAMILIES = ("kc", "ke", "kv", "kp")
#: The families fixed_gains gives per level below the first tuned one (Kp belongs with Kc to US).
LEVEL_FIXED = {LEVEL_US: ("kc", "kp"), LEVEL_CCS: ("ke",), LEVEL_CCPM: ("kv",)}
_PAPER = GASettings()
#: What a zero field of the goal means (Tables 2, 4, 6).
DEFAULTS = {
    "population": _PAPER.population,
    "generations": _PAPER.generations,
    "bits_per_gain": BITS_PER_GAIN,
    "crossover_rate": _PAPER.pc,
    "mutation_rate": _PAPER.pm,
}
#: Largest population accepted: the simulator holds the whole population's histories at once,
#: so an unbounded population would let one goal exhaust the server's memory.
MAX_POPULATION = 10_000
_SYMBOL = {"crossover_rate": "Pc", "mutation_rate": "Pm"}
_UINT32_MAX = 2**32 - 1
_UINT64_MAX = 2**64 - 1


class GoalError(ValueError):
    """A TuneGains goal that cannot be run; ``str(error)`` is the reason."""


@dataclass
class GainArrays:
    """Plain stand-in for hybrid_mt_msgs/GainSet (each array x, y, z, alpha, beta, gamma)."""

    kc: Sequence[float] = field(default_factory=lambda: [0.0] * 6)
    ke: Sequence[float] = field(default_factory=lambda: [0.0] * 6)
    kv: Sequence[float] = field(default_factory=lambda: [0.0] * 6)
    kp: Sequence[float] = field(default_factory=lambda: [0.0] * 6)


@dataclass
class GoalFields:
    """Plain stand-in for TuneGains.Goal (same field names, same zero-means-default rule), so a
    client can validate a goal before building the message (whose setters assert on ranges)."""

    trajectory: str = ""
    trajectories: Sequence[str] = ()
    control_level: int = LEVEL_ALL
    population: int = 0
    generations: int = 0
    bits_per_gain: int = 0
    crossover_rate: float = 0.0
    mutation_rate: float = 0.0
    elitism: int = 0
    seed: int = 0
    range_min: GainArrays = field(default_factory=GainArrays)
    range_max: GainArrays = field(default_factory=GainArrays)
    fixed_gains: GainArrays = field(default_factory=GainArrays)
    law: str = ""


@dataclass(frozen=True)
class TuningJob:
    """A validated goal with every default filled in."""

    specs: tuple[str, ...]  # the goal's trajectory, or its trajectories (a family)
    paths: tuple[Trajectory, ...]
    start_level: int
    up_to_level: int
    fixed: Optional[Gains]  # gains of the levels below start_level (None from US)
    settings: GASettings
    bits_per_gain: int
    ranges: GainRanges
    default_range_families: tuple[str, ...]  # families searched over DEFAULT_RANGES
    law: str = DEFAULT_LAW  # tuning.LAW_PROFILES

    @property
    def levels(self) -> list[int]:
        return list(range(self.start_level, self.up_to_level + 1))

    @property
    def name(self) -> str:
        """The tuning's name (tuning.family_name): the path's, or the paths' joined by '+'."""
        return family_name(self.paths)

    @property
    def label(self) -> str:
        """'trajectory <name>' or 'family <name>', for messages."""
        return f"{'trajectory' if len(self.paths) == 1 else 'family'} {self.name}"

    def describe(self) -> str:
        s = self.settings
        levels = "..".join(
            dict.fromkeys((LEVEL_NAMES[self.start_level], LEVEL_NAMES[self.up_to_level]))
        )
        return (
            f"{self.label} ({', '.join(self.specs)}), levels {levels}, "
            f"population {s.population}, {s.generations} generations, {self.bits_per_gain} bits, "
            f"Pc {s.pc:g}, Pm {s.pm:g}, elitism {s.elitism}, seed {s.seed}, law {self.law}"
        )

    def run(
        self,
        machine: MachineModel | None = None,
        orientation_weight_mm_per_rad: float | None = None,
        callback: Optional[Callable[[int, int, GenerationRecord], Optional[bool]]] = None,
        on_level: Optional[Callable[[LevelOutcome], None]] = None,
    ) -> TuningOutcome:
        """The tune_loopwise call this goal stands for (what gain_tuner runs)."""
        return tune_loopwise(
            self.paths,
            self.up_to_level,
            self.ranges,
            self.settings,
            machine,
            self.bits_per_gain,
            start_level=self.start_level,
            fixed=self.fixed,
            orientation_weight_mm_per_rad=orientation_weight_mm_per_rad,
            callback=callback,
            on_level=on_level,
            law=self.law,
        )


# --------------------------------------------------------------------------------------------


def _uint(goal, name: str, limit: int = _UINT32_MAX) -> int:
    value = getattr(goal, name)
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise GoalError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if not 0 <= value <= limit:
        raise GoalError(f"{name} must be in 0..{limit}, got {value}")
    return value


def _probability(goal, name: str) -> float:
    value = getattr(goal, name)
    try:
        p = float(value)
    except (TypeError, ValueError):
        raise GoalError(f"{name} must be a number, got {value!r}") from None
    if not 0.0 <= p <= 1.0:  # also false for NaN
        raise GoalError(
            f"{name} ({_SYMBOL[name]}) must be a probability in [0, 1] (0 = paper default "
            f"{DEFAULTS[name]:g}), got {p!r}"
        )
    return p if p != 0.0 else DEFAULTS[name]


def _gain_arrays(goal, name: str) -> dict[str, np.ndarray]:
    gain_set = getattr(goal, name)
    arrays = {}
    for family in FAMILIES:
        try:
            arr = np.array(getattr(gain_set, family), dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise GoalError(f"{name}.{family} must be 6 numbers") from None
        if arr.shape != (6,):
            raise GoalError(f"{name}.{family} must have 6 values (x..gamma), got {arr.size}")
        bad = [GAIN_AXES[i] for i in np.flatnonzero(~np.isfinite(arr))]
        if bad:
            raise GoalError(f"{name}.{family} is not finite for {', '.join(bad)}: {arr.tolist()}")
        arrays[family] = arr
    return arrays


def _goal_specs(goal) -> list[tuple[str, str]]:
    """(field, spec) of each path the goal names: its trajectory, or each of its trajectories."""
    one = getattr(goal, "trajectory")
    several = getattr(goal, "trajectories", ())
    if isinstance(several, str) or not all(isinstance(s, str) for s in several):
        raise GoalError(f"trajectories must be a list of strings, got {several!r}")
    several = list(several)
    if isinstance(one, str) and one.strip() and several:
        raise GoalError(
            "give trajectory (one path) or trajectories (a family), not both: got trajectory "
            f"{one!r} and trajectories {several!r}"
        )
    named = [(f"trajectories[{i}]", s) for i, s in enumerate(several)] or [("trajectory", one)]
    for name, spec in named:
        if not isinstance(spec, str) or not spec.strip():
            raise GoalError(
                f"{name} must be one of {', '.join(PAPER_TRAJECTORIES)} or a CSV or "
                f"part-program path (several: trajectories), got {spec!r}"
            )
    for i, spec in enumerate(several):
        if spec in several[:i]:
            raise GoalError(f"trajectories[{i}] {spec!r} is already in the family")
    return named


def _trajectory(spec: str, machine: MachineModel, name: str = "trajectory") -> Trajectory:
    """The path ``spec``, read and checked (``name``: the goal's field, for the reason)."""
    try:
        trajectory = load_trajectory(spec)
    except UnknownTrajectoryError as exc:
        raise GoalError(str(exc) if name == "trajectory" else f"{name}: {exc}") from None
    except (OSError, ValueError, csv.Error) as exc:  # TrajectoryError is a ValueError
        raise GoalError(f"{name} {spec!r} cannot be read: {exc}") from None
    if abs(trajectory.period_s - machine.period_s) > 1e-12:
        raise GoalError(
            f"{name} {spec!r} is sampled every {trajectory.period_s:g} s, the "
            f"control period is {machine.period_s:g} s"
        )
    try:
        check_feasibility(trajectory, machine.geometry, machine.base_travel_mm)
    except TrajectoryError as exc:
        raise GoalError(f"{name} {spec!r} is not reachable: {exc}") from None
    return trajectory


def _paths(named: list[tuple[str, str]], machine: MachineModel) -> tuple[Trajectory, ...]:
    """The goal's paths, each read and checked; a family's each moving (its cost scale)."""
    paths = tuple(_trajectory(spec, machine, name) for name, spec in named)
    if not moved_axes(paths):
        what = " and ".join(f"{name} {spec!r}" for name, spec in named)
        raise GoalError(f"{what} moves no axis: nothing to tune")
    if len(paths) > 1:
        for (name, spec), path in zip(named, paths):
            try:
                path_speed_mm_per_s(path, machine.geometry.platform_radius_mm)
            except ValueError:
                raise GoalError(
                    f"{name} {spec!r} never moves (a family weighs each path's cost by its speed)"
                ) from None
    return paths


def goal_label(goal) -> str:
    """What a goal (valid or not) asks to tune, for a log line: its trajectory or trajectories."""
    several = list(getattr(goal, "trajectories", ()) or ())
    return f"trajectories {several!r}" if several else f"trajectory {goal.trajectory!r}"


def resolve_goal(goal, machine: MachineModel | None = None) -> TuningJob:
    """Validate a TuneGains goal (or :class:`GoalFields`) and fill in the defaults.

    Raises :class:`GoalError` with the reason if the goal cannot be run. Cheap checks come
    first; the trajectories are loaded (a CSV read) and checked for reachability last.
    """
    machine = machine or MachineModel()
    named = _goal_specs(goal)
    level = getattr(goal, "control_level")
    if (
        isinstance(level, bool)
        or not isinstance(level, (int, np.integer))
        or int(level) not in GOAL_LEVELS
    ):
        raise GoalError(
            f"control_level must be 0 (US), 1 (CCS), 2 (CCPM) or 255 (LEVEL_ALL), got {level!r}"
        )
    up_to = GOAL_LEVELS[int(level)]
    law = getattr(goal, "law")
    if not isinstance(law, str) or (law.strip() and law.strip() not in LAW_PROFILES):
        raise GoalError(
            f"law must be {' or '.join(LAW_PROFILES)} (empty = {DEFAULT_LAW}), got {law!r}"
        )
    law = law.strip() or DEFAULT_LAW

    population = _uint(goal, "population") or DEFAULTS["population"]
    if population < 2:
        raise GoalError(
            f"population must be >= 2 (0 = paper default {DEFAULTS['population']}), "
            f"got {population}"
        )
    if population > MAX_POPULATION:
        raise GoalError(f"population must be <= {MAX_POPULATION}, got {population}")
    generations = _uint(goal, "generations") or DEFAULTS["generations"]
    bits = _uint(goal, "bits_per_gain") or DEFAULTS["bits_per_gain"]
    if bits > MAX_BITS_PER_VARIABLE:
        raise GoalError(
            f"bits_per_gain must be in 1..{MAX_BITS_PER_VARIABLE} (0 = paper default "
            f"{DEFAULTS['bits_per_gain']}), got {bits}"
        )
    pc = _probability(goal, "crossover_rate")
    pm = _probability(goal, "mutation_rate")
    elitism = _uint(goal, "elitism")
    if elitism >= population:
        raise GoalError(
            f"elitism must be smaller than the population ({population}), got {elitism}"
        )
    seed = _uint(goal, "seed", _UINT64_MAX)
    try:
        settings = GASettings(
            population=population,
            generations=generations,
            pc=pc,
            pm=pm,
            elitism=elitism,
            seed=seed,
        )
    except ValueError as exc:  # the checks above should make this unreachable
        raise GoalError(str(exc)) from None

    # Search ranges: a family whose range_min and range_max are all zero uses DEFAULT_RANGES.
    lo, hi = _gain_arrays(goal, "range_min"), _gain_arrays(goal, "range_max")
    families, defaulted = {}, []
    for family in FAMILIES:
        if not (lo[family].any() or hi[family].any()):
            families[family] = getattr(DEFAULT_RANGES, family)
            defaulted.append(family)
            continue
        inverted = [GAIN_AXES[i] for i in np.flatnonzero(lo[family] > hi[family])]
        if inverted:
            raise GoalError(f"range_min.{family} > range_max.{family} for {', '.join(inverted)}")
        families[family] = (tuple(lo[family].tolist()), tuple(hi[family].tolist()))
    ranges = GainRanges(**families)

    # Fixed gains: the levels given (a prefix: US's Kc (and Kp), or those and CCS's Ke) are held
    # and tuning starts at the first level whose families are left all zero.
    fixed_arrays = _gain_arrays(goal, "fixed_gains")
    if law == "paper" and fixed_arrays["kp"].any():
        raise GoalError(
            f"fixed_gains.kp must be zero under law paper (the paper's law has no Kp), got "
            f"{fixed_arrays['kp'].tolist()}"
        )
    levels = sorted(LEVEL_FIXED)
    given = [any(fixed_arrays[f].any() for f in LEVEL_FIXED[lv]) for lv in levels]
    start = given.index(False) if False in given else len(levels)
    held = [f for f in FAMILIES if fixed_arrays[f].any()]
    if any(given[start:]):
        raise GoalError(
            "fixed_gains must give Kc, or Kc and Ke (Kp goes with Kc; the levels below the first "
            f"tuned one); got {' and '.join(held)}"
        )
    if start > up_to:
        raise GoalError(
            f"nothing to tune: fixed_gains already holds {', '.join(held)}, but control_level "
            f"stops at {LEVEL_NAMES[up_to]}"
        )
    fixed = Gains(**fixed_arrays) if start > LEVEL_US else None

    paths = _paths(named, machine)
    for lv in range(start, up_to + 1):  # the layouts tune_level will build, family by family
        axes = tuned_axes(paths, lv)
        for family in tuned_families(lv, law):
            f_lo, f_hi = ranges.bounds(family)
            try:
                GenomeLayout(
                    [
                        VariableSpec(f"{family}_{GAIN_AXES[i]}", bits, f_lo[i], f_hi[i])
                        for i in axes
                    ]
                )
            except ValueError as exc:
                raise GoalError(f"search range of {family}: {exc}") from None
    return TuningJob(
        specs=tuple(spec for _name, spec in named),
        paths=paths,
        start_level=start,
        up_to_level=up_to,
        fixed=fixed,
        settings=settings,
        bits_per_gain=bits,
        ranges=ranges,
        default_range_families=tuple(defaulted),
        law=law,
    )
