"""`ros2 run hybrid_mt_ga stability_study`: the stability certificate against long simulations.

Random gain sets (a fixed seed) are each certified (``hybrid_mt_control.stability.certify``,
no path, no classical margins) and run in the nonlinear simulator over long paths at mu = 1:
the bench's circle (125 s) and the multi-axis tour (150 s) of ``hybrid_mt_control.long_paths``,
each with commands on time and one 10 ms simulation step late. A run is *bounded* when it
neither diverged nor held and its tool error |P_f - P_a| does not grow: the maximum over the
last 30 s is at most 1.5 times the maximum over seconds 10-40, for the position (mm) and the
orientation (rad) separately. The confusion table crosses the certificate (accepts, refuses)
with the runs (all bounded, some not); a set the certificate accepts whose runs are not all
bounded is listed with what was found about it (its path's tangents certified, the run again
with finer scales, the limits it met, the run without the following-error HOLD and then
standing still: does the error decay?).

    python -m hybrid_mt_ga.stability_study [--sets 300] [--seed 1]
        [--output-dir out/stability_study] [--duration-scale 1]

Writes results.json (per set: family, gains, proven, refusal, worst radii; per run: bounded,
diverged_at (sample), reason, the error maxima, the limits met; the investigation of a set
accepted but not bounded) and confusion.md.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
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


def _table(records: list[dict], bounded_of) -> list[str]:
    cells = {(p, b): 0 for p in (True, False) for b in (True, False)}
    for record in records:
        cells[(record["proven"], bounded_of(record))] += 1
    rows = [
        "| certificate | all bounded | some not bounded | total |",
        "|---|---:|---:|---:|",
    ]
    for proven, label in ((True, "accepts"), (False, "refuses")):
        yes, no = cells[(proven, True)], cells[(proven, False)]
        rows.append(f"| {label} | {yes} | {no} | {yes + no} |")
    yes = cells[(True, True)] + cells[(False, True)]
    no = cells[(True, False)] + cells[(False, False)]
    rows.append(f"| total | {yes} | {no} | {yes + no} |")
    return rows


def _refusal_kind(refusal: str) -> str:
    parts = refusal.split(": ")
    return parts[1] if len(parts) > 1 else refusal


def confusion_markdown(record: dict, wall_s: float | None = None, command: str = "") -> str:
    """confusion.md of a study record."""
    settings, records = record["settings"], record["sets"]
    lines = [
        "# The stability certificate against long simulations",
        "",
        "Generated by `hybrid_mt_ga.stability_study` (module docstring: the method).",
        "",
    ]
    if command:
        lines += [f"Command: `{command}`" + (f", wall time {wall_s:.0f} s." if wall_s else ".")]
        lines.append("")
    families = ["broad"] + (["narrow"] if settings["second_family_added"] else [])
    counts = {f: sum(r["family"] == f for r in records) for f in families}
    broad = settings["families"]["broad"]
    lines += [
        f"Gain sets: {len(records)}, seed {settings['seed']}, mu = 1, paths "
        f"bench_circle {settings['paths_s']['bench_circle']:g} s and multi_axis_tour "
        f"{settings['paths_s']['multi_axis_tour']:g} s, each on time and one 10 ms step late.",
        "",
        f"* broad ({counts['broad']} sets): kc log-uniform in [{broad['kc'][0]:g}, "
        f"{broad['kc'][1]:g}] per axis; kp zero (whole set) with probability "
        f"{broad['zero_probability']:g}, else log-uniform "
        f"[{broad['kp'][0]:g}, {broad['kp'][1]:g}]; "
        f"ke zero with probability {broad['zero_probability']:g}, else log-uniform "
        f"[{broad['ke'][0]:g}, {broad['ke'][1]:g}]; kv the ideal feed-forward "
        f"{settings['ideal_kv']} times U({settings['kv_factor'][0]:g}, "
        f"{settings['kv_factor'][1]:g}). The certificate accepted "
        f"{settings['accepted_in_first_family']} of them.",
    ]
    if settings["second_family_added"]:
        narrow = settings["families"]["narrow"]
        lines.append(
            f"* narrow ({counts['narrow']} sets), added because the broad family had fewer than "
            f"{MIN_ACCEPTED_SHARE:.0%} accepted sets"
            + (" (or asked for)" if settings["second_family"] == "always" else "")
            + f": kc log-uniform in [{narrow['kc'][0]:g}, {narrow['kc'][1]:g}], kp log-uniform "
            f"in [{narrow['kp'][0]:g}, {narrow['kp'][1]:g}], ke uniform in "
            f"[{narrow['ke'][0]:g}, {narrow['ke'][1]:g}], kv as above."
        )
    early, late = settings["early_window_s"], settings["late_window_s"]
    lines += [
        "",
        f"A run is bounded when it neither diverged nor held and its largest tool error "
        f"|P_f - P_a| over the last {late:g} s is at most {settings['growth_bound']:g} times the "
        f"largest over {early[0]:g}-{early[1]:g} s, position (mm) and orientation (rad) judged "
        "separately.",
        "",
        "## All four runs",
        "",
        *_table(records, lambda r: r["all_bounded"]),
        "",
    ]
    for family in families if len(families) > 1 else []:
        lines += [f"Family {family}:", ""]
        lines += _table([r for r in records if r["family"] == family], lambda r: r["all_bounded"])
        lines.append("")
    lines += ["## Per run", ""]
    for key, _path, _delay in RUNS:
        lines += [f"{RUN_LABELS[key]}:", ""]
        lines += _table(records, lambda r, key=key: r["runs"][key]["bounded"])
        lines.append("")
    # Why the refused sets are refused, and how their runs went.
    lines += [
        "## Refused sets by the certificate's reason",
        "",
        "| reason | sets | all runs bounded | some run diverged or held | some run grows | "
        "limits met in some run |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    kinds: dict[str, list[dict]] = {}
    for r in records:
        if not r["proven"]:
            kinds.setdefault(_refusal_kind(r["refusal"]), []).append(r)
    for kind, members in sorted(kinds.items(), key=lambda kv: -len(kv[1])):
        diverged = sum(any(v["diverged_at"] >= 0 for v in r["runs"].values()) for r in members)
        grows = sum(
            any(v["diverged_at"] < 0 and v["grows"] for v in r["runs"].values()) for r in members
        )
        bounded = sum(r["all_bounded"] for r in members)
        limits = sum(_limits_met(r) for r in members)
        lines.append(f"| {kind} | {len(members)} | {bounded} | {diverged} | {grows} | {limits} |")
    lines.append("")
    lines += _mu1_section(records, settings["control_period_s"])
    lines += _flagged_section(records)
    # How far from the bound the accepted sets' bounded runs stayed.
    accepted = [r for r in records if r["proven"] and r["all_bounded"]]
    if accepted:
        worst_p = max(
            (v["growth_position"] or 0.0, k, r["index"])
            for r in accepted
            for k, v in r["runs"].items()
        )
        worst_o = max(
            (v["growth_orientation"] or 0.0, k, r["index"])
            for r in accepted
            for k, v in r["runs"].items()
        )
        lines += [
            "## Margin of the accepted sets",
            "",
            "Largest late/early ratio over the runs of the accepted sets that stayed bounded: "
            "position "
            f"{worst_p[0]:.3f} (set {worst_p[2]}, {RUN_LABELS[worst_p[1]]}), orientation "
            f"{worst_o[0]:.3f} (set {worst_o[2]}, {RUN_LABELS[worst_o[1]]}); the bound is "
            f"{settings['growth_bound']:g}.",
            "",
            *_radius_floor(records, settings),
        ]
    return "\n".join(lines)


def _mu1_section(records: list[dict], period_s: float) -> list[str]:
    """The refused sets split by whether they are unstable at mu = 1, the runs' allocation."""
    import math

    refused = [r for r in records if not r["proven"]]
    if not refused:
        return []
    lines = [
        "The runs are at mu = 1 only; the certificate also covers mu 0.5 and 0 and asks a gain "
        "margin of 2. The refused sets by their worst radius at mu = 1 as they are (on time "
        "and one step late):",
        "",
        "| refused sets | sets | all runs bounded | some not bounded |",
        "|---|---:|---:|---:|",
    ]
    groups = (
        ("unstable at mu = 1 (radius >= 1)", [r for r in refused if r["worst_radius_mu1"] >= 1]),
        (
            "stable at mu = 1 (refused for mu 0.5 or 0, or by the gain margin)",
            [r for r in refused if r["worst_radius_mu1"] < 1],
        ),
    )
    for label, members in groups:
        bounded = sum(r["all_bounded"] for r in members)
        lines.append(f"| {label} | {len(members)} | {bounded} | {len(members) - bounded} |")
    unstable_bounded = [r for r in groups[0][1] if r["all_bounded"]]
    limited = [r for r in unstable_bounded if _limits_met(r)]
    slow = [r for r in unstable_bounded if not _limits_met(r)]
    lines.append("")
    if unstable_bounded:
        lines += [
            f"Of the {len(unstable_bounded)} sets unstable at mu = 1 whose runs all stayed "
            f"bounded, {len(limited)} met the splitter's per-period command limit or the "
            "driver's soft limits in some run: the limits hold the growing error in a bounded "
            "oscillation (a stop is sent instead of the command), which the growth check "
            "counts as bounded.",
            "",
        ]
    if slow:
        times = sorted(period_s / math.log(r["worst_radius_mu1"]) for r in slow)
        where: dict[str, int] = {}
        for r in slow:
            name = r["worst_configuration_mu1"].split(",")[0]
            where[name] = where.get(name, 0) + 1
        lines += [
            f"The other {len(slow)} grow by e in {times[0]:.3g} to {times[-1]:.3g} s "
            f"(T / ln r at mu = 1; median {times[len(times) // 2]:.3g} s): too slowly, or from "
            "too small a start (the 1 um scales), to show within the runs, or in a "
            "configuration (tangent) the paths do not hold for long. Their worst configuration "
            "at mu = 1: "
            + ", ".join(f"{n} {k}" for n, k in sorted(where.items(), key=lambda nk: -nk[1]))
            + ".",
            "",
        ]
    return lines


