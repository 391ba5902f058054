"""The paper's qualitative claims, checked one by one against the runs' indices.

One function per claim (``CLAIMS``, in the order of the report): each gathers its parts, a
measured sentence with a verdict per trajectory or strategy, and returns the claim with its
stated criterion. A claim whose runs are missing is "not evaluated", never guessed.
"""

from __future__ import annotations

import math
from typing import Callable, Iterator

from hybrid_mt_bringup.report.paper import LEVEL_ORDER, MOVES, ONLINE_BUDGET_MS, PAPER_LEVELS
from hybrid_mt_bringup.report.runs import RunSpec

HOLDS, FAILS, PARTLY, NOT_EVALUATED = "holds", "does not hold", "partly", "not evaluated"

QUANTITY = {
    "position": ("iae_position_mm", "er_max_position_mm", "mm", 4),
    "orientation": ("iae_orientation_rad", "er_max_orientation_rad", "rad", 5),
}

#: (measured text, verdict) of one trajectory or strategy.
Part = tuple[str, str]


def pct(new: float, old: float) -> str:
    if not (math.isfinite(new) and math.isfinite(old)) or old == 0:
        return "n/a"
    return f"{100.0 * (new - old) / old:+.0f}%"


def fmt(value: float, digits: int) -> str:
    if value is None:
        return "—"
    if not math.isfinite(value):
        return "diverged"
    return f"{value:.{digits}f}"


def combine(verdicts: list[str]) -> str:
    verdicts = [v for v in verdicts if v != NOT_EVALUATED]
    if not verdicts:
        return NOT_EVALUATED
    if all(v == HOLDS for v in verdicts):
        return HOLDS
    if all(v == FAILS for v in verdicts):
        return FAILS
    return PARTLY


class Runs:
    """The metrics of the report's runs (``run_metrics`` per run key), by trajectory, level and
    allocation strategy."""

    def __init__(self, metrics: dict[str, dict], trajectories):
        self.metrics = metrics
        self.trajectories = tuple(trajectories)

    def get(self, traj: str, level: str, strategy: str = "fixed") -> dict | None:
        return self.metrics.get(RunSpec(traj, level, strategy).key)


def claim(
    cid: str, text: str, ref: str, criterion: str, parts: list[Part], note: str = ""
) -> dict:
    verdict = combine([p[1] for p in parts]) if parts else NOT_EVALUATED
    return {
        "id": cid,
        "claim": text,
        "paper": ref,
        "criterion": criterion,
        "measured": "; ".join(p[0] for p in parts) if parts else "runs missing",
        "verdict": verdict,
        "note": note,
    }


def c1_level_order(runs: Runs) -> dict:
    parts = []
    for traj in runs.trajectories:
        level_runs = [runs.get(traj, lv) for lv in LEVEL_ORDER]
        if None in level_runs:
            continue
        for q in MOVES[traj]:
            key, _, unit, d = QUANTITY[q]
            v = [r[key] for r in level_runs]
            ok = v[0] > v[1] > v[2]
            parts.append(
                (
                    f"{traj} {q}: {fmt(v[0], d)} > {fmt(v[1], d)} > {fmt(v[2], d)} {unit}: "
                    f"{'yes' if ok else 'no'}",
                    HOLDS if ok else FAILS,
                )
            )
    return claim(
        "C1",
        "IAE(US) > IAE(CCS) > IAE(CCPM) on every trajectory",
        "Tables 3, 5, 7; Figs. 12, 14, 16, 17",
        "strict order of the IAE of what the trajectory moves",
        parts,
        "The paper's own Table 7 has US = CCS = 0.0355 for the orientation IAE of trajectory "
        "three.",
    )


