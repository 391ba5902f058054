"""The machine as a scene: what the live view, the MCAP of a bag and the report's picture draw
(docs/live-view.md). ROS-free and drawing-library-free: plain arrays in the graph's base frame
(hmt_base), mm, from the machine description and the kinematics the graph uses.

A scene of one control instant holds the XY table at the base's x-y and the base's travel, the
platform, the six legs coloured by how near each is to a stroke end, the tool and its axis, the
planned path, and the tool's trace coloured by the true distance to the path.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hybrid_mt_control.kinematics import PlatformGeometry, leg_endpoints, rotation_matrix

#: RGBA colours (0..1): far from a limit, at it.
GOOD = (0.15, 0.75, 0.3, 1.0)
BAD = (0.9, 0.1, 0.1, 1.0)
#: A leg is drawn fully red at a stroke end and fully green at this share of the stroke from it.
LEG_WARNING_SHARE = 0.2
#: The trace is fully red at this distance to the planned path, mm.
TRACE_RED_MM = 0.2
#: Length of the drawn tool axis, mm.
TOOL_AXIS_MM = 60.0
#: Half the side of the drawn XY table, mm (the table under the platform's base joints).
TABLE_MARGIN_MM = 30.0


def blend(share: float) -> tuple[float, float, float, float]:
    """GOOD at 0, BAD at 1, linear between (clipped)."""
    t = float(np.clip(share, 0.0, 1.0))
    return tuple(g + (b - g) * t for g, b in zip(GOOD, BAD))  # type: ignore[return-value]


@dataclass
class MachineScene:
    """One instant of the machine, base frame, mm."""

    step: int
    stamp_ns: int
    base_xy_mm: np.ndarray  # [2]
    platform_pose: np.ndarray  # [6] mm, rad
    table: np.ndarray  # [4, 3] corners of the XY table, at its x-y
    travel: np.ndarray  # [4, 3] the base's travel (what the table's centre may reach)
    platform: np.ndarray  # [6, 3] the platform joints (a hexagon)
    legs: np.ndarray  # [6, 2, 3] base joint, platform joint
    leg_margin_mm: np.ndarray  # [6] distance to the nearer stroke end
    leg_colors: list  # 6 RGBA
    tool: np.ndarray  # [3] tool point
    tool_axis: np.ndarray  # [3] end of the tool axis
    path: np.ndarray  # [N, 3] the planned path (tool positions)
    trace: np.ndarray  # [M, 3] the tool's positions so far
    trace_colors: list  # M RGBA
    values: dict = field(default_factory=dict)  # the plot channels of the instant

    def leg_lengths_mm(self) -> np.ndarray:
        return np.linalg.norm(self.legs[:, 1] - self.legs[:, 0], axis=1)


class SceneBuilder:
    """Scenes of a run, one per controller state, keeping the trace (the latest
    ``trace_samples``) and the planned path."""

    def __init__(
        self, geometry: PlatformGeometry, base_travel_mm: float, trace_samples: int = 5000
    ):
        self.geometry = geometry
        self.base_travel_mm = float(base_travel_mm)
        self.trace_samples = int(trace_samples)
        self.path = np.zeros((0, 3))
        self._trace: list[np.ndarray] = []
        self._trace_colors: list[tuple] = []  # each point's colour, computed once
        half = float(np.max(np.abs(geometry.base_joints[:, :2]))) + TABLE_MARGIN_MM
        self._table = np.array(
            [[-half, -half, 0.0], [half, -half, 0.0], [half, half, 0.0], [-half, half, 0.0]]
        )
        t = self.base_travel_mm
        self.travel = np.array([[-t, -t, 0.0], [t, -t, 0.0], [t, t, 0.0], [-t, t, 0.0]])

    def set_path(self, positions_mm) -> None:
        """The planned path's tool positions [N, 3], mm."""
        self.path = np.asarray(positions_mm, dtype=float).reshape(-1, 3)

    def scene(
        self,
        step: int,
        stamp_ns: int,
        platform_pose,
        tool_pose,
        path_distance_mm: float,
        values: dict | None = None,
    ) -> MachineScene:
        """The scene of one controller state: ``platform_pose`` and ``tool_pose`` [6] (mm,
        rad) as the controller reports them (the base's x-y is their difference, Eq. 13)."""
        platform_pose = np.asarray(platform_pose, dtype=float)
        tool_pose = np.asarray(tool_pose, dtype=float)
        base_xy = tool_pose[:2] - platform_pose[:2]
        offset = np.array([base_xy[0], base_xy[1], 0.0])
        base_joints, platform_joints = leg_endpoints(platform_pose, self.geometry)
        legs = np.stack([base_joints + offset, platform_joints + offset], axis=1)
        lengths = np.linalg.norm(legs[:, 1] - legs[:, 0], axis=1)
        g = self.geometry
        margin = np.minimum(lengths - g.stroke_min_mm, g.stroke_max_mm - lengths)
        warning = LEG_WARNING_SHARE * (g.stroke_max_mm - g.stroke_min_mm)
        tool = tool_pose[:3].copy()
        axis = rotation_matrix(tool_pose[3], tool_pose[4], tool_pose[5])[:, 2]
        self._trace.append(tool)
        self._trace_colors.append(blend(float(path_distance_mm) / TRACE_RED_MM))
        if len(self._trace) > self.trace_samples:
            del self._trace[0], self._trace_colors[0]
        return MachineScene(
            step=int(step),
            stamp_ns=int(stamp_ns),
            base_xy_mm=base_xy,
            platform_pose=platform_pose,
            table=self._table + offset,
            travel=self.travel.copy(),
            platform=platform_joints + offset,
            legs=legs,
            leg_margin_mm=margin,
            leg_colors=[blend(1.0 - m / warning) for m in margin],
            tool=tool,
            tool_axis=tool + TOOL_AXIS_MM * axis,
            path=self.path,
            trace=np.array(self._trace),
            trace_colors=list(self._trace_colors),
            values=dict(values or {}),
        )


