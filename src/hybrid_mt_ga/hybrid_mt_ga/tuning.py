"""Loop-wise offline tuning of the CCPM gains by the GA (Chin & Chen 2007, Sec. 3.2), ROS-free.

US first (Kc of every axis, Ke = Kv = 0), then CCS (Ke, with the US Kc fixed), then CCPM (Kv,
with Kc and Ke fixed). Each level is one GA run (``engine.run_ga``) whose cost function
simulates the whole population at once (``closed_loop.simulate``).

Law profiles (``LAW_PROFILES``): under ``tracking_p`` (the default) the GA tunes Kc and Kp, the
proportional gains on the tracking error (a departure from the paper, docs/control-law.md),
together at US (the genome: every axis's Kc, then every axis's Kp), and Kp stays fixed with Kc
at CCS and CCPM; under ``paper`` it tunes Kc alone and Kp stays zero: the paper's law.

The cost is IAE_position + w IAE_orientation with w = ``orientation_weight_mm_per_rad``
(default: the platform radius, 120 mm/rad, i.e. the orientation error measured as the arc it
sweeps at the platform joints), on every trajectory: one that moves only position must still hold
its orientation, and the reverse (the paper's cost is the moved coordinates' IAE alone). On any
path but the paper's three tuned alone it also counts the tool's largest distance to the path
(``PEAK_WEIGHT`` x ``path_distance_peak``, mm): a part program's exact stops let the tool overshoot
unseen by the IAE (``default_peak_weight``).

No axis is left open-loop: at US every coordinate gets a Kc, the ones a trajectory moves to track
it, the others to hold it (the paper lists zero gains for them, and through the legs' leaky poles
the moved loops then drag them: docs/tuning.md). Ke and Kv are tuned on the moved axes only
(one: x, y, z; two: alpha, beta; three: x, y, z, alpha, beta), as in Tables 3, 5 and 7.

Stable under any allocation: each candidate that would become the level's best (a cost below the
lowest so far) is also simulated with the x-y motion routed through
the legs, constant mu in ``ALLOCATION_CHECK`` (0.5 and 0: half and all of it), with the literal
split and no platform band whatever the machine's (``stability_check_machine``); one that
diverges (or holds) under any of them is out (cost inf). The cost itself stays that of mu = 1,
the allocation the paper tunes with: taking the worst run's cost instead doubled trajectory
three's IAE at mu = 1 (docs/tuning.md). ``allocation_check=()`` is the paper's cost.

Stable with late commands: each such candidate is also run (mu = 1) with every command one
simulation step late (``late_command_machine``), the command that misses the sim driver's window
on a loaded host in realtime; one that diverges or holds so is out too
(``late_command_check=False``: not).
Without it the GA found gains a loaded host tipped into the following-error HOLD.

A level never ends worse than the one before: its incumbent (the gains so far, the level's own
family at zero) is evaluated too and kept when the GA found nothing better.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Optional, Sequence, Union

import numpy as np

from hybrid_mt_control.contour import windowed_path_distance
from hybrid_mt_control.control_law import (
    GAIN_AXES,
    GAIN_FAMILIES,
    LEVEL_CCPM,
    LEVEL_CCS,
    LEVEL_NAMES,
    LEVEL_US,
    Gains,
)
from hybrid_mt_control.stability import (
    CertificateLimits,
    LoopModel,
    certify,
    configurations,
    proven,
)
from hybrid_mt_control.trajectories import PAPER_TRAJECTORIES, Trajectory
from hybrid_mt_ga.closed_loop import MachineModel, SimulationResult, fixed_allocator, simulate
from hybrid_mt_ga.engine import GAResult, GenerationRecord, run_ga
from hybrid_mt_ga.genome import GASettings, GenomeLayout, VariableSpec
from hybrid_mt_ga.machine_variants import late_command_machine, stability_check_machine

__all__ = [
    "ALLOCATION_CHECK",
    "DEFAULT_LAW",
    "DEFAULT_RANGES",
    "LAW_PROFILES",
    "GainRanges",
    "LevelOutcome",
    "gain_margin",
    "TuningOutcome",
    "check_law",
    "family",
    "family_name",
    "path_speed_mm_per_s",
    "genome_gains",
    "genome_layout",
    "level_seed",
    "moved_axes",
    "orientation_without_gamma",
    "tune_level",
    "tune_loopwise",
    "tuned_axes",
    "tuned_families",
    "tuning_cost",
]

#: What a tuning runs on: one trajectory, or a family of them tuned to one gains set.
Paths = Union[Trajectory, Sequence[Trajectory]]

#: The family each level adds (Table 1).
LEVEL_GAIN = {LEVEL_US: "kc", LEVEL_CCS: "ke", LEVEL_CCPM: "kv"}
#: Law profiles: ``tracking_p`` adds Kp on the tracking error (tuned with Kc at US); ``paper`` is
#: the paper's law (Kp = 0).
LAW_PROFILES = ("tracking_p", "paper")
DEFAULT_LAW = "tracking_p"
#: The gain families the GA tunes at each level, per law profile, in genome order.
LEVEL_FAMILIES: dict[str, dict[int, tuple[str, ...]]] = {
    "tracking_p": {LEVEL_US: ("kc", "kp"), LEVEL_CCS: ("ke",), LEVEL_CCPM: ("kv",)},
    "paper": {LEVEL_US: ("kc",), LEVEL_CCS: ("ke",), LEVEL_CCPM: ("kv",)},
}
#: Constant allocations (mu_x = mu_y) every candidate must also track under (module docstring).
ALLOCATION_CHECK = (0.5, 0.0)
BITS_PER_GAIN = 20
#: A tuned gain within this fraction of its search span from a bound "ended on the bound".
ON_BOUND_FRACTION = 0.01


#: The default search range of Kp (law profile tracking_p), lower and upper per axis.
DEFAULT_KP_RANGE = ((0.0,) * 6, (30.0, 20.0, 30.0, 30.0, 30.0, 30.0))


@dataclass(frozen=True)
class GainRanges:
    """Search range [lower, upper] per gain family, per axis (x, y, z, alpha, beta, gamma); kp's
    is searched under the law profile tracking_p only."""

    kc: tuple[tuple[float, ...], tuple[float, ...]]
    ke: tuple[tuple[float, ...], tuple[float, ...]]
    kv: tuple[tuple[float, ...], tuple[float, ...]]
    kp: tuple[tuple[float, ...], tuple[float, ...]] = DEFAULT_KP_RANGE

    def bounds(self, family: str) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = getattr(self, family)
        return np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)


#: Default search ranges (x, y, z, alpha, beta, gamma), where the stability certificate accepts
#: (docs/stability.md, docs/tuning.md; measured with the others at Kc 0.1, Kp 10): Kc above
#: about 1 and Ke above about 40 (y: 10) leave no certified loop, nor Kp above 30 (y: 20). The
#: 10 s runs that judged stability before accepted Kc up to 20, most of it unstable on a longer
#: path. The paper's ranges (Kc, Ke 0..5, Kv 0..2000) are in its own, unstated command units.
DEFAULT_RANGES = GainRanges(
    kc=((0.0,) * 6, (1.0,) * 6),
    ke=((0.0,) * 6, (40.0, 10.0, 40.0, 40.0, 40.0, 40.0)),
    kv=((0.0,) * 6, (1000.0,) * 6),
    kp=DEFAULT_KP_RANGE,
)


#: The path-distance window of the peak term (s either side of the sample): a tool that
#: overshoots a stop does so within a few tenths of a second of it.
PEAK_WINDOW_S = 1.0


def path_distance_peak(result: SimulationResult, trajectory: Trajectory) -> np.ndarray:
    """[P] the largest distance (mm) of each member's tool point to the reference path near
    where it is (``contour.windowed_path_distance``, +-``PEAK_WINDOW_S``); inf if it diverged."""
    peak = np.full(result.iae_position.shape, np.inf)
    ok = np.flatnonzero(result.diverged_at < 0)
    if ok.size:
        window = max(1, int(round(PEAK_WINDOW_S / trajectory.period_s)))
        distance = windowed_path_distance(
            result.tool_pose[ok, :, :3], trajectory.pose[:, :3], window
        )
        peak[ok] = distance.max(axis=1)
    return peak


def tuning_cost(
    result: SimulationResult,
    trajectory: Trajectory,
    orientation_weight_mm_per_rad: float,
    peak_weight: float = 0.0,
) -> np.ndarray:
    """The GA's cost [P] for a simulated population (see module docstring): IAE_position + w
    IAE_orientation, plus ``peak_weight`` times ``path_distance_peak`` when it is not 0."""
    cost = result.iae_position + orientation_weight_mm_per_rad * result.iae_orientation
    if peak_weight:
        cost = cost + peak_weight * path_distance_peak(result, trajectory)
    return cost


#: The weight of the peak term on a path that is not one of the paper's (PAPER_TRAJECTORIES):
#: a part program's exact stops let the tool overshoot a corner or the end of a rapid move by
#: millimetres with a small IAE (the first general set: 2.70 mm on pocket at IAE 0.147 mm),
#: which the IAE, a mean, and the contour estimate, across the path, do not see.
PEAK_WEIGHT = 1.0


def default_peak_weight(trajectory: Paths) -> float:
    """0 (the paper's cost, IAE alone) for one of the paper's trajectories tuned alone, the
    reproduction of Tables 3, 5, 7; PEAK_WEIGHT for anything else."""
    paths = family(trajectory)
    return 0.0 if len(paths) == 1 and paths[0].name in PAPER_TRAJECTORIES else PEAK_WEIGHT


def orientation_without_gamma(result: SimulationResult) -> tuple[np.ndarray, np.ndarray]:
    """(IAE, Er,max) [P] in rad of the orientation contour error's alpha-beta part: the paper
    lists no gamma gains, so its orientation figures compare with these."""
    eps = np.linalg.norm(result.orientation_contour_error[..., :2], axis=-1)
    ok = result.diverged_at < 0
    with np.errstate(invalid="ignore"):
        iae = np.where(ok, np.mean(np.where(ok[:, None], eps, 0.0), axis=1), np.inf)
        peak = np.where(ok, np.max(np.where(ok[:, None], eps, 0.0), axis=1), np.inf)
    return iae, peak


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
    #: True when the GA found nothing better than the incumbent, which was kept.
    incumbent_kept: bool = False
    incumbent_cost: float = float("nan")
    #: Generations in which every member diverged (no finite cost).
    diverged_generations: int = 0
    iae_orientation_ab_rad: float = float("nan")
    er_max_orientation_ab_rad: float = float("nan")
    #: The constant allocations the cost also ran (ALLOCATION_CHECK; () = the paper's cost).
    allocation_check: tuple[float, ...] = ()
    #: Every candidate also had to run with each command one simulation step late.
    late_command_check: bool = False
    #: The law profile tuned (LAW_PROFILES): tracking_p (Kc and Kp at US) or paper (Kp = 0).
    law: str = DEFAULT_LAW
    #: Why the level's gains have no stability certificate ('' when they have one): then
    #: nothing the GA tried was certified and the incumbent, kept, was not either.
    certificate_refusal: str = ""
    #: The worst spectral radius per control period over the certificate's configurations.
    spectral_radius: float = float("nan")
    #: A family's tuning: each path's figures (the fields above are the worst of them).
    per_path: list[dict[str, Any]] = field(default_factory=list)
    #: Distinct genomes the GA's cost ran (the rest of ``evaluations`` came from its cache).
    distinct_genomes: int = 0
    #: Of those, how many the stability certificate accepted (the others cost inf unrun).
    certified_genomes: int = 0
    #: The tool's largest distance to the reference path (path_distance_peak), mm.
    path_distance_max_mm: float = float("nan")
    #: The weight of that peak in the cost (0: the paper's cost, IAE alone).
    peak_weight: float = 0.0

    @property
    def open_axes(self) -> list[str]:
        """The axes without any feedback gain (no Kc, Kp or Ke): open loop, which the
        certificate leaves out, and a short path may not show."""
        fed = (self.gains.kc != 0.0) | (self.gains.kp != 0.0) | (self.gains.ke != 0.0)
        return [axis for axis, on in zip(GAIN_AXES, fed) if not on]

    @property
    def usable(self) -> bool:
        """Certified, every axis closed loop, and it runs every path without diverging or
        holding (a finite cost)."""
        return self.certified and not self.open_axes and math.isfinite(self.best_cost)

    @property
    def certified(self) -> bool:
        return not self.certificate_refusal

    def summary(self) -> dict:
        return {
            "level": LEVEL_NAMES[self.level],
            "law": self.law,
            "certified": self.certified,
            "certificate_refusal": self.certificate_refusal,
            "spectral_radius": self.spectral_radius,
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
            "incumbent_kept": self.incumbent_kept,
            "incumbent_cost": self.incumbent_cost,
            "diverged_generations": self.diverged_generations,
            "iae_orientation_ab_rad": self.iae_orientation_ab_rad,
            "er_max_orientation_ab_rad": self.er_max_orientation_ab_rad,
            "allocation_check": list(self.allocation_check),
            "late_command_check": self.late_command_check,
            "usable": self.usable,
            "per_path": self.per_path,
            "distinct_genomes": self.distinct_genomes,
            "certified_genomes": self.certified_genomes,
            "path_distance_max_mm": self.path_distance_max_mm,
            "peak_weight": self.peak_weight,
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

    @property
    def usable(self) -> bool:
        """Its gains are usable (``LevelOutcome.usable`` of the last level tuned)."""
        return bool(self.levels) and self.levels[-1].usable

    @property
    def usable_levels(self) -> list[LevelOutcome]:
        """The levels up to the first that is not usable (an honest partial result)."""
        out = []
        for level in self.levels:
            if not level.usable:
                break
            out.append(level)
        return out


def family(paths: Paths) -> tuple[Trajectory, ...]:
    """``paths`` (one trajectory or several) as a tuple of trajectories; ValueError when empty."""
    out = (paths,) if isinstance(paths, Trajectory) else tuple(paths)
    if not out:
        raise ValueError("a tuning needs at least one trajectory")
    return out


def family_name(paths: Paths) -> str:
    """The name of a tuning over ``paths``: the trajectory's own, or the names joined by '+'."""
    return "+".join(p.name for p in family(paths))


def moved_axes(trajectory: Paths) -> list[int]:
    """Indices into GAIN_AXES of the coordinates ``trajectory`` moves (any path of a family)."""
    moved = {axis for path in family(trajectory) for axis in path.active_axes}
    return [i for i, axis in enumerate(GAIN_AXES) if axis in moved]


def path_speed_mm_per_s(trajectory: Trajectory, orientation_weight_mm_per_rad: float) -> float:
    """The mean speed of ``trajectory``'s reference, position plus ``orientation_weight`` times
    angular (mm/s): the scale that turns its cost (IAE, mm) into a lag (s), comparable between
    paths (a tracking error grows with the speed it lags). ValueError for a path that never
    moves."""
    rates = trajectory.increments / trajectory.period_s
    speed = float(
        np.mean(
            np.linalg.norm(rates[:, :3], axis=1)
            + orientation_weight_mm_per_rad * np.linalg.norm(rates[:, 3:], axis=1)
        )
    )
    if not speed > 0.0:
        raise ValueError(f"trajectory {trajectory.name}: never moves, so it has no cost scale")
    return speed


#: What each law profile's candidates must prove (docs/stability.md). tracking_p: the machine's
#: certificate, the one the controller asks. paper: the paper's law cannot settle along the path
#: (integral action alone on near-integrators), so its tuning, the report's Tables 3, 5, 7, is
#: held to stability alone (radius below 1, gain margin, one step late): gains the controller
#: refuses.
CERTIFICATE_LIMITS = {
    "tracking_p": CertificateLimits(),
    "paper": CertificateLimits(settling_time_constant_s=float("inf")),
}


def certificate_model(machine: MachineModel) -> LoopModel:
    """The linearised loop of ``machine`` the stability certificate judges (its plants, card
    timing and split)."""
    timing = machine.card_timing
    assert machine.plant_bank is not None  # set by MachineModel.__post_init__
    return LoopModel(
        plants=machine.plant_bank,
        control_period_s=timing.control_period_s,
        card_cycle_s=timing.card_cycle_s,
        split=machine.split,
        card_phase_s=timing.card_phase_s,
    )


def tuned_axes(trajectory: Paths, level: int) -> list[int]:
    """Indices into GAIN_AXES of the gains tuned at ``level``: every axis at US (track or hold),
    the moved axes at CCS and CCPM."""
    if level == LEVEL_US:
        return list(range(len(GAIN_AXES)))
    return moved_axes(trajectory)


def check_law(law: str) -> str:
    """``law`` if it is one of LAW_PROFILES, else ValueError naming it."""
    if law not in LAW_PROFILES:
        raise ValueError(f"unknown law profile {law!r}; expected one of {', '.join(LAW_PROFILES)}")
    return law


def tuned_families(level: int, law: str = DEFAULT_LAW) -> tuple[str, ...]:
    """The gain families the GA tunes at ``level`` under ``law``, in genome order."""
    return LEVEL_FAMILIES[check_law(law)][level]


def genome_layout(
    trajectory: Paths,
    level: int,
    ranges: GainRanges = DEFAULT_RANGES,
    bits_per_gain: int = BITS_PER_GAIN,
    law: str = DEFAULT_LAW,
) -> GenomeLayout:
    """The GA's genome at ``level``: each tuned family's gains on the tuned axes, family after
    family (``<family>_<axis>``: at US under tracking_p every kc, then every kp)."""
    axes = tuned_axes(trajectory, level)
    variables = []
    for family in tuned_families(level, law):
        lo, hi = ranges.bounds(family)
        variables += [
            VariableSpec(f"{family}_{GAIN_AXES[i]}", bits_per_gain, lo[i], hi[i]) for i in axes
        ]
    return GenomeLayout(variables)


def genome_gains(
    base: Gains, values: np.ndarray, trajectory: Paths, level: int, law: str = DEFAULT_LAW
) -> Gains:
    """The population [P] of gain sets whose tuned gains are ``values`` [P, genome variables]
    (``genome_layout``'s order) and whose other gains are those of ``base`` (one gain set)."""
    values = np.asarray(values, dtype=float)
    axes = tuned_axes(trajectory, level)
    arrays = {
        name: np.repeat(getattr(base, name)[None], values.shape[0], axis=0)
        for name in GAIN_FAMILIES
    }
    for k, family in enumerate(tuned_families(level, law)):
        arrays[family][:, axes] = values[:, k * len(axes) : (k + 1) * len(axes)]
    return Gains(**arrays)


#: Grid points per gain of the search-range narrowing (certified_layout).
NARROWING_POINTS = 33


def certified_layout(
    layout: GenomeLayout,
    population_gains: Callable[[np.ndarray], Gains],
    loop: LoopModel,
    configs: list,
    limits: CertificateLimits,
) -> GenomeLayout:
    """``layout`` with each gain's upper bound cut to where the certificate still accepts that
    gain alone raised from the incumbent (genome zero, the other gains as they are): the first
    grid point past the last certified one of a contiguous run from the lower bound; unchanged
    when the incumbent is not certified. For CCS and CCPM, whose incumbent is the certified US
    (at US no single gain says where the pair Kc, Kp can go: Kc alone cannot settle). Outside
    the cut every candidate costs inf: on trajectory three 4 of 2141 CCS candidates of the
    default Ke range were certified."""
    incumbent = population_gains(np.zeros((1, len(layout.variables))))
    if not proven(incumbent, loop, configs, limits)[0]:
        return layout
    variables = []
    for j, spec in enumerate(layout.variables):
        grid = np.linspace(spec.lower, spec.upper, NARROWING_POINTS)
        values = np.zeros((grid.size, len(layout.variables)))
        values[:, j] = grid
        ok = proven(population_gains(values), loop, configs, limits)
        run = int(np.argmin(ok)) if not ok.all() else grid.size  # certified points from lower
        upper = float(grid[min(max(run, 1), grid.size - 1)])
        variables.append(replace(spec, upper=upper))
    return GenomeLayout(variables)


def tune_level(
    trajectory: Paths,
    level: int,
    fixed: Gains,
    ranges: GainRanges = DEFAULT_RANGES,
    settings: GASettings = GASettings(),
    machine: MachineModel | None = None,
    bits_per_gain: int = BITS_PER_GAIN,
    orientation_weight_mm_per_rad: float | None = None,
    callback: Optional[Callable[[int, GenerationRecord], Optional[bool]]] = None,
    allocation_check: tuple[float, ...] = ALLOCATION_CHECK,
    late_command_check: bool = True,
    law: str = DEFAULT_LAW,
    peak_weight: float | None = None,
) -> LevelOutcome:
    """Tune the gain families of ``level`` (Kc, and Kp under ``law`` tracking_p, for US; Ke for
    CCS; Kv for CCPM) with the others held at ``fixed`` (a single gain set); returns the best
    gains found (the best ever seen). ``law`` paper refuses fixed gains with a Kp.

    ``trajectory`` is one path or a family (several): then one gains set is tuned over them
    all, its cost the worst over the paths of each one's cost divided by its speed
    (``path_speed_mm_per_s``: a lag, s), so no path is traded for the others; the certificate
    covers every path's tangents and the checks run on each. ``peak_weight`` (None:
    ``default_peak_weight``) adds the tool's largest distance to each path to its cost."""
    check_law(law)
    if law == "paper" and fixed.kp.any():
        raise ValueError(
            f"law profile 'paper' has no Kp, but the fixed gains have kp {fixed.kp.tolist()}"
        )
    paths = family(trajectory)
    peak = default_peak_weight(paths) if peak_weight is None else float(peak_weight)
    if not (math.isfinite(peak) and peak >= 0.0):
        raise ValueError(f"peak_weight must be a finite number >= 0, got {peak_weight!r}")
    machine = machine or MachineModel()
    weight = (
        machine.geometry.platform_radius_mm
        if orientation_weight_mm_per_rad is None
        else float(orientation_weight_mm_per_rad)
    )
    # One path: its cost as it is (mm); a family: each path's as a lag (s), the worst counts.
    scales = [1.0] if len(paths) == 1 else [path_speed_mm_per_s(path, weight) for path in paths]
    layout = genome_layout(paths, level, ranges, bits_per_gain, law)
    base = fixed.at_level(level)
    late_machine = late_command_machine(machine) if late_command_check else None
    # The runs every candidate must also survive: each constant allocation, then late commands.
    through_legs = stability_check_machine(machine)
    checks = [(through_legs, fixed_allocator(mu, mu)) for mu in allocation_check]
    if late_machine is not None:
        checks.append((late_machine, fixed_allocator()))  # mu = 1, the default

    def population_gains(values: np.ndarray) -> Gains:
        return genome_gains(base, values, paths, level, law)

    loop = certificate_model(machine)
    limits = CERTIFICATE_LIMITS[law]
    configs = [
        c for path in paths for c in configurations(loop, path, gain_margin=limits.gain_margin)
    ]
    if level != LEVEL_US:
        layout = certified_layout(layout, population_gains, loop, configs, limits)

    # The lowest cost returned so far, checks passed: only a candidate below it can become the
    # level's best, so only such a one runs the checks (the rest keep their cost for selection):
    # the best returned has passed them, at a fraction of the runs. Run on every candidate they
    # rejected almost none of the certified (docs/tuning.md).
    lowest = [np.inf]
    certified_count = [0]

    def robust_cost(gains: Gains, check_all: bool = False) -> np.ndarray:
        # No certificate, no simulation: out (docs/stability.md).
        cost = np.full(gains.batch_shape[0], np.inf)
        alive = np.flatnonzero(proven(gains, loop, configs, limits))
        certified_count[0] += alive.size
        worst = np.zeros(alive.size)
        for path, scale in zip(paths, scales):
            if alive.size == 0:
                return cost
            run = simulate(path, gains.member(alive), machine)
            sub = tuning_cost(run, path, weight, peak)
            worst = np.maximum(worst, sub / scale)
            keep = np.isfinite(worst)
            alive, worst = alive[keep], worst[keep]
        cost[alive] = worst
        contenders = np.flatnonzero(np.isfinite(cost) & (check_all | (cost < lowest[0])))
        for path in paths:
            for model, allocator in checks:
                if contenders.size == 0:
                    break
                run = simulate(path, gains.member(contenders), model, allocator)
                cost[contenders[run.diverged_at >= 0]] = np.inf
                contenders = contenders[run.diverged_at < 0]
        if contenders.size:
            lowest[0] = min(lowest[0], float(cost[contenders].min()))
        return cost

    # The simulator and the certificate are deterministic: a genome seen before (roulette
    # selection copies members whole) costs what it cost then.
    seen: dict[bytes, float] = {}

    def cost(values: np.ndarray) -> np.ndarray:
        keys = [row.tobytes() for row in values]
        fresh = {key: i for i, key in reversed(list(enumerate(keys))) if key not in seen}
        if fresh:
            rows = np.array(sorted(fresh.values()))
            seen.update(zip((keys[i] for i in rows), robust_cost(population_gains(values[rows]))))
        return np.array([seen[key] for key in keys])

    started = time.perf_counter()
    ga: GAResult = run_ga(cost, layout, settings, callback=callback)
    certified_genomes = certified_count[0]  # of the GA's distinct genomes
    incumbent = population_gains(np.zeros((1, len(layout.variables))))
    incumbent_cost = float(robust_cost(incumbent, check_all=True)[0])
    kept = not ga.best_cost < incumbent_cost  # also when every member of every generation diverged
    if kept:
        best, best_cost = incumbent.member(0), incumbent_cost
    else:
        best = population_gains(ga.best_values[None]).member(0)
        best_cost = float(ga.best_cost)
    # The figures are those of mu = 1, the paper's; of a family, each path's and the worst.
    per_path: list[dict[str, Any]] = []
    for path, scale in zip(paths, scales):
        final = simulate(path, best, machine)
        iae_ab, peak_ab = orientation_without_gamma(final)
        per_path.append(
            {
                "trajectory": path.name,
                "iae_position_mm": float(final.iae_position[0]),
                "iae_orientation_rad": float(final.iae_orientation[0]),
                "er_max_position_mm": float(final.er_max_position[0]),
                "er_max_orientation_rad": float(final.er_max_orientation[0]),
                "iae_orientation_ab_rad": float(iae_ab[0]),
                "er_max_orientation_ab_rad": float(peak_ab[0]),
                "path_distance_max_mm": float(path_distance_peak(final, path)[0]),
                "speed_mm_per_s": scale if len(paths) > 1 else float("nan"),
            }
        )
    certificates = [certify(best, loop, path, limits, with_margins=False) for path in paths]
    refused = [c for c in certificates if not c.proven]
    wall = time.perf_counter() - started
    # The GA cannot tell a bound from a point a hair inside it: within 1 % of the span counts.
    on_bound = (
        []
        if kept
        else [
            name
            for name, value, spec in zip(layout.names, ga.best_values, layout.variables)
            if min(value - spec.lower, spec.upper - value)
            <= ON_BOUND_FRACTION * (spec.upper - spec.lower)
        ]
    )

    def worst(name: str) -> float:
        return max(row[name] for row in per_path)

    return LevelOutcome(
        level=level,
        gains=best,
        iae_position_mm=worst("iae_position_mm"),
        iae_orientation_rad=worst("iae_orientation_rad"),
        er_max_position_mm=worst("er_max_position_mm"),
        er_max_orientation_rad=worst("er_max_orientation_rad"),
        best_cost=best_cost,
        evaluations=int(ga.evaluations) + 2,
        wall_time_s=wall,
        gains_on_bound=on_bound,
        stop_reason=ga.stop_reason.value,
        history=list(ga.history),
        incumbent_kept=kept,
        incumbent_cost=incumbent_cost,
        diverged_generations=sum(1 for r in ga.history if r.n_finite == 0),
        iae_orientation_ab_rad=worst("iae_orientation_ab_rad"),
        er_max_orientation_ab_rad=worst("er_max_orientation_ab_rad"),
        allocation_check=tuple(allocation_check),
        late_command_check=late_machine is not None,
        law=law,
        certificate_refusal=refused[0].refusal if refused else "",
        spectral_radius=max(c.worst_radius for c in certificates),
        per_path=per_path if len(paths) > 1 else [],
        distinct_genomes=len(seen),
        certified_genomes=certified_genomes,
        path_distance_max_mm=worst("path_distance_max_mm"),
        peak_weight=peak,
    )


def level_seed(seed: int | None, level: int) -> int | None:
    """The GA seed of ``level`` in a tuning from ``seed`` (None: fresh entropy)."""
    return None if seed is None else len(LEVEL_GAIN) * seed + level


def tune_loopwise(
    trajectory: Paths,
    up_to_level: int = LEVEL_CCPM,
    ranges: GainRanges = DEFAULT_RANGES,
    settings: GASettings = GASettings(),
    machine: MachineModel | None = None,
    bits_per_gain: int = BITS_PER_GAIN,
    start_level: int = LEVEL_US,
    fixed: Gains | None = None,
    orientation_weight_mm_per_rad: float | None = None,
    callback: Optional[Callable[[int, int, GenerationRecord], Optional[bool]]] = None,
    allocation_check: tuple[float, ...] = ALLOCATION_CHECK,
    on_level: Optional[Callable[[LevelOutcome], None]] = None,
    late_command_check: bool = True,
    law: str = DEFAULT_LAW,
    peak_weight: float | None = None,
) -> TuningOutcome:
    """US, then CCS with Kc fixed, then CCPM with Kc and Ke fixed (Sec. 3.2); under ``law``
    tracking_p (LAW_PROFILES) Kp is tuned with Kc at US and fixed with it after.

    ``start_level`` above US needs ``fixed`` with the gains of the levels below. Each level's GA
    uses ``settings`` with the seed ``level_seed(seed, level)`` (3 seed + level), so the three
    runs draw independent streams, two tunings of different seeds share none, and the whole
    tuning is reproducible from one seed.
    ``callback(level, generation, record)`` returning False cancels: the level in progress
    returns its best so far and no further level runs. ``on_level(outcome)`` after each level.
    """
    check_law(law)
    machine = machine or MachineModel()
    gains = fixed if fixed is not None else Gains.zeros()
    if start_level != LEVEL_US and fixed is None:
        raise ValueError("start_level above US needs the fixed gains of the lower levels")
    levels: list[LevelOutcome] = []
    for level in range(start_level, up_to_level + 1):
        level_settings = replace(settings, seed=level_seed(settings.seed, level))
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
            allocation_check,
            late_command_check,
            law,
            peak_weight,
        )
        levels.append(outcome)
        if on_level is not None:
            on_level(outcome)
        gains = outcome.gains
        if outcome.stop_reason == "cancelled":
            break
    return TuningOutcome(family_name(trajectory), settings.seed, levels)