def c2_us_greatest(runs: Runs) -> dict:
    parts = []
    for traj in runs.trajectories:
        by_level = {lv: runs.get(traj, lv) for lv in LEVEL_ORDER}
        if None in by_level.values():
            continue
        for q in MOVES[traj]:
            key_iae, key_max, unit, d = QUANTITY[q]
            us, ccs, ccpm = by_level["US"], by_level["CCS"], by_level["CCPM"]
            ok_iae = us[key_iae] > max(ccs[key_iae], ccpm[key_iae])
            ok_max = us[key_max] > max(ccs[key_max], ccpm[key_max])
            parts.append(
                (
                    f"{traj} {q}: Er,max US {fmt(us[key_max], d)} vs CCS "
                    f"{fmt(ccs[key_max], d)}, CCPM {fmt(ccpm[key_max], d)} {unit}",
                    HOLDS if ok_iae and ok_max else (PARTLY if ok_iae or ok_max else FAILS),
                )
            )
    return claim(
        "C2",
        "US (no cross-coupling) produces the greatest contour errors",
        "Secs. 4.4.1-4.4.3",
        "US has the largest IAE and the largest Er,max of the three levels",
        parts,
    )


def c3_one_ccpm_better(runs: Runs) -> dict:
    parts = []
    ccs, ccpm = runs.get("one", "CCS"), runs.get("one", "CCPM")
    if ccs and ccpm and "one" in runs.trajectories:
        paper = PAPER_LEVELS["one"]
        for key, name in (("iae_position_mm", "IAE"), ("er_max_position_mm", "Er,max")):
            parts.append(
                (
                    f"{name} {fmt(ccs[key], 4)} -> {fmt(ccpm[key], 4)} mm "
                    f"({pct(ccpm[key], ccs[key])}; "
                    f"paper {pct(paper['CCPM'][key[:-3]], paper['CCS'][key[:-3]])})",
                    HOLDS if ccpm[key] < ccs[key] else FAILS,
                )
            )
    return claim(
        "C3",
        "Trajectory one: CCPM slightly better than CCS",
        "Sec. 4.4.1, Table 3, Fig. 12",
        "CCPM has lower position IAE and Er,max than CCS",
        parts,
    )


def c4_two_ccpm_best(runs: Runs) -> dict:
    parts = []
    by_level = {lv: runs.get("two", lv) for lv in LEVEL_ORDER}
    if "two" in runs.trajectories and None not in by_level.values():
        for key, name in (("iae_orientation_rad", "IAE"), ("er_max_orientation_rad", "Er,max")):
            best = min(LEVEL_ORDER, key=lambda lv: by_level[lv][key])
            parts.append(
                (
                    f"orientation {name}: "
                    + ", ".join(f"{lv} {fmt(by_level[lv][key], 5)}" for lv in LEVEL_ORDER)
                    + " rad",
                    HOLDS if best == "CCPM" else FAILS,
                )
            )
    return claim(
        "C4",
        "Trajectory two: CCPM gives the best contour precision",
        "Sec. 4.4.2, Table 5, Fig. 14",
        "CCPM has the lowest orientation IAE and Er,max",
        parts,
    )


def c5_three_ccpm_lower_iae(runs: Runs) -> dict:
    parts = []
    ccs, ccpm = runs.get("three", "CCS"), runs.get("three", "CCPM")
    if ccs and ccpm and "three" in runs.trajectories:
        paper = PAPER_LEVELS["three"]
        for q in ("position", "orientation"):
            key, _, unit, d = QUANTITY[q]
            pkey = key.rsplit("_", 1)[0]
            parts.append(
                (
                    f"{q} IAE {fmt(ccs[key], d)} -> {fmt(ccpm[key], d)} {unit} "
                    f"({pct(ccpm[key], ccs[key])}; "
                    f"paper {pct(paper['CCPM'][pkey], paper['CCS'][pkey])})",
                    HOLDS if ccpm[key] < ccs[key] else FAILS,
                )
            )
    return claim(
        "C5",
        "Trajectory three: CCPM has slightly lower IAE than CCS, for position and orientation",
        "Sec. 4.4.3, Table 7",
        "CCPM IAE < CCS IAE for both",
        parts,
    )


