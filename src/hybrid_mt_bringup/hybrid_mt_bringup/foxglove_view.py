"""A scene (hybrid_mt_bringup.scene) in Foxglove's terms: the channels the live view and the
MCAP of a bag log, and the layout shipped for them (docs/live-view.md). Foxglove works in
metres: the scene's millimetres are scaled here, nowhere else."""

from __future__ import annotations

import json

import foxglove
import foxglove.layouts as fl
from foxglove import messages as fm
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel

from hybrid_mt_bringup.scene import MachineScene
from hybrid_mt_control.kinematics import orientation_quaternion

#: The channels (topics) the view logs.
SCENE_TOPIC = "/hmt_view/scene"
TRANSFORMS_TOPIC = "/hmt_view/transforms"
PLOT_TOPIC = "/hmt_view/plot"
#: Frames: the graph's base frame (fixed), the XY table, the platform.
FRAME_BASE = "hmt_base"
FRAME_TABLE = "hmt_table"
FRAME_PLATFORM = "hmt_platform"
M_PER_MM = 1e-3

#: JSON schema of the plot channel: one object per control instant.
PLOT_FIELDS = {
    "step": "integer",
    "position_contour_error_mm": "number",
    "orientation_contour_error_rad": "number",
    "position_path_distance_mm": "number",
    "iae_position_mm": "number",
    "iae_orientation_rad": "number",
    "er_max_position_mm": "number",
    "er_max_orientation_rad": "number",
    "mu_x": "number",
    "mu_y": "number",
    "allocation_source": "integer",
    "commands_late": "integer",
    "commands_overrun": "integer",
    "mode": "integer",
}
PLOT_SCHEMA = {
    "type": "object",
    "title": "hmt_view.Plot",
    "properties": {name: {"type": kind} for name, kind in PLOT_FIELDS.items()},
}


#: The path and the trace go with every LONG_LINES_EVERY-th scene (and the first).
LONG_LINES_EVERY = 10


class ViewChannels:
    """The view's channels in one foxglove context (the live server's, or an MCAP file's)."""

    def __init__(self, context: foxglove.Context | None = None):
        self.logged = 0
        kwargs = {} if context is None else {"context": context}
        self.scene = SceneUpdateChannel(SCENE_TOPIC, **kwargs)
        self.transforms = FrameTransformsChannel(TRANSFORMS_TOPIC, **kwargs)
        self.plot = foxglove.Channel(PLOT_TOPIC, schema=PLOT_SCHEMA, **kwargs)

    def log(self, scene: MachineScene) -> None:
        """Log one instant, stamped with its machine time."""
        long_lines = self.logged % LONG_LINES_EVERY == 0
        self.logged += 1
        self.scene.log(scene_update(scene, long_lines), log_time=scene.stamp_ns)
        self.transforms.log(frame_transforms(scene), log_time=scene.stamp_ns)
        self.plot.log(plot_values(scene), log_time=scene.stamp_ns)


def _point(p) -> fm.Point3:
    return fm.Point3(x=float(p[0]) * M_PER_MM, y=float(p[1]) * M_PER_MM, z=float(p[2]) * M_PER_MM)


def _color(rgba) -> fm.Color:
    return fm.Color(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))


def _line(points, kind, color=None, colors=None, thickness=2.0) -> fm.LinePrimitive:
    return fm.LinePrimitive(
        type=kind,
        points=[_point(p) for p in points],
        thickness=thickness,
        scale_invariant=True,
        color=_color(color or (0.8, 0.8, 0.8, 1.0)),
        colors=[_color(c) for c in colors or ()],
    )


