"""The live view's scene (ROS-free): legs coloured by stroke margin, the base's x-y from the
tool and platform poses, the trace and its colours, the shipped Foxglove layout."""

from pathlib import Path

import numpy as np

from hybrid_mt_bringup.scene import BAD, GOOD, SceneBuilder, blend
from hybrid_mt_control.kinematics import PlatformGeometry, inverse_kinematics

GEOMETRY = PlatformGeometry()
HOME = GEOMETRY.home_pose()
SHARE = Path(__file__).resolve().parents[1] / "config"


def test_the_legs_stand_on_the_table_at_the_bases_xy_with_the_ik_lengths():
    builder = SceneBuilder(GEOMETRY, 150.0)
    platform = HOME + np.array([4.0, -2.0, 3.0, 0.03, -0.02, 0.01])
    tool = platform + np.array([25.0, -40.0, 0, 0, 0, 0])
    scene = builder.scene(7, 140_000_000, platform, tool, 0.0)
    np.testing.assert_allclose(scene.base_xy_mm, [25.0, -40.0])
    np.testing.assert_allclose(scene.legs[:, 0, :2], GEOMETRY.base_joints[:, :2] + [25.0, -40.0])
    np.testing.assert_allclose(scene.leg_lengths_mm(), inverse_kinematics(platform, GEOMETRY))
    np.testing.assert_allclose(scene.tool, tool[:3])
    assert np.isclose(np.linalg.norm(scene.tool_axis - scene.tool), 60.0)
    np.testing.assert_allclose(scene.table.mean(axis=0)[:2], [25.0, -40.0])


def test_a_leg_near_its_stroke_end_turns_red_and_one_at_mid_stroke_is_green():
    builder = SceneBuilder(GEOMETRY, 150.0)
    assert builder.scene(0, 0, HOME, HOME, 0.0).leg_colors == [GOOD] * 6  # all at mid-stroke
    low = HOME.copy()
    low[2] -= 20.0  # every leg near the short end
    scene = builder.scene(1, 1, low, low, 0.0)
    margin = scene.leg_margin_mm
    assert np.all(margin < 0.2 * (GEOMETRY.stroke_max_mm - GEOMETRY.stroke_min_mm))
    assert all(c[0] > GOOD[0] and c[1] < GOOD[1] for c in scene.leg_colors)
    assert np.allclose(blend(1.5), BAD) and np.allclose(blend(-1), GOOD)


def test_the_trace_keeps_the_latest_samples_coloured_by_their_path_distance():
    builder = SceneBuilder(GEOMETRY, 150.0, trace_samples=3)
    for k, error in enumerate([0.0, 0.1, 0.2, 0.4]):
        pose = HOME + np.array([k, 0, 0, 0, 0, 0])
        scene = builder.scene(k, k, pose, pose, error)
    np.testing.assert_allclose(scene.trace[:, 0], [1.0, 2.0, 3.0])
    assert np.allclose(scene.trace_colors[1], BAD) and scene.trace_colors[0] == blend(0.5)


def test_the_shipped_layout_is_the_one_the_code_builds():
    from hybrid_mt_bringup.foxglove_view import layout_json

    assert (SHARE / "foxglove_layout.json").read_text() == layout_json()