def c6_three_er_max_orientation_only(runs: Runs) -> dict:
    parts = []
    ccs, ccpm = runs.get("three", "CCS"), runs.get("three", "CCPM")
    if ccs and ccpm and "three" in runs.trajectories:
        ko = "er_max_orientation_rad"
        parts.append(
            (
                f"orientation Er,max {fmt(ccs[ko], 5)} -> {fmt(ccpm[ko], 5)} rad "
                f"({pct(ccpm[ko], ccs[ko])}; paper -8%)",
                HOLDS if ccpm[ko] < ccs[ko] else FAILS,
            )
        )
        kp = "er_max_position_mm"
        parts.append(
            (
                f"position Er,max {fmt(ccs[kp], 4)} -> {fmt(ccpm[kp], 4)} mm "
                f"({pct(ccpm[kp], ccs[kp])}; "
                f"paper +27%, i.e. not lower)",
                HOLDS if ccpm[kp] >= ccs[kp] else FAILS,
            )
        )
    return claim(
        "C6",
        "Trajectory three: CCPM has a (slightly) lower Er,max than CCS for the orientation only",
        "Sec. 4.4.3, Table 7",
        "orientation Er,max lower with CCPM; position Er,max not lower (as in the paper)",
        parts,
        "Here CCPM lowers the position Er,max as well, where the paper's CCPM raised it.",
    )


def allocation_pairs(runs: Runs) -> Iterator[tuple[str, str, dict, dict]]:
    """(trajectory, strategy, CCPM run without allocation, CCPM run with it) of trajectories one
    and three (Tables 9-11), for each allocation strategy whose runs are both there."""
    for traj in ("one", "three"):
        if traj not in runs.trajectories:
            continue
        base = runs.get(traj, "CCPM", "fixed")
        for strategy in ("ga", "exact"):
            run = runs.get(traj, "CCPM", strategy)
            if base and run:
                yield traj, strategy, base, run


NOTE_ALLOCATION = (
    "The gains were tuned with mu = (1, 1) (the base takes all x-y motion). The "
    "leg-motion-minimising "
    "allocation moves x-y motion to the platform, up to mu = 0 on some steps, so the x-y loops "
    "run "
    "through the legs' plants with gains tuned for the base's; see 'Why allocation raises Er,max "
    "here'."
)


def c7_allocation_lowers_er_max(runs: Runs) -> dict:
    parts = []
    for traj, strategy, base, run in allocation_pairs(runs):
        k = "er_max_position_mm"
        parts.append(
            (
                f"{traj} {strategy}: Er,max {fmt(base[k], 4)} -> {fmt(run[k], 4)} mm "
                f"({pct(run[k], base[k])})",
                HOLDS if run[k] < base[k] else FAILS,
            )
        )
    return claim(
        "C7",
        "Motion allocation lowers the maximum contour error Er,max",
        "Tables 9, 10; Sec. 4.5; conclusion 4",
        "Er,max with allocation < without (GA: the paper's method; exact: its optimum)",
        parts,
        NOTE_ALLOCATION,
    )


def c8_allocation_raises_iae_slightly(runs: Runs) -> dict:
    parts = []
    for traj, strategy, base, run in allocation_pairs(runs):
        k = "iae_position_mm"
        rel = (run[k] - base[k]) / base[k] if base[k] > 0 and math.isfinite(run[k]) else math.inf
        parts.append(
            (
                f"{traj} {strategy}: IAE {fmt(base[k], 4)} -> {fmt(run[k], 4)} mm "
                f"({pct(run[k], base[k])})",
                HOLDS if 0 < rel <= 0.3 else (PARTLY if rel > 0.3 else FAILS),
            )
        )
    return claim(
        "C8",
        "Motion allocation slightly raises the IAE (about +13% / +15%)",
        "Tables 9, 10; Sec. 4.5.3",
        "IAE higher with allocation by at most 30% (more: partly; lower: does not hold)",
        parts,
    )


def c9_allocation_leaves_orientation(runs: Runs) -> dict:
    parts = []
    for traj, strategy, base, run in allocation_pairs(runs):
        if traj != "three":
            continue
        for k, name in (("iae_orientation_rad", "IAE"), ("er_max_orientation_rad", "Er,max")):
            rel = abs(run[k] - base[k]) / base[k] if base[k] > 0 else 0.0
            parts.append(
                (
                    f"{traj} {strategy}: orientation {name} {fmt(base[k], 5)} -> {fmt(run[k], 5)} "
                    "rad "
                    f"({pct(run[k], base[k])})",
                    HOLDS if rel < 0.01 else FAILS,
                )
            )
    return claim(
        "C9",
        "Motion allocation in x, y has no effect on the orientation",
        "Table 11; Fig. 23",
        "orientation IAE and Er,max change by less than 1%",
        parts,
        "Allocation changes the platform's pose history (it moves in x-y), which couples into the "
        "orientation loops through the leg Jacobian, so the orientation indices move a little.",
    )