#: Scale factors gain_margin tries (geometric, 1 to 8).
MARGIN_SCALES = tuple(float(x) for x in np.geomspace(1.0, 8.0, 16))


def gain_margin(
    trajectory: Trajectory,
    gains: Gains,
    machine: MachineModel | None = None,
    mu: float = 1.0,
    scales: tuple[float, ...] = MARGIN_SCALES,
) -> dict[str, float]:
    """Per axis, the largest factor of ``scales`` by which that axis's Kc, Ke and Kv can be
    multiplied together (the other axes as they are) with the run neither diverging nor holding
    under constant ``mu``: an empirical gain margin of the nonlinear closed loop, with the graph's
    limits. 0.0 if the gains as they are already fail; the largest scale if none fails."""
    machine = machine or MachineModel()
    factors = np.asarray(scales, dtype=float)
    margins = {}
    for i, axis in enumerate(GAIN_AXES):
        arrays = {
            name: np.repeat(getattr(gains, name)[None], factors.size, axis=0)
            for name in ("kc", "ke", "kv", "kp")
        }
        for name in arrays:
            arrays[name][:, i] *= factors
        run = simulate(
            trajectory, Gains(**arrays), stability_check_machine(machine), fixed_allocator(mu, mu)
        )
        ok = run.diverged_at < 0
        # The margin is where the first failure starts: a stable island above it does not count.
        first_fail = int(np.argmin(ok)) if not ok.all() else factors.size
        margins[axis] = float(factors[first_fail - 1]) if first_fail > 0 else 0.0
    return margins
