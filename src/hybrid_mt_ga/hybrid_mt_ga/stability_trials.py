"""The stability study's trials: random gain sets drawn and certified, run in the nonlinear
simulator over the long paths at mu = 1 and judged bounded or not; a set the certificate accepts
whose runs are not all bounded is investigated (stability_study: the command line and its
tables)."""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any, NamedTuple

if TYPE_CHECKING:
    import numpy as np

    from hybrid_mt_control.gains import Gains
    from hybrid_mt_control.trajectories import Trajectory

# numpy and the model (numba kernels, a few seconds) are imported inside the functions that use
# them, so the command line answers --help and a refused argument at once.

PROG = "stability_study"
#: The ideal speed pre-compensation (card units per mm or rad of reference increment per
#: period), x y z alpha beta gamma; kv is drawn about it.
IDEAL_KV = (273.0, 294.0, 192.0, 192.0, 192.0, 192.0)
KV_FACTOR = (0.7, 1.1)
#: The first family (the brief's ranges): kc, kp, ke log-uniform per axis; kp and ke zero for
#: the whole set with probability ZERO_PROBABILITY (kp zero: the paper's law).
BROAD = {"kc": (1e-3, 5.0), "kp": (0.3, 40.0), "ke": (0.1, 150.0)}
ZERO_PROBABILITY = 0.3
#: The second family, about the region the certificate accepts and the tuner searches
#: (tuning.DEFAULT_RANGES): kc, kp log-uniform, ke uniform.
NARROW = {"kc": (1e-2, 1.0), "kp": (1.0, 25.0), "ke": (0.0, 15.0)}
#: The second family is added (as many sets again) when the first has fewer accepted sets than
#: this share of its sets (60 of 300).
MIN_ACCEPTED_SHARE = 0.2
#: Path lengths at duration scale 1 (s), the windows compared (s) and the growth bound.
CIRCLE_S, TOUR_S = 125.0, 150.0
EARLY_WINDOW_S = (10.0, 40.0)
LATE_WINDOW_S = 30.0
GROWTH_BOUND = 1.5
#: The runs of every set: (key, path, command delay in s).
RUNS = (
    ("circle", "bench_circle", 0.0),
    ("circle_late", "bench_circle", 0.01),
    ("tour", "multi_axis_tour", 0.0),
    ("tour_late", "multi_axis_tour", 0.01),
)
RUN_LABELS = {
    "circle": "circle, on time",
    "circle_late": "circle, 1 step late",
    "tour": "tour, on time",
    "tour_late": "tour, 1 step late",
}
#: The finer scales of the investigation's rerun (mm): quantisation out of the way.
FINE_SCALE_MM = 1e-7
#: The investigation's standstill after the path (s), and what counts as decayed there: a
#: share of the peak error, or the level of the 1 um scales (mm, rad).
STANDSTILL_S = 900.0
DECAY_SHARE = 0.05
DECAY_FLOOR = (0.01, 1e-4)


def _sig(value: Any, digits: int = 6) -> Any:
    """``value`` with every float rounded to ``digits`` significant digits (None if not finite),
    through lists and dicts."""
    if isinstance(value, dict):
        return {k: _sig(v, digits) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_sig(v, digits) for v in value]
    if isinstance(value, bool) or value is None or isinstance(value, (int, str)):
        return value
    number = float(value)
    if not math.isfinite(number):
        return None
    return float(f"{number:.{digits - 1}e}") if number else 0.0


def draw_gains(rng: np.random.Generator, count: int, family: str) -> Gains:
    """``count`` random gain sets of ``family`` ("broad" or "narrow", module constants)."""
    import numpy as np

    from hybrid_mt_control.gains import Gains

    def log_uniform(bounds: tuple[float, float], shape: tuple[int, ...]) -> np.ndarray:
        low, high = np.log(bounds[0]), np.log(bounds[1])
        return np.exp(rng.uniform(low, high, shape))

    shape = (count, 6)
    if family == "broad":
        kc = log_uniform(BROAD["kc"], shape)
        kp = np.where(
            rng.random((count, 1)) < ZERO_PROBABILITY, 0.0, log_uniform(BROAD["kp"], shape)
        )
        ke = np.where(
            rng.random((count, 1)) < ZERO_PROBABILITY, 0.0, log_uniform(BROAD["ke"], shape)
        )
    elif family == "narrow":
        kc = log_uniform(NARROW["kc"], shape)
        kp = log_uniform(NARROW["kp"], shape)
        ke = rng.uniform(*NARROW["ke"], shape)
    else:
        raise ValueError(f"unknown family {family!r}")
    kv = np.asarray(IDEAL_KV) * rng.uniform(*KV_FACTOR, shape)
    return Gains(kc, ke, kv, kp)