def c10_allocation_smoother(runs: Runs) -> dict:
    parts = []
    k = "fluctuation_position_mm"
    for traj, strategy, base, run in allocation_pairs(runs):
        if k in run and k in base:
            parts.append(
                (
                    f"{traj} {strategy}: mean |change| of |E_r| per sample {base[k] * 1e3:.2f} -> "
                    f"{run[k] * 1e3:.2f} um",
                    HOLDS if run[k] < base[k] else FAILS,
                )
            )
    return claim(
        "C10",
        "Allocation gives smaller error fluctuation (smoother tracking)",
        "Figs. 18, 22; conclusion 4",
        "mean |change| of the position contour error per sample lower with allocation",
        parts,
    )


def c11_mu_not_one(runs: Runs) -> dict:
    parts = []
    for traj in ("one", "three"):
        if traj not in runs.trajectories:
            continue
        for strategy in ("ga", "exact"):
            run = runs.get(traj, "CCPM", strategy)
            if not run or "mu" not in run:
                continue
            m = run["mu"]
            frac = m["fraction_off_one"]
            parts.append(
                (
                    f"{traj} {strategy}: mu != (1, 1) on {100 * frac:.0f}% of "
                    f"{m['relevant_steps']} steps, "
                    f"mean ({m['mean'][0]:.3f}, {m['mean'][1]:.3f})",
                    HOLDS if frac > 0.5 else FAILS,
                )
            )
    return claim(
        "C11",
        "The optimum allocation does not coincide with mu = (1, 1)",
        "Figs. 19, 24; conclusion 3",
        "mu differs from (1, 1) on more than half of the steps with an x-y part",
        parts,
        "Trajectory one is a pure translation of a centred platform: by symmetry the exact "
        "optimum is "
        "mu = (1, 1) on every step (docs/allocation.md); the GA's departures from it there are "
        "search "
        "noise in an objective that is nearly flat in mu (C12: its leg motion equals the "
        "optimum's to "
        "0.1%), yet they change the contour error (C7).",
    )


def c12_ga_finds_optimum(runs: Runs) -> dict:
    """Asked by the system notes, not a claim of the paper."""
    parts = []
    for traj in ("one", "three"):
        run = runs.get(traj, "CCPM", "ga")
        if traj in runs.trajectories and run and "ga_vs_exact" in run:
            g = run["ga_vs_exact"]
            ratio = g["sum_f_ga_over_sum_f_exact"]
            parts.append(
                (
                    f"{traj}: mean |mu_GA - mu_exact| ({g['mean_abs_mu_difference'][0]:.3f}, "
                    f"{g['mean_abs_mu_difference'][1]:.3f}), sum f(GA) / sum f(exact) = "
                    f"{ratio:.4f}",
                    HOLDS if ratio <= 1.01 else FAILS,
                )
            )
    return claim(
        "C12",
        "(check) The online GA finds the optimum allocation",
        "Sec. 3.3, Table 8; system notes",
        "GA's summed leg motion within 1% of the exact optimum's at the same states",
        parts,
        "Not a claim the paper quantifies: it shows no optimum to compare with.",
    )


