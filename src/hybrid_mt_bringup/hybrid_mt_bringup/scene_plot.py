"""The live view's scene drawn with matplotlib, for readers without Foxglove (the report, and
``bag_view --png``): the same MachineScene, so the picture and the live view cannot differ."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hybrid_mt_bringup.scene import MachineScene


def draw_scene(ax, scene: MachineScene) -> None:
    """One scene on a 3D axes, mm."""

    def closed(points):
        return np.vstack([points, points[:1]])

    for points, color, width in (
        (closed(scene.travel), (0.4, 0.4, 0.9), 1.0),
        (closed(scene.table), (0.55, 0.55, 0.6), 1.5),
        (closed(scene.platform), (0.9, 0.7, 0.2), 2.0),
    ):
        ax.plot(*points.T, color=color, linewidth=width)
    for leg, color in zip(scene.legs, scene.leg_colors):
        ax.plot(*leg.T, color=color[:3], linewidth=2.5)
    if len(scene.path) > 1:
        ax.plot(*scene.path.T, color=(0.3, 0.6, 1.0), linewidth=0.8, alpha=0.8)
    if len(scene.trace) > 1:
        colors = np.array(scene.trace_colors)[:, :3]
        ax.scatter(*scene.trace.T, c=colors, s=2, depthshade=False)
    ax.plot(*np.stack([scene.tool, scene.tool_axis]).T, color="black", linewidth=1.5)
    ax.set_xlabel("x, mm")
    ax.set_ylabel("y, mm")
    ax.set_zlabel("z, mm")
    er = scene.values.get("position_path_distance_mm")
    title = f"step {scene.step}" + (f", path distance {er * 1e3:.1f} um" if er is not None else "")
    ax.set_title(title, fontsize=9)


def render_scenes(scenes: list[MachineScene], path: Path) -> Path:
    """The scenes side by side in one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(4.5 * len(scenes), 4.5))
    for i, scene in enumerate(scenes):
        ax = fig.add_subplot(1, len(scenes), i + 1, projection="3d")
        draw_scene(ax, scene)
        ax.view_init(elev=22, azim=-60 + 30 * i)
    fig.suptitle("legs green to red: stroke margin; trace green to red: distance to the path")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