def _concatenate(parts: list[Gains]) -> Gains:
    import numpy as np

    from hybrid_mt_control.gains import GAIN_FAMILIES, Gains

    return Gains(*(np.concatenate([getattr(g, k) for g in parts]) for k in GAIN_FAMILIES))


def certify_sets(gains: Gains, model) -> list[dict]:
    """Each set's certificate: proven, refusal, the worst radius per period of the gains as they
    are (every configuration, on time and late), with the gain-margin factor too, and of the
    gains as they are at mu = 1 alone (the allocation of the runs)."""
    from hybrid_mt_control.stability import certify

    out = []
    for i in range(gains.batch_shape[0]):
        certificate = certify(gains.member(i), model, with_margins=False)
        nominal = [(c, r) for c, r in certificate.radii if c.gain_scale == 1.0]
        worst_mu1, radius_mu1 = max(
            ((c, r) for c, r in nominal if c.mu == (1.0, 1.0)), key=lambda cr: cr[1]
        )
        out.append(
            {
                "proven": certificate.proven,
                "refusal": certificate.refusal,
                "worst_radius": max(r for _c, r in nominal),
                "worst_radius_with_margin": certificate.worst_radius,
                "worst_radius_mu1": radius_mu1,
                "worst_configuration_mu1": f"{worst_mu1.name}, {worst_mu1.delay_steps} late",
            }
        )
    return out


class PathWindows(NamedTuple):
    trajectory: Trajectory
    early: np.ndarray  # bool [N]: the samples of seconds 10-40 (scaled)
    late: np.ndarray  # bool [N]: the samples of the last 30 s (scaled)


def study_paths(duration_scale: float) -> dict[str, PathWindows]:
    """The two paths at ``duration_scale`` and the windows of the growth check (scaled too)."""
    from hybrid_mt_control.long_paths import bench_circle, multi_axis_tour

    paths = {
        "bench_circle": bench_circle(CIRCLE_S * duration_scale),
        "multi_axis_tour": multi_axis_tour(TOUR_S * duration_scale),
    }
    out = {}
    eps = 1e-9
    for name, trajectory in paths.items():
        t = trajectory.time_s
        early = (t >= EARLY_WINDOW_S[0] * duration_scale - eps) & (
            t <= EARLY_WINDOW_S[1] * duration_scale + eps
        )
        late = t >= t[-1] - LATE_WINDOW_S * duration_scale - eps
        out[name] = PathWindows(trajectory, early, late)
    return out


def _window_max(error: np.ndarray, window: np.ndarray) -> np.ndarray:
    """[P]: the largest error [P, N] inside ``window`` (NaN where a member has no sample)."""
    import numpy as np

    part = error[:, window]
    with np.errstate(invalid="ignore"):
        finite = np.isfinite(part).any(axis=1)
        return np.where(
            finite, np.nanmax(np.where(np.isfinite(part), part, -np.inf), axis=1), np.nan
        )


def run_verdicts(result, path: PathWindows) -> list[dict]:
    """Per member of a simulation result: bounded, diverged_at, reason, the error maxima (early
    and late window, position mm and orientation rad) and the limits it met."""
    import numpy as np

    error = result.tool_pose - path.trajectory.pose[None]
    position = np.linalg.norm(error[..., :3], axis=-1)
    orientation = np.linalg.norm(error[..., 3:], axis=-1)
    maxima = {
        "position_early_mm": _window_max(position, path.early),
        "position_late_mm": _window_max(position, path.late),
        "orientation_early_rad": _window_max(orientation, path.early),
        "orientation_late_rad": _window_max(orientation, path.late),
    }
    out = []
    for m in range(position.shape[0]):
        diverged = int(result.diverged_at[m])
        values = {k: float(v[m]) for k, v in maxima.items()}
        growth_p = values["position_late_mm"] / values["position_early_mm"]
        growth_o = values["orientation_late_rad"] / values["orientation_early_rad"]
        grows = []
        if diverged < 0:
            if not values["position_late_mm"] <= GROWTH_BOUND * values["position_early_mm"]:
                grows.append("position")
            if (
                not values["orientation_late_rad"]
                <= GROWTH_BOUND * values["orientation_early_rad"]
            ):
                grows.append("orientation")
        out.append(
            {
                "bounded": diverged < 0 and not grows,
                "diverged_at": diverged,
                "diverged_at_s": (
                    float(path.trajectory.time_s[diverged]) if diverged >= 0 else None
                ),
                "reason": result.reason[m],
                "grows": grows,
                **values,
                "growth_position": growth_p if math.isfinite(growth_p) else None,
                "growth_orientation": growth_o if math.isfinite(growth_o) else None,
                "stop_commands": int(result.stop_commands[m]),
                "soft_limit_stops": int(result.soft_limit_stops[m]),
            }
        )
    return out


