"""The controller supervisor without a graph: times are floats of a fake clock."""

import numpy as np
import pytest

from hybrid_mt_control import supervisor as sv
from hybrid_mt_control.control_law import ReferenceSample

T = 0.02  # control period, s


def make(feedback_timeout_s=3 * T, resume_blend_s=0.1):
    return sv.Supervisor(
        T,
        max_following_mm=10.0,
        max_following_rad=0.1,
        feedback_timeout_s=feedback_timeout_s,
        resume_blend_s=resume_blend_s,
    )


def reference(pose, increment=None):
    z = np.zeros(3)
    inc = np.full(6, 0.01) if increment is None else increment
    return ReferenceSample(np.asarray(pose, dtype=float), inc, z, z, 0.0, z, z, 0.0)


def run(sup, periods, now=0.0, step=0):
    """``periods`` accepted periods, one reading each, T apart; the time and step after them."""
    for _ in range(periods):
        sup.reading_arrived(now)
        sup.period_done(0.0, 0.0, final=False)
        now, step = now + T, step + 1
    return now, step


POSE = np.array([1.0, 2.0, 250.0, 0.01, 0.02, 0.03])


def test_a_following_error_in_position_holds_naming_the_value_the_limit_and_the_step():
    sup = make()
    run(sup, 5)
    assert not sup.check_period(5, POSE, POSE + [6.0, 7.9, 0.0, 0, 0, 0], fk_converged=True)
    assert sup.mode == sv.RUNNING
    assert sup.check_period(7, POSE, POSE + [0.0, 0.0, 10.5, 0, 0, 0], fk_converged=True)
    assert sup.mode == sv.HOLD and sup.holds == 1 and sup.hold_index == 7
    assert sup.hold_reason == "following error 10.500 mm exceeds 10 mm at step 7"


def test_a_following_error_in_orientation_holds():
    sup = make()
    assert sup.check_period(3, POSE, POSE + [0, 0, 0, 0.0, 0.12, 0.0], fk_converged=True)
    assert sup.hold_reason == "following error 0.12000 rad exceeds 0.1 rad at step 3"


def test_forward_kinematics_that_did_not_converge_holds():
    sup = make()
    run(sup, 2)
    assert sup.check_period(2, POSE, POSE, fk_converged=False)
    assert sup.mode == sv.HOLD
    assert sup.hold_reason == (
        "forward kinematics did not converge at step 2 (residual leg lengths)"
    )


@pytest.mark.parametrize(
    "periods, final, mode", [(0, False, sv.IDLE), (3, False, sv.RUNNING), (3, True, sv.FINISHED)]
)
def test_an_estop_holds_from_any_state_and_a_second_one_is_not_counted(periods, final, mode):
    sup = make()
    run(sup, periods)
    if final:
        sup.period_done(0.0, 0.0, final=True)
    assert sup.mode == mode
    assert sup.estop("topic", 4)
    assert (sup.mode, sup.hold_reason, sup.holds, sup.hold_index) == (
        sv.HOLD,
        "e-stop (topic)",
        1,
        4,
    )
    assert not sup.estop("service", 5)
    assert (sup.hold_reason, sup.holds, sup.hold_index) == ("e-stop (topic)", 1, 4)


def test_feedback_loss_is_not_watched_before_the_loop_is_established():
    sup = make()
    now, step = run(sup, sv.WATCHDOG_ARM_SAMPLES - 1)
    for k in range(50):  # one second of silence
        assert not sup.check_feedback(now + k * T, step)
    assert sup.mode == sv.RUNNING


def test_feedback_loss_trips_on_a_second_check_a_period_after_the_first_found_it_stale():
    sup = make()
    now, step = run(sup, sv.WATCHDOG_ARM_SAMPLES)
    last = now - T
    assert not sup.check_feedback(last + 3 * T, step)  # not beyond the limit yet
    first = last + 3.5 * T
    assert not sup.check_feedback(first, step)  # stale: noted, not tripped
    assert not sup.check_feedback(first + 0.5 * T, step)  # a late timer firing twice
    assert sup.check_feedback(first + 1.05 * T, step)
    assert sup.mode == sv.HOLD and sup.hold_index == step
    assert sup.hold_reason == "feedback lost: no scale reading for 91.0 ms (limit 60 ms)"


def test_a_single_stall_with_readings_waiting_does_not_trip():
    sup = make()
    now, step = run(sup, sv.WATCHDOG_ARM_SAMPLES)
    last = now - T
    assert not sup.check_feedback(last + 4 * T, step)  # this process stalled: found stale
    # The queued readings are taken before the next check: the stale one is no longer the last.
    sup.reading_arrived(last + 4 * T + 0.001)
    assert not sup.check_feedback(last + 5 * T, step)
    assert not sup.check_feedback(last + 8 * T, step)  # silent again: a new stale reading
    assert sup.mode == sv.RUNNING
    assert sup.check_feedback(last + 9.05 * T, step)


def test_reset_is_refused_when_not_held():
    sup = make()
    now, step = run(sup, 10)
    result = sup.reset(now, step, POSE, POSE, POSE)
    assert result == (False, "not in HOLD: nothing to reset", None)
    assert sup.mode == sv.RUNNING