#: ControllerState.MODE_IDLE: no feedback yet, nothing to draw.
MODE_IDLE = 0
#: The card driver's status on /diagnostics, whose counters the plot channel carries.
DRIVER_STATUS = "hmt: pci8134_sim"


def _vector(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z, v.alpha, v.beta, v.gamma], dtype=float)


class GraphView:
    """The scenes of the graph's messages (rclpy's or a bag's, read by attribute): the live view
    and the MCAP of a bag feed it the same topics, one call per message."""

    def __init__(self, builder: SceneBuilder):
        self.builder = builder
        self.allocation: dict = {}  # the latest axis command's mu and source
        self.driver: dict = {}  # the driver's latest counters
        self.last_step = -1

    def on_path(self, msg) -> None:
        """nav_msgs/Path (metres)."""
        self.builder.set_path(
            [
                (p.pose.position.x * 1e3, p.pose.position.y * 1e3, p.pose.position.z * 1e3)
                for p in msg.poses
            ]
        )

    def on_axis(self, msg) -> None:
        self.allocation = {
            "mu_x": msg.mu_x,
            "mu_y": msg.mu_y,
            "allocation_source": msg.allocation_source,
        }

    def on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if status.name == DRIVER_STATUS:
                values = {kv.key: kv.value for kv in status.values}
                self.driver = {
                    key: int(values[key])
                    for key in ("commands_late", "commands_overrun")
                    if key in values
                }

    def on_state(self, msg) -> MachineScene | None:
        """The scene of a controller state; None for one with nothing to draw (no feedback
        yet, non-finite) or sent again (the lockstep graph re-sends a state)."""
        if msg.mode == MODE_IDLE or msg.step_index == self.last_step:
            return None
        platform, tool = _vector(msg.platform_pose), _vector(msg.actual_pose)
        if not (np.all(np.isfinite(platform)) and np.all(np.isfinite(tool))):
            return None
        self.last_step = int(msg.step_index)
        values = {
            "position_contour_error_mm": msg.position_contour_error_mm,
            "orientation_contour_error_rad": msg.orientation_contour_error_rad,
            "position_path_distance_mm": msg.position_path_distance_mm,
            "iae_position_mm": msg.iae_position_mm,
            "iae_orientation_rad": msg.iae_orientation_rad,
            "er_max_position_mm": msg.er_max_position_mm,
            "er_max_orientation_rad": msg.er_max_orientation_rad,
            "mode": msg.mode,
            **self.allocation,
            **self.driver,
        }
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        return self.builder.scene(
            msg.step_index, stamp_ns, platform, tool, msg.position_path_distance_mm, values
        )