def simulate_runs(
    gains: Gains, paths: dict[str, PathWindows], batch: int, progress: bool = True
) -> dict[str, list[dict]]:
    """Every run of :data:`RUNS` for every set of ``gains`` [P], ``batch`` sets per simulator
    call (a whole population at once; the batch bounds the histories' memory)."""
    from hybrid_mt_ga.closed_loop import MachineModel, fixed_allocator, simulate

    count = gains.batch_shape[0]
    out: dict[str, list[dict]] = {}
    for key, path_name, delay_s in RUNS:
        machine = MachineModel(command_delay_s=delay_s)
        verdicts: list[dict] = []
        started = time.perf_counter()
        for lo in range(0, count, batch):
            members = gains.member(slice(lo, min(count, lo + batch)))
            result = simulate(paths[path_name].trajectory, members, machine, fixed_allocator(1, 1))
            verdicts += run_verdicts(result, paths[path_name])
        out[key] = verdicts
        if progress:
            bounded = sum(v["bounded"] for v in verdicts)
            print(
                f"{PROG}: {RUN_LABELS[key]}: {bounded} of {count} bounded "
                f"({time.perf_counter() - started:.1f} s)",
                flush=True,
            )
    return out


def with_standstill(trajectory: Trajectory, still_s: float) -> Trajectory:
    """``trajectory`` followed by ``still_s`` standing still at its last pose."""
    import numpy as np

    from hybrid_mt_control.trajectories import Trajectory

    n = int(round(still_s / trajectory.period_s))
    t = trajectory.time_s[-1] + trajectory.period_s * np.arange(1, n + 1)
    zero = np.zeros((n, 6))
    return Trajectory(
        name=f"{trajectory.name} + {still_s:g} s still",
        period_s=trajectory.period_s,
        time_s=np.concatenate([trajectory.time_s, t]),
        pose=np.concatenate([trajectory.pose, np.repeat(trajectory.pose[-1:], n, axis=0)]),
        rate=np.concatenate([trajectory.rate, zero]),
        accel=np.concatenate([trajectory.accel, zero]),
    )


def standstill_decay(
    gains: Gains, trajectory: Trajectory, delay_s: float, still_s: float = STANDSTILL_S
) -> dict:
    """The run over ``trajectory`` without the following-error HOLD, then ``still_s`` standing
    still: the largest error on the path and over the last 30 s of the standstill, position
    (mm) and orientation (rad), whether it ran through, and whether the error decayed (to
    :data:`DECAY_SHARE` of its peak, or to the scales' level :data:`DECAY_FLOOR`)."""
    import numpy as np

    from hybrid_mt_ga.closed_loop import MachineModel, fixed_allocator, simulate

    longer = with_standstill(trajectory, still_s)
    machine = MachineModel(
        command_delay_s=delay_s, runaway_position_mm=1e6, runaway_orientation_rad=1e6
    )
    result = simulate(longer, gains, machine, fixed_allocator(1, 1))
    error = result.tool_pose[0] - longer.pose
    on_path = np.arange(longer.n_samples) < trajectory.n_samples
    last = longer.time_s >= longer.time_s[-1] - LATE_WINDOW_S
    out: dict[str, Any] = {"ran_through": bool(result.diverged_at[0] < 0), "still_s": still_s}
    decays = out["ran_through"]
    for name, part, floor in (
        ("position", slice(0, 3), DECAY_FLOOR[0]),
        ("orientation", slice(3, 6), DECAY_FLOOR[1]),
    ):
        norm = np.linalg.norm(error[:, part], axis=-1)
        peak, final = float(np.nanmax(norm[on_path])), float(np.nanmax(norm[last]))
        out[f"{name}_peak"], out[f"{name}_final"] = peak, final
        decays = decays and final <= max(DECAY_SHARE * peak, floor)
    out["decays"] = bool(decays)
    return out