def _limits_met(record: dict) -> bool:
    return any(v["stop_commands"] + v["soft_limit_stops"] > 0 for v in record["runs"].values())


def slowest_plant_pole(model) -> tuple[float, str]:
    """The slowest pole of the loop model's axis plants: its radius per control period and its
    axis."""
    import numpy as np

    return max(
        (float(np.max(np.abs(np.exp(np.roots(m.den) * model.control_period_s)))), m.name)
        for m in model.plants.axis_models
    )


def _flagged_section(records: list[dict]) -> list[str]:
    """The sets the certificate accepts whose runs are not all bounded, with what was found."""
    lines = ["## Accepted by the certificate but not bounded", ""]
    flagged = [r for r in records if r["proven"] and not r["all_bounded"]]
    if not flagged:
        return lines + [
            "None: every set the certificate accepts stays bounded in all four runs.",
            "",
        ]
    found = [(r, key, f) for r in flagged for key, f in r.get("investigation", {}).items()]
    held = sum(r["runs"][k]["diverged_at"] >= 0 for r, k, _f in found)
    tangents = sum(f["path_tangents_proven"] for _r, _k, f in found)
    fine = sum(not f["fine_scales"]["bounded"] for _r, _k, f in found)
    limits = sum(f["limits_met"] for _r, _k, f in found)
    through = sum(f["without_hold"]["ran_through"] for _r, _k, f in found)
    decays = sum(f["without_hold"]["decays"] for _r, _k, f in found)
    still = found[0][2]["without_hold"]["still_s"] if found else STANDSTILL_S
    lines += [
        f"{len(flagged)} sets, {len(found)} runs: {held} held (the controller's following-error "
        f"HOLD, {_hold_limits()}), {len(found) - held} grew by more than the bound. What was "
        "found, per run:",
        "",
        f"* the certificate with the path's own tangents too: proven in {tangents} of "
        f"{len(found)} (a frozen tangent of the path does not explain it);",
        f"* the run again with {FINE_SCALE_MM:g} mm scales: still not bounded in {fine} of "
        f"{len(found)} (quantisation does not explain it);",
        f"* limits met (splitter stops, driver soft limits): {limits} of {len(found)};",
        f"* the run without the HOLD, then {still:g} s standing still: ran through in "
        f"{through} of {len(found)}, and the error decayed (to {DECAY_SHARE:.0%} of its peak or "
        f"the scales' level, {DECAY_FLOOR[0]:g} mm / {DECAY_FLOOR[1]:g} rad) in {decays} of "
        f"{len(found)}: the loop is stable, as certified; its error is large and slow.",
        "",
        "| set | run | what happened | peak error without HOLD (mm, rad) | after standing "
        "still (mm, rad) | decays |",
        "|---:|---|---|---|---|---|",
    ]
    for r, key, f in found:
        run, free = r["runs"][key], f["without_hold"]
        what = (
            f"held at {run['diverged_at_s']:g} s"
            if run["diverged_at"] >= 0
            else f"{' and '.join(run['grows'])} grows, late/early "
            f"{_ratio(run['growth_position'])} / {_ratio(run['growth_orientation'])}"
        )
        lines.append(
            f"| {r['index']} | {RUN_LABELS[key]} | {what} | {free['position_peak']:.3g}, "
            f"{free['orientation_peak']:.3g} | {free['position_final']:.2g}, "
            f"{free['orientation_final']:.2g} | {'yes' if free['decays'] else 'no'} |"
        )
    lines += [
        "",
        "Their gains (x y z alpha beta gamma; kv as a share of the ideal feed-forward) and the "
        "worst radius per control period of the certificate:",
        "",
        "| set | kc | kp | ke | kv / ideal | worst radius |",
        "|---:|---|---|---|---|---:|",
    ]
    for r in flagged:
        g = r["gains"]
        share = [v / i for v, i in zip(g["kv"], IDEAL_KV)]
        lines.append(
            f"| {r['index']} | {_row(g['kc'])} | {_row(g['kp'])} | {_row(g['ke'])} | "
            f"{_row(share)} | {r['worst_radius']:.5f} |"
        )
    return lines