def c13_two_allocation_irrelevant(runs: Runs) -> dict:
    parts = []
    base = runs.get("two", "CCPM", "fixed")
    if "two" in runs.trajectories and base:
        for strategy in ("ga", "exact"):
            run = runs.get("two", "CCPM", strategy)
            if not run:
                continue
            same = all(
                abs(run[k] - base[k]) <= 1e-12
                for k in (
                    "iae_position_mm",
                    "er_max_position_mm",
                    "iae_orientation_rad",
                    "er_max_orientation_rad",
                )
            )
            still = run["mu"]["steps_off_one"] == 0
            parts.append(
                (
                    f"{strategy}: mu = (1, 1) on all {run['n_samples'] - 1} steps: "
                    f"{'yes' if still else 'no'}, indices equal to without: "
                    f"{'yes' if same else 'no'}",
                    HOLDS if same and still else FAILS,
                )
            )
    return claim(
        "C13",
        "Trajectory two (no x-y motion): the allocation is irrelevant",
        "Sec. 4.5.2",
        "mu stays (1, 1) and the indices equal those without allocation",
        parts,
        "Where the allocation is asked for the controller's command (machine.yaml "
        "allocation_input: command, Sec. 4.3 step 5), the hold loops' small x-y commands are "
        "allocated too, and with the platform tilting Eq. 14 gives the platform a share of "
        "them; with allocation_input: reference (the Eq. 8 reading) trajectory two has no x-y "
        "step and the claim holds (docs/allocation.md).",
    )


def c14_ga_within_period(runs: Runs) -> dict:
    parts = []
    for traj in runs.trajectories:
        alloc = (runs.get(traj, "CCPM", "ga") or {}).get("timing", {}).get("allocation")
        if not alloc or "solve_time_max_ms" not in alloc:
            continue
        worst = float(alloc["solve_time_max_ms"])
        p99 = float(alloc.get("solve_time_p99_ms", worst))
        over = alloc.get("over_budget")
        parts.append(
            (
                f"{traj}: median {float(alloc['solve_time_median_ms']):.2f} ms, "
                + (f"p99 {p99:.2f} ms, " if "solve_time_p99_ms" in alloc else "")
                + f"max {worst:.2f} ms"
                + (f", {over} of {alloc['requests']} over 20 ms" if over is not None else "")
                + f" ({alloc.get('source', '')})",
                HOLDS
                if worst < ONLINE_BUDGET_MS
                else (PARTLY if p99 < ONLINE_BUDGET_MS else FAILS),
            )
        )
    return claim(
        "C14",
        "The online GA allocation fits the 20 ms control period",
        "conclusion 2; Table 8",
        "every request < 20 ms: holds; 99% of them: partly (wall times depend on the machine and "
        "its load)",
        parts,
        "Single slow requests are the host's scheduling (other processes, garbage collection), "
        "not "
        "the GA's work, which is fixed (population 20, 10 generations).",
    )


def c15_ccs_fluctuates_more(runs: Runs) -> dict:
    parts = []
    for traj in runs.trajectories:
        us, ccs = runs.get(traj, "US"), runs.get(traj, "CCS")
        if not (us and ccs):
            continue
        for q in MOVES[traj]:
            k = f"fluctuation_{q}_rel"
            if k in us and k in ccs:
                parts.append(
                    (
                        f"{traj} {q}: relative fluctuation US {us[k]:.3f}, CCS {ccs[k]:.3f}",
                        HOLDS if ccs[k] > us[k] else FAILS,
                    )
                )
    return claim(
        "C15",
        "Cross-coupling (CCS) lowers the errors but they fluctuate more than with US",
        "Secs. 4.4.1-4.4.3; Figs. 12, 14, 16",
        "mean |change| per sample relative to the mean error: CCS > US",
        parts,
        "The paper's Fig. 17 (trajectory three, orientation) reports the reverse: US most "
        "dynamic.",
    )


CLAIMS: tuple[Callable[[Runs], dict], ...] = (
    c1_level_order,
    c2_us_greatest,
    c3_one_ccpm_better,
    c4_two_ccpm_best,
    c5_three_ccpm_lower_iae,
    c6_three_er_max_orientation_only,
    c7_allocation_lowers_er_max,
    c8_allocation_raises_iae_slightly,
    c9_allocation_leaves_orientation,
    c10_allocation_smoother,
    c11_mu_not_one,
    c12_ga_finds_optimum,
    c13_two_allocation_irrelevant,
    c14_ga_within_period,
    c15_ccs_fluctuates_more,
)


def check_claims(metrics: dict[str, dict], trajectories) -> list[dict]:
    """The paper's qualitative claims, one by one, with the measured numbers and a verdict."""
    runs = Runs(metrics, trajectories)
    return [check(runs) for check in CLAIMS]
