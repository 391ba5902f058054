"""The controller's reference cache stays bounded while running and keeps what a resume needs
while held (the node driven in this process through its callbacks; no other process)."""

import numpy as np
import pytest
import rclpy

from hybrid_mt_control import ccpm_controller_node as cc
from hybrid_mt_control.trajectories import paper_trajectory
from hybrid_mt_control.trajectory_generator_node import reference_message
from hybrid_mt_msgs.msg import ControllerState


@pytest.fixture
def controller(isolated_domain):
    rclpy.init(args=[])
    node = cc.CcpmController()
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


def test_reference_cache_is_bounded_while_running_and_keeps_the_held_sample(
    controller, monkeypatch
):
    monkeypatch.setattr(cc, "REFERENCE_CACHE_LIMIT", 50)
    trajectory = paper_trajectory("three", duration_s=8.0)  # 401 samples
    controller.supervisor.mode = ControllerState.MODE_RUNNING
    for n in range(300):
        controller.next_step = max(0, n - 10)  # the generator runs 10 samples ahead
        controller.on_reference(reference_message(trajectory, n))
        assert len(controller.ref_cache) <= 51, n
    assert min(controller.ref_cache) >= 289 - 1 - 51
    # Held at sample 290: the path's time runs on, the held sample stays for the resume.
    controller.supervisor.mode, controller.supervisor.hold_index = ControllerState.MODE_HOLD, 290
    for n in range(300, 401):
        controller.next_step = n - 10
        controller.on_reference(reference_message(trajectory, n))
    assert 290 in controller.ref_cache and len(controller.ref_cache) <= 401 - 289
    np.testing.assert_array_equal(controller.ref_cache[290].data[0], trajectory.pose[290])