def _hold_limits() -> str:
    from hybrid_mt_control.machine import load_machine

    machine = load_machine()
    return (
        f"|P_f - P_a| beyond {machine.max_following_error_mm:g} mm or "
        f"{machine.max_following_error_rad:g} rad"
    )


def _radius_floor(records: list[dict], settings: dict) -> list[str]:
    """A remark when the accepted sets' worst radius is the slowest plant pole's."""
    import math

    accepted = [r["worst_radius"] for r in records if r["proven"]]
    (plant, axis), period = settings["slowest_plant_pole"], settings["control_period_s"]
    if not accepted or abs(min(accepted) - plant) > 1e-6:
        return []
    return [
        f"Every accepted set's worst radius is at least {min(accepted):.6f}, the slowest pole "
        f"of the plants ({axis}, e-folding {-period / math.log(plant):.0f} s) as a radius "
        "per period: at mu = 0 the base gets no command, so no gain moves it, and the worst "
        "radius cannot tell a set with hardly any feedback on an axis from a well-damped one.",
        "",
    ]


def _row(values) -> str:
    return " ".join(f"{v:.2g}" for v in values)


def _ratio(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.3f}"


#: Run fields left out of results.json: they follow from the others (the time of a sample, the
#: late/early ratios).
_DERIVED_RUN_FIELDS = ("diverged_at_s", "growth_position", "growth_orientation")


