"""The splitter asks the allocation service again when an answer does not come back (Fast DDS
drops an answer whose response path is not matched yet), and uses the first answer that does.

The node runs in this process with its service client replaced by one whose answers the test
gives (and withholds); the allocation timer's callback is called directly, as the timer would."""

import types

import pytest
import rclpy
from rclpy.serialization import serialize_message
from rclpy.task import Future

from hybrid_mt_control.graph_interface import array_to_vector
from hybrid_mt_control.ik_splitter_node import IkSplitter
from hybrid_mt_control.kinematics import PlatformGeometry
from hybrid_mt_msgs.msg import AxisCommand, MotionCommand
from hybrid_mt_msgs.srv import AllocateMotion


class _HeldClient:
    """A service client whose requests stay unanswered until the test answers them."""

    def __init__(self):
        self.calls: list[tuple[AllocateMotion.Request, Future]] = []

    def service_is_ready(self) -> bool:
        return True

    def call_async(self, request):
        future = Future()
        self.calls.append((request, future))
        return future


def _splitter(*parameters: str):
    rclpy.init(args=["--ros-args", *[a for p in parameters for a in ("-p", p)]])
    node = IkSplitter()
    node.client = _HeldClient()
    published = []
    node.axis_pub = types.SimpleNamespace(publish=published.append)
    return node, published


def _command(step: int) -> bytes:
    msg = MotionCommand(
        step_index=step,
        delta_pose=array_to_vector([0.05, 0.02, 0, 0, 0, 0]),
        reference_increment=array_to_vector([0.05, 0.02, 0, 0, 0, 0]),
        platform_pose=array_to_vector(PlatformGeometry().home_pose()),
    )
    msg.header.frame_id = "hmt_base"
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(step * 20_000_000, 1_000_000_000)
    return serialize_message(msg)  # the splitter's subscription is raw


def _answer(mu_x: float) -> AllocateMotion.Response:
    return AllocateMotion.Response(success=True, mu_x=mu_x, mu_y=0.5, allocation_relevant=True)


@pytest.fixture
def lockstep_splitter():
    node, published = _splitter("allocation_budget_s:=2.0", "allocation_retry_s:=0.25")
    yield node, published
    node.destroy_node()
    rclpy.try_shutdown()


def test_an_unanswered_request_is_asked_again_and_the_first_answer_is_used(lockstep_splitter):
    node, published = lockstep_splitter
    node.on_command(_command(3))
    assert len(node.client.calls) == 1 and not published
    node.check_deadline()  # 0.25 s without an answer
    first, second = node.client.calls
    assert second[0].step_index == 3 and second[0].delta_pose == first[0].delta_pose
    second[1].set_result(_answer(0.25))  # the repeat is answered
    assert [m.step_index for m in published] == [3] and published[0].mu_x == 0.25
    first[1].set_result(_answer(0.75))  # the lost answer turns up after all: ignored
    assert len(published) == 1
    assert (node.retries, node.fallbacks, node.served) == (1, 0, 1)
    # The next command goes out on its own request, with no retry pending for it.
    node.on_command(_command(4))
    assert len(node.client.calls) == 3 and node.client.calls[2][0].step_index == 4


def test_no_retry_once_answered_and_the_fallback_at_the_end_of_the_budget(lockstep_splitter):
    node, published = lockstep_splitter
    node.on_command(_command(1))
    node.client.calls[0][1].set_result(_answer(0.5))
    node.check_deadline()  # a timer tick that raced the answer
    assert len(node.client.calls) == 1 and node.retries == 0 and len(published) == 1
    # Never answered: asked again every 0.25 s, the fallback at 2 s (the eighth check).
    node.on_command(_command(2))
    for _ in range(7):
        node.check_deadline()
    assert len(node.client.calls) == 1 + 8 and len(published) == 1
    node.check_deadline()
    assert len(node.client.calls) == 9 and published[-1].step_index == 2
    assert published[-1].allocation_source == AxisCommand.ALLOCATION_FALLBACK
    assert (node.retries, node.fallbacks) == (7, 1)


def test_realtime_budget_has_no_retry_the_fallback_comes_first():
    node, published = _splitter("allocation_budget_s:=0.005")
    try:
        node.on_command(_command(1))
        node.check_deadline()  # 5 ms without an answer
        assert len(node.client.calls) == 1 and node.retries == 0
        assert published[-1].allocation_source == AxisCommand.ALLOCATION_FALLBACK
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