@pytest.mark.parametrize(
    "silent_s, tool, held, ok",
    [
        (0.49, POSE, POSE, True),
        (0.51, POSE, POSE, False),  # readings stale: max(3 T, 0.5 s) without one
        (0.0, None, POSE, False),  # no actual pose known
        (0.0, POSE, None, False),  # the held sample is not kept
    ],
)
def test_reset_is_refused_when_the_readings_are_stale(silent_s, tool, held, ok):
    sup = make()
    now, step = run(sup, 10)
    sup.estop("service", step)
    result = sup.reset(now - T + silent_s, step, tool, POSE, held)
    assert result.success == ok
    if not ok:
        assert result.message == (
            "cannot resume: no fresh scale readings (is the card driver running?)"
        )
        assert sup.mode == sv.HOLD and sup.hold_reason == "e-stop (service)"


def test_reset_is_refused_before_any_reading():
    sup = make()
    sup.estop("topic", 0)
    assert not sup.reset(0.0, 0, POSE, POSE, POSE).success


def test_reset_resumes_from_the_actual_pose_blending_the_offset_out():
    sup = make(resume_blend_s=0.1)  # 5 periods
    now, step = run(sup, 20)
    assert sup.check_period(20, POSE, POSE + [0, 0, 11.0, 0, 0, 0], fk_converged=True)
    assert sup.hold_index == 20
    # Held for 30 periods (realtime: the step counter runs on); the machine is where it is.
    now, step = now + 30 * T, step + 30
    sup.reading_arrived(now)
    actual_tool = POSE + [0.5, -0.25, 2.0, 0.0, 0.001, 0.0]
    actual_platform = np.array([0.1, 0.2, 255.0, 0.0, 0.001, 0.0])
    result = sup.reset(now, step, actual_tool, actual_platform, POSE)
    assert result.success and result.message == (
        "resumed from 'following error 11.000 mm exceeds 10 mm at step 20' at path sample 20, "
        f"offset {np.linalg.norm([0.5, -0.25, 2.0]):.4f} mm blended out over 5 periods"
    )
    assert sup.mode == sv.RUNNING and sup.hold_reason == ""
    assert sup.shift == 30 and sup.reference_index(step) == 20
    # The accumulated error restarts; the law's warm start is the actual platform pose.
    np.testing.assert_array_equal(result.state.accumulated_error, np.zeros(6))
    np.testing.assert_array_equal(result.state.platform_pose, actual_platform)
    offset = actual_tool - POSE
    increment = np.full(6, 0.01)
    first = sup.blended(step, reference(POSE, increment))
    np.testing.assert_allclose(first.pose, actual_tool, rtol=0, atol=1e-12)
    np.testing.assert_allclose(first.increment, increment - offset / 5, rtol=0, atol=1e-15)
    middle = sup.blended(step + 2, reference(POSE, increment))
    np.testing.assert_allclose(middle.pose, POSE + 0.6 * offset, rtol=0, atol=1e-12)
    last = sup.blended(step + 4, reference(POSE, increment))
    np.testing.assert_allclose(last.pose, POSE + 0.2 * offset, rtol=0, atol=1e-12)
    np.testing.assert_allclose(last.increment, increment - offset / 5, rtol=0, atol=1e-15)
    # The increments carry the offset out: after the blend the reference is the path's.
    after = reference(POSE, increment)
    assert sup.blended(step + 5, after) is after and sup.blend is None


def test_the_running_iae_and_er_max():
    sup = make()
    assert sup.indices() == (0.0, 0.0, 0.0, 0.0)
    for eps_p, eps_o in [(0.1, 0.001), (0.3, 0.004), (0.2, 0.001)]:
        sup.period_done(eps_p, eps_o, final=False)
    iae_p, iae_o, max_p, max_o = sup.indices()
    assert iae_p == pytest.approx(0.2) and iae_o == pytest.approx(0.002)
    assert (max_p, max_o, sup.samples) == (0.3, 0.004, 3)
    sup.period_done(0.0, 0.0, final=True)
    assert sup.mode == sv.FINISHED and sup.indices()[0] == pytest.approx(0.15)


def test_a_missing_reference_commands_zero_motion_then_holds_with_the_step_and_periods():
    sup = sv.Supervisor(T, 10.0, 0.1, 3 * T, 0.1, reference_timeout_periods=3)
    assert not sup.reference_missing(0)  # IDLE: the run has not begun, nothing to hold
    now, step = run(sup, 5)
    assert sup.reference_missing(step) and sup.reference_missing(step)  # zero motion twice
    assert sup.mode == sv.RUNNING
    assert not sup.reference_missing(step)
    assert sup.mode == sv.HOLD
    assert sup.hold_reason == f"reference for step {step} missing for 3 periods"


def test_a_reference_that_comes_back_restarts_the_count():
    sup = sv.Supervisor(T, 10.0, 0.1, 3 * T, 0.1, reference_timeout_periods=2)
    now, step = run(sup, 5)
    assert sup.reference_missing(step)
    now, step = run(sup, 1, now, step)  # it came: a normal period
    assert sup.reference_missing(step)
    assert sup.mode == sv.RUNNING