def results_json(record: dict) -> str:
    """The record as JSON, floats to 6 significant digits, one gain set a line, without the
    derived run fields."""
    rounded = _sig(record)
    sets = rounded.pop("sets")
    for s in sets:
        for run in s["runs"].values():
            for name in _DERIVED_RUN_FIELDS:
                run.pop(name, None)
    head = json.dumps(rounded, indent=1)[:-2]  # without the closing "\n}"
    body = ",\n".join("  " + json.dumps(s, separators=(",", ":")) for s in sets)
    return f'{head},\n "sets": [\n{body}\n ]\n}}\n'


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--sets", type=int, default=300, help="random gain sets per family")
    parser.add_argument("--seed", type=int, default=1, help="seed of the random draw")
    parser.add_argument(
        "--output-dir",
        type=Path,
        default=Path("out/stability_study"),
        help="folder for results.json and confusion.md",
    )
    parser.add_argument(
        "--duration-scale",
        type=float,
        default=1.0,
        help="scale the paths' lengths (125 s, 150 s) and the windows compared (a quick check)",
    )
    parser.add_argument(
        "--second-family",
        choices=("auto", "always", "never"),
        default="auto",
        help="add the narrow family: when the broad one has fewer than 20%% accepted sets, "
        "always or never",
    )
    parser.add_argument(
        "--batch", type=int, default=100, help="gain sets per simulator call (memory)"
    )
    return parser


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    for name, value, ok in (
        ("--sets", args.sets, args.sets >= 1),
        ("--batch", args.batch, args.batch >= 1),
        ("--duration-scale", args.duration_scale, 0.01 <= args.duration_scale <= 100.0),
    ):
        if not ok:
            print(f"{PROG}: {name} out of range: {value}", file=sys.stderr)
            return 2
    started = time.perf_counter()
    record = study(args.sets, args.seed, args.duration_scale, args.second_family, args.batch)
    wall_s = time.perf_counter() - started
    command = "python -m hybrid_mt_ga.stability_study " + " ".join(
        sys.argv[1:] if argv is None else list(argv)
    )
    record["wall_time_s"] = wall_s
    record["command"] = command.strip()
    args.output_dir.mkdir(parents=True, exist_ok=True)
    (args.output_dir / "results.json").write_text(results_json(record))
    (args.output_dir / "confusion.md").write_text(
        confusion_markdown(record, wall_s, record["command"])
    )
    flagged = sum(r["proven"] and not r["all_bounded"] for r in record["sets"])
    print(
        f"{PROG}: wrote {args.output_dir}/results.json and confusion.md ({wall_s:.0f} s); "
        f"accepted but not bounded: {flagged}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