def _timestamp(stamp_ns: int) -> fm.Timestamp:
    return fm.Timestamp(sec=int(stamp_ns // 1_000_000_000), nsec=int(stamp_ns % 1_000_000_000))


def scene_update(scene: MachineScene, long_lines: bool = True) -> fm.SceneUpdate:
    """Entities in the base frame: table, travel, platform, legs (one entity each, ids leg_1 ..
    leg_6, so a reader finds a leg's two end points), tool, and with ``long_lines`` the path
    and the trace (thousands of points: an entity stays until it is replaced, so they need not
    come every step)."""
    kind = fm.LinePrimitiveLineType
    stamp = _timestamp(scene.stamp_ns)

    def entity(id_: str, lines) -> fm.SceneEntity:
        return fm.SceneEntity(timestamp=stamp, frame_id=FRAME_BASE, id=id_, lines=lines)

    entities = [
        entity("table", [_line(scene.table, kind.LineLoop, (0.55, 0.55, 0.6, 1.0), thickness=3)]),
        entity("travel", [_line(scene.travel, kind.LineLoop, (0.4, 0.4, 0.9, 1.0))]),
        entity("platform", [_line(scene.platform, kind.LineLoop, (0.9, 0.7, 0.2, 1.0), None, 4)]),
    ]
    for i, (leg, color) in enumerate(zip(scene.legs, scene.leg_colors)):
        entities.append(entity(f"leg_{i + 1}", [_line(leg, kind.LineList, color, None, 5)]))
    entities.append(
        entity(
            "tool", [_line([scene.tool, scene.tool_axis], kind.LineStrip, (1, 1, 1, 1), None, 3)]
        )
    )
    if long_lines and len(scene.path) > 1:
        entities.append(entity("path", [_line(scene.path, kind.LineStrip, (0.3, 0.6, 1.0, 0.8))]))
    if long_lines and len(scene.trace) > 1:
        entities.append(
            entity("trace", [_line(scene.trace, kind.LineStrip, None, scene.trace_colors, 3)])
        )
    return fm.SceneUpdate(entities=entities)


def frame_transforms(scene: MachineScene) -> fm.FrameTransforms:
    """hmt_base -> hmt_table (the base's x-y) -> hmt_platform (the platform pose)."""
    stamp = _timestamp(scene.stamp_ns)
    platform = scene.platform_pose
    x, y, z, w = orientation_quaternion(*platform[3:6])
    return fm.FrameTransforms(
        transforms=[
            fm.FrameTransform(
                timestamp=stamp,
                parent_frame_id=FRAME_BASE,
                child_frame_id=FRAME_TABLE,
                translation=fm.Vector3(
                    x=float(scene.base_xy_mm[0]) * M_PER_MM,
                    y=float(scene.base_xy_mm[1]) * M_PER_MM,
                    z=0.0,
                ),
                rotation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
            ),
            fm.FrameTransform(
                timestamp=stamp,
                parent_frame_id=FRAME_TABLE,
                child_frame_id=FRAME_PLATFORM,
                translation=fm.Vector3(
                    x=float(platform[0]) * M_PER_MM,
                    y=float(platform[1]) * M_PER_MM,
                    z=float(platform[2]) * M_PER_MM,
                ),
                rotation=fm.Quaternion(x=float(x), y=float(y), z=float(z), w=float(w)),
            ),
        ]
    )


def plot_values(scene: MachineScene) -> dict:
    """The plot channel's object: the PLOT_FIELDS the scene's values hold."""
    out: dict = {"step": scene.step}
    for name, kind in PLOT_FIELDS.items():
        if name in scene.values and name != "step":
            value = scene.values[name]
            out[name] = int(value) if kind == "integer" else float(value)
    return out


def layout() -> fl.Layout:
    """The shipped layout (share/hybrid_mt_bringup/config/foxglove_layout.json): the 3D scene
    beside plots of the contour errors, IAE and Er,max, mu, and the mode and allocation source."""

    def plot(title: str, *fields: str) -> fl.SplitItem:
        paths = [fl.PlotSeries(value=f"{PLOT_TOPIC}.{f}", label=f) for f in fields]
        return fl.SplitItem(content=fl.PlotPanel(title=title, config=fl.PlotConfig(paths=paths)))

    plots = fl.SplitContainer(
        direction="column",
        items=[
            plot(
                "contour errors, mm / rad",
                "position_contour_error_mm",
                "position_path_distance_mm",
                "orientation_contour_error_rad",
            ),
            plot(
                "IAE and Er,max",
                "iae_position_mm",
                "er_max_position_mm",
                "iae_orientation_rad",
                "er_max_orientation_rad",
            ),
            plot("allocation mu", "mu_x", "mu_y"),
            plot("late commands and overruns (driver)", "commands_late", "commands_overrun"),
            fl.SplitItem(
                content=fl.StateTransitionsPanel(
                    title="mode and allocation source",
                    config=fl.StateTransitionsConfig(
                        paths=[
                            fl.StateTransitionsSeries(value=f"{PLOT_TOPIC}.mode", label="mode"),
                            fl.StateTransitionsSeries(
                                value=f"{PLOT_TOPIC}.allocation_source", label="source"
                            ),
                        ]
                    ),
                )
            ),
        ],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(
                    proportion=3,
                    content=fl.ThreeDeePanel(
                        title="hybrid machine", config=fl.ThreeDeeConfig(follow_tf=FRAME_BASE)
                    ),
                ),
                fl.SplitItem(proportion=2, content=plots),
            ],
        )
    )


def layout_json() -> str:
    """The layout as the shipped file holds it (indented, one trailing newline)."""
    return json.dumps(json.loads(layout().to_json()), indent=2) + "\n"
