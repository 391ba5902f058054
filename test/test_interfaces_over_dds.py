"""hybrid_mt_msgs interfaces work between real processes over Fast DDS."""

import pytest
from action_msgs.msg import GoalStatus

pytestmark = pytest.mark.graph


def test_custom_messages_arrive_intact_in_another_process(start_peer):
    count = 5
    sub = start_peer("interface_peer.py", "sub", count)
    pub = start_peer("interface_peer.py", "pub", count)
    rc_pub, _, err_pub = pub.finish()
    rc_sub, records, err_sub = sub.finish()
    assert rc_pub == 0, err_pub
    assert rc_sub == 0, err_sub
    references = [r for r in records if r["kind"] == "reference"]
    axes = [r for r in records if r["kind"] == "axis"]
    assert [r["step_index"] for r in references] == list(range(count))
    assert [r["step_index"] for r in axes] == list(range(count))
    # Field-by-field equality was checked in the receiving process against the sample the
    # sender built; spot-check values that would reveal lost precision or truncation.
    assert all(r["equal"] for r in references + axes), records
    assert references[4]["z"] == 285.0 + 4e-9
    assert references[3]["stamp_ns"] == 60_000_000
    assert axes[2]["leg_command"] == [0.25, 1.25, 2.25, 3.25, 4.25, 5.25]


def test_allocation_service_across_processes(start_peer):
    server = start_peer("interface_peer.py", "alloc_server")
    client = start_peer("interface_peer.py", "alloc_client")
    rc, records, err = client.finish()
    server.kill()
    assert rc == 0, err
    (response,) = [r for r in records if r["kind"] == "response"]
    assert response == {
        "kind": "response",
        "success": True,
        "mu_x": 0.375,
        "mu_y": 0.5,
        "objective": 283.25,
        "strategy": "exact",
        "evaluations": 42,
        "message": "test server",
    }


def test_tuning_action_goal_feedback_result_across_processes(start_peer):
    server = start_peer("interface_peer.py", "tune_server")
    client = start_peer("interface_peer.py", "tune_client")
    rc, records, err = client.finish()
    server.kill()
    assert rc == 0, err
    assert {"kind": "accepted", "accepted": True} in records
    feedback = [r for r in records if r["kind"] == "feedback"]
    assert [f["generation"] for f in feedback] == [1, 2, 3]
    assert feedback[0]["kc"] == [7.0] * 6
    (result,) = [r for r in records if r["kind"] == "result"]
    assert result["status"] == GoalStatus.STATUS_SUCCEEDED
    assert result["success"] and result["message"] == "tuned one, law paper"
    assert result["evaluations"] == 120
    assert result["kv"] == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    assert result["kp"] == [0.5, 1.5, 2.5, 3.5, 4.5, 5.5]
    assert result["gains_on_bound"] == ["kc_x"]


def test_tuning_action_cancel_across_processes(start_peer):
    server = start_peer("interface_peer.py", "tune_server")
    client = start_peer("interface_peer.py", "tune_client", "cancel")
    rc, records, err = client.finish()
    server.kill()
    assert rc == 0, err
    (result,) = [r for r in records if r["kind"] == "result"]
    assert result["status"] == GoalStatus.STATUS_CANCELED
    assert not result["success"] and result["message"] == "cancelled"