def investigate(gains: Gains, record: dict, paths: dict[str, PathWindows], model) -> dict:
    """What can be found about a set the certificate accepts whose runs are not all bounded,
    per failing run: the certificate with that path's tangents too; the run again with scales of
    :data:`FINE_SCALE_MM` (no quantisation to speak of); the limits the run met; and the run
    without the following-error HOLD and then standing still (:func:`standstill_decay`)."""
    from hybrid_mt_control.stability import certify
    from hybrid_mt_ga.closed_loop import MachineModel, fixed_allocator, simulate

    found: dict[str, Any] = {}
    for key, path_name, delay_s in RUNS:
        run = record["runs"][key]
        if run["bounded"]:
            continue
        path = paths[path_name]
        with_path = certify(gains, model, trajectory=path.trajectory, with_margins=False)
        fine = simulate(
            path.trajectory,
            gains,
            MachineModel(command_delay_s=delay_s, scale_resolution_mm=FINE_SCALE_MM),
            fixed_allocator(1, 1),
        )
        found[key] = {
            "path_tangents_proven": with_path.proven,
            "path_tangents_refusal": with_path.refusal,
            "path_tangents_worst_radius": with_path.worst_radius,
            "fine_scales": run_verdicts(fine, path)[0],
            "limits_met": run["stop_commands"] + run["soft_limit_stops"] > 0,
            "without_hold": standstill_decay(gains, path.trajectory, delay_s),
        }
    return found


def study(
    sets: int,
    seed: int,
    duration_scale: float = 1.0,
    second_family: str = "auto",
    batch: int = 100,
    progress: bool = True,
) -> dict:
    """The whole study (module docstring) as a JSON-ready record."""
    import numpy as np

    from hybrid_mt_control.machine import load_machine
    from hybrid_mt_control.stability import LoopModel

    model = LoopModel.from_config(load_machine())
    paths = study_paths(duration_scale)
    families = [("broad", draw_gains(np.random.default_rng(seed), sets, "broad"))]
    certificates = certify_sets(families[0][1], model)
    accepted_first = sum(c["proven"] for c in certificates)
    add_second = second_family == "always" or (
        second_family == "auto" and accepted_first < MIN_ACCEPTED_SHARE * sets
    )
    if add_second:
        narrow = draw_gains(np.random.default_rng([seed, 1]), sets, "narrow")
        families.append(("narrow", narrow))
        certificates += certify_sets(narrow, model)
    gains = _concatenate([g for _f, g in families])
    labels = [f for f, g in families for _ in range(g.batch_shape[0])]
    if progress:
        accepted = sum(c["proven"] for c in certificates)
        print(
            f"{PROG}: {len(labels)} sets ({', '.join(f for f, _g in families)}), "
            f"{accepted} accepted by the certificate",
            flush=True,
        )
    runs = simulate_runs(gains, paths, batch, progress)
    records = []
    for i, (family, certificate) in enumerate(zip(labels, certificates)):
        member = gains.member(i)
        records.append(
            {
                "index": i,
                "family": family,
                "gains": {k: getattr(member, k).tolist() for k in ("kc", "ke", "kv", "kp")},
                **certificate,
                "runs": {key: runs[key][i] for key, _p, _d in RUNS},
            }
        )
        records[-1]["all_bounded"] = all(r["bounded"] for r in records[-1]["runs"].values())
    for record in records:
        if record["proven"] and not record["all_bounded"]:
            record["investigation"] = investigate(
                gains.member(record["index"]), record, paths, model
            )
    return {
        "settings": {
            "sets": sets,
            "seed": seed,
            "duration_scale": duration_scale,
            "second_family": second_family,
            "second_family_added": add_second,
            "accepted_in_first_family": accepted_first,
            "families": {
                "broad": {**BROAD, "zero_probability": ZERO_PROBABILITY},
                "narrow": NARROW,
            },
            "ideal_kv": list(IDEAL_KV),
            "kv_factor": list(KV_FACTOR),
            "paths_s": {
                "bench_circle": CIRCLE_S * duration_scale,
                "multi_axis_tour": TOUR_S * duration_scale,
            },
            "early_window_s": [w * duration_scale for w in EARLY_WINDOW_S],
            "late_window_s": LATE_WINDOW_S * duration_scale,
            "growth_bound": GROWTH_BOUND,
            "mu": 1.0,
            "control_period_s": model.control_period_s,
            "slowest_plant_pole": list(slowest_plant_pole(model)),
        },
        "sets": records,
    }


def slowest_plant_pole(model) -> tuple[float, str]:
    """The slowest pole of the loop model's axis plants: its radius per control period and its
    axis."""
    import numpy as np

    return max(
        (float(np.max(np.abs(np.exp(np.roots(m.den) * model.control_period_s)))), m.name)
        for m in model.plants.axis_models
    )
