"""Figures of the report, in the manner of the paper's Figs. 12, 14, 16-26 (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hybrid_mt_bringup.report.paper import (
    LEVEL_ORDER,
    MOVES,
    NEGLIGIBLE,
    STRATEGY_ORDER,
    STRATEGY_SHORT,
)
from hybrid_mt_bringup.report.runs import RunData, RunSpec

LEVEL_COLOR = {"US": "tab:red", "CCS": "tab:blue", "CCPM": "tab:green"}
STRATEGY_COLOR = {"fixed": "tab:green", "ga": "tab:orange", "exact": "tab:purple"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _significant(run: RunData, quantity: str, threshold: float = NEGLIGIBLE) -> bool:
    series = run.eps_position if quantity == "position" else run.eps_orientation
    return bool(series.size and np.max(series) > threshold)


def _quantities(traj: str, runs: list) -> list[str]:
    """What a figure shows: what the trajectory moves, plus a quantity it holds still whose error
    is
    not round-off in every run (trajectory two's position stands still but has a real error)."""
    return [
        q
        for q in ("position", "orientation")
        if q in MOVES[traj] or (runs and all(_significant(r, q, 1e-6) for r in runs))
    ]


def _unit(quantity: str) -> str:
    return "mm" if quantity == "position" else "mrad"


def figure_levels(traj: str, runs: dict, path: Path) -> Path | None:
    plt = _plt()
    level_runs = [runs.get(RunSpec(traj, lv, "fixed").key) for lv in LEVEL_ORDER]
    level_runs = [r for r in level_runs if r is not None]
    if not level_runs:
        return None
    quantities = _quantities(traj, level_runs)
    fig, axes = plt.subplots(len(quantities), 1, figsize=(9, 3.4 * len(quantities)), squeeze=False)
    figs = {
        "one": {"position": "Fig. 12"},
        "two": {"orientation": "Fig. 14"},
        "three": {"position": "Fig. 16", "orientation": "Fig. 17"},
    }
    for ax, q in zip(axes[:, 0], quantities):
        for run in level_runs:
            series = run.eps_position if q == "position" else run.eps_orientation * 1e3
            ax.plot(
                run.time_s,
                series,
                color=LEVEL_COLOR[run.spec.level],
                lw=1.0,
                label=f"{run.spec.level} (IAE {np.mean(series):.4g} {_unit(q)}, "
                f"Er,max {np.max(series):.4g} {_unit(q)})",
            )
        ref = figs[traj].get(q, "not in the paper: this trajectory holds it still")
        ax.set_title(f"Trajectory {traj}: {q} contour error by control level ({ref})")
        ax.set_xlabel("time t (s)")
        ax.set_ylabel("|E_r| (mm)" if q == "position" else "|E_or| (mrad)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_allocation_errors(traj: str, runs: dict, path: Path) -> Path | None:
    plt = _plt()
    alloc = [runs.get(RunSpec(traj, "CCPM", s).key) for s in STRATEGY_ORDER]
    alloc = [r for r in alloc if r is not None]
    if len(alloc) < 2:
        return None
    quantities = _quantities(traj, alloc)
    fig, axes = plt.subplots(
        len(quantities),
        len(alloc),
        figsize=(4.2 * len(alloc), 3.2 * len(quantities)),
        squeeze=False,
        sharey="row",
    )
    refs = {
        "one": "Fig. 18",
        "two": "no x-y motion: allocation irrelevant",
        "three": "Figs. 22, 23",
    }
    for i, q in enumerate(quantities):
        for j, run in enumerate(alloc):
            ax = axes[i, j]
            series = run.eps_position if q == "position" else run.eps_orientation * 1e3
            ax.plot(
                run.time_s,
                series,
                color=STRATEGY_COLOR[run.spec.strategy],
                lw=0.9,
                label=f"IAE {np.mean(series):.4g} {_unit(q)}, Er,max {np.max(series):.4g} "
                f"{_unit(q)}",
            )
            ax.set_title(f"{STRATEGY_SHORT[run.spec.strategy]}", fontsize=9)
            ax.set_xlabel("time t (s)")
            if j == 0:
                ax.set_ylabel(
                    ("position |E_r| (mm)" if q == "position" else "orientation |E_or| (mrad)")
                )
            ax.grid(True, alpha=0.3)
            ax.legend(loc="upper left", fontsize=8)
    fig.suptitle(
        f"Trajectory {traj}, CCPM: contour errors without and with motion allocation "
        f"({refs[traj]})"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_mu(traj: str, runs: dict, path: Path) -> Path | None:
    plt = _plt()
    alloc = [runs.get(RunSpec(traj, "CCPM", s).key) for s in ("ga", "exact")]
    alloc = [r for r in alloc if r is not None]
    if not alloc:
        return None
    fig, axes = plt.subplots(2, 1, figsize=(11.5, 6), sharex=True)
    refs = {"one": "Fig. 19", "two": "no x-y motion", "three": "Fig. 24"}
    for k, (ax, name) in enumerate(zip(axes, ("mu_x", "mu_y"))):
        for run in alloc:
            t = run.time_s[: len(run.mu)]
            style = dict(marker=".", ms=2.5, lw=0.0) if run.spec.strategy == "ga" else dict(lw=1.2)
            ax.plot(
                t,
                run.mu[:, k],
                color=STRATEGY_COLOR[run.spec.strategy],
                label=f"{STRATEGY_SHORT[run.spec.strategy]} (mean {run.mu[:, k].mean():.3f})",
                **style,
            )
        ax.axhline(1.0, color="0.4", ls="--", lw=0.8, label="without allocation (mu = 1)")
        ax.set_ylim(-0.05, 1.1)
        ax.set_ylabel(f"{name} (base share of the {name[-1]} step, 1)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8)
    axes[0].set_title(
        f"Trajectory {traj}: on-line motion allocation mu_x(t), mu_y(t) ({refs[traj]})"
    )
    axes[1].set_xlabel("time t (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_spatial(traj: str, runs: dict, path: Path) -> Path | None:
    plt = _plt()
    alloc = [runs.get(RunSpec(traj, "CCPM", s).key) for s in STRATEGY_ORDER]
    alloc = [r for r in alloc if r is not None]
    if not alloc:
        return None
    fig = plt.figure(figsize=(5.0 * len(alloc), 5.6))
    refs = {"one": "Figs. 20, 21", "three": "Fig. 25"}
    for j, run in enumerate(alloc):
        ax = fig.add_subplot(1, len(alloc), j + 1, projection="3d")
        ax.plot(*run.reference[:, :3].T, color="k", ls="--", lw=1.0, label="reference P_f")
        ax.plot(
            *run.tool[:, :3].T,
            color=STRATEGY_COLOR[run.spec.strategy],
            lw=1.0,
            label="actual tool P_a",
        )
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_zlabel("z (mm)")
        ax.set_title(
            f"{STRATEGY_SHORT[run.spec.strategy]}\nEr,max {np.max(run.eps_position):.3f} mm",
            fontsize=9,
        )
        ax.legend(loc="upper left", fontsize=8)
    fig.suptitle(
        f"Trajectory {traj}, CCPM: spatial trajectory, reference vs actual ({refs.get(traj, '')})"
    )
    fig.tight_layout(rect=(0, 0, 1, 0.92))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_orientation(traj: str, runs: dict, path: Path) -> Path | None:
    plt = _plt()
    alloc = [runs.get(RunSpec(traj, "CCPM", s).key) for s in STRATEGY_ORDER]
    alloc = [r for r in alloc if r is not None and _significant(r, "orientation")]
    if not alloc:
        return None
    fig, axes = plt.subplots(
        1, len(alloc), figsize=(4.6 * len(alloc), 4.4), squeeze=False, sharey=True
    )
    deg = 180.0 / np.pi
    for ax, run in zip(axes[0], alloc):
        ax.plot(
            run.reference[:, 3] * deg,
            run.reference[:, 4] * deg,
            color="k",
            ls="--",
            lw=1.0,
            label="reference",
        )
        ax.plot(
            run.tool[:, 3] * deg,
            run.tool[:, 4] * deg,
            color=STRATEGY_COLOR[run.spec.strategy],
            lw=1.0,
            label="actual",
        )
        ax.set_xlabel("alpha (deg)")
        ax.set_ylabel("beta (deg)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(
            f"{STRATEGY_SHORT[run.spec.strategy]}\nEr,max {np.max(run.eps_orientation) * 1e3:.3f} "
            "mrad",
            fontsize=9,
        )
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
    fig.suptitle(
        f"Trajectory {traj}, CCPM: orientation trajectory without and with allocation (cf. Fig. "
        "26)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def make_figures(runs: dict, trajectories, fig_dir: Path) -> list[str]:
    fig_dir.mkdir(parents=True, exist_ok=True)
    made = []
    for traj in trajectories:
        for make, name in (
            (figure_levels, "levels"),
            (figure_allocation_errors, "allocation_errors"),
            (figure_mu, "mu"),
            (figure_spatial, "spatial"),
            (figure_orientation, "orientation"),
        ):
            if name == "spatial" and traj == "two":
                continue  # the tool stands still in x-y-z
            if name == "mu" and traj == "two":
                continue  # mu is (1, 1) throughout (claim C13)
            if name == "orientation" and traj != "three":
                continue  # Fig. 26: the trajectory that moves both, where allocation matters
            path = make(traj, runs, fig_dir / f"{name}_{traj}.png")
            if path is not None:
                made.append(str(path))
    return made


def figure_program_contour(
    title: str,
    programmed: np.ndarray,
    actual: np.ndarray,
    error_mm: np.ndarray,
    corners: np.ndarray,
    path: Path,
) -> Path:
    """The x-y path of a part program's run coloured by its true contour error (distance to the
    programmed geometry), over the programmed path, corners marked."""
    plt = _plt()
    from matplotlib.collections import LineCollection

    fig, ax = plt.subplots(figsize=(7.5, 6.0))
    ax.plot(programmed[:, 0], programmed[:, 1], color="0.6", lw=0.8, label="programmed")
    segments = np.stack([actual[:-1, :2], actual[1:, :2]], axis=1)
    shade = np.maximum(error_mm[:-1], error_mm[1:])
    lines = LineCollection(segments, cmap="viridis", linewidths=2.0)
    lines.set_array(shade)
    ax.add_collection(lines)
    if corners.size:
        ax.scatter(
            corners[:, 0], corners[:, 1], marker="x", color="tab:red", s=30, label="corners"
        )
    fig.colorbar(lines, ax=ax, label="contour error: distance to the programmed path (mm)")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
