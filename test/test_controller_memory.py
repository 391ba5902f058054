"""The controller's reference cache stays bounded while running and keeps what a resume needs
while held (the node driven in this process through its callbacks; no other process)."""

import numpy as np
import pytest
import rclpy
from rclpy.serialization import serialize_message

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


def sample(trajectory, n: int, step_index=None) -> bytes:
    """Reference n as the controller's raw subscription hands it over."""
    msg = reference_message(trajectory, n)
    if step_index is not None:
        msg.step_index = step_index
    return serialize_message(msg)


def test_reference_cache_is_bounded_while_running_and_keeps_the_held_sample(
    controller, monkeypatch
):
    monkeypatch.setattr(cc, "REFERENCE_CACHE_LIMIT", 50)
    trajectory = paper_trajectory("three", duration_s=8.0)  # 401 samples
    controller.supervisor.mode = ControllerState.MODE_RUNNING
    for n in range(300):
        controller.next_step = max(0, n - 10)  # the generator runs 10 samples ahead
        controller.on_reference(sample(trajectory, n))
        controller.prune_references()  # the once-a-second sweep, here every sample
        assert len(controller.ref_cache) <= 12, n
    assert min(controller.ref_cache) == 289 - 1
    # A sample beyond the window is refused (a flood of far-ahead copies cannot grow it), and
    # so is a different sample for a step already kept; a copy of a kept one is a duplicate.
    before = dict(controller.inputs.by_topic)
    controller.on_reference(sample(trajectory, 100, step_index=288 + 50))
    assert "step_index 338 is 50 or more samples ahead of 288" in controller.inputs.last
    controller.on_reference(sample(trajectory, 5, step_index=295))
    assert "step_index 295 already has a different sample" in controller.inputs.last
    duplicates = controller.inputs.duplicates
    controller.on_reference(sample(trajectory, 295))
    assert controller.inputs.by_topic["reference"] == before["reference"] + 2
    assert controller.inputs.duplicates == duplicates + 1
    # Held at sample 290: the path's time runs on, the held sample stays for the resume, and
    # the cache stays within the window from it.
    controller.supervisor.mode, controller.supervisor.hold_index = ControllerState.MODE_HOLD, 290
    for n in range(300, 401):
        controller.next_step = n - 10
        controller.on_reference(sample(trajectory, n))
        controller.prune_references()
    assert 290 in controller.ref_cache and len(controller.ref_cache) <= 50
    assert max(controller.ref_cache) == 289 + 50 - 1
    np.testing.assert_array_equal(controller.ref_cache[290].data[0], trajectory.pose[290])
