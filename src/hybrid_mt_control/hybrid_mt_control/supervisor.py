"""The controller's supervisor, ROS-free: the policy the ccpm_controller node applies around the
control law (docs/safety.md, HOLD). Times are plain floats (seconds of a monotonic clock) passed
in by the caller, so tests drive it with a fake clock and no graph.

* modes IDLE -> RUNNING -> FINISHED, and HOLD from any of them; leaving HOLD needs a reset;
* HOLD on e-stop, on a following error beyond the limits, on forward kinematics that did not
  converge, on feedback loss (the watchdog with its stall heuristic, :meth:`check_feedback`)
  and on a reference that stops coming (:meth:`reference_missing`: the controller never sits
  in RUNNING without commanding);
* reset: resume the path at the sample where it held, from the actual pose (the reference index
  shifts; the offset to the path blends out over ``resume_blend_s``; the accumulated error
  restarts);
* the running IAE and Er,max of the contour errors.

The node keeps the wiring: it decodes messages, calls these methods, logs and publishes.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from hybrid_mt_control.control_law import ControlLawState, ReferenceSample, initial_control_state

#: Modes, the values of ControllerState.MODE_* (the node checks they agree).
IDLE, RUNNING, HOLD, FINISHED = 0, 1, 2, 3
MODE_NAMES = {IDLE: "IDLE", RUNNING: "RUNNING", HOLD: "HOLD", FINISHED: "FINISHED"}
#: The feedback watchdog is armed after this many processed periods.
WATCHDOG_ARM_SAMPLES = 100


@numba.njit(cache=True)
def following_error(reference_pose, tool_pose, max_mm, max_rad):
    """(code, |position error| mm, |orientation error| rad) of |P_f - P_a|: code 0 within the
    bounds, 1 position beyond ``max_mm``, 2 orientation beyond ``max_rad``. Compiled: the
    offline simulator stops a member with this same test (closed_loop)."""
    e_pos = e_ori = 0.0
    for j in range(3):
        e_pos += (reference_pose[j] - tool_pose[j]) ** 2
        e_ori += (reference_pose[3 + j] - tool_pose[3 + j]) ** 2
    e_pos, e_ori = np.sqrt(e_pos), np.sqrt(e_ori)
    code = 1 if e_pos > max_mm else (2 if e_ori > max_rad else 0)
    return code, e_pos, e_ori


def following_error_reason(
    step: int, reference_pose, tool_pose, max_mm: float, max_rad: float
) -> str:
    """'' or why the period must hold: |P_f - P_a| beyond the position or orientation bound."""
    code, e_pos, e_ori = following_error(
        np.asarray(reference_pose, dtype=float),
        np.asarray(tool_pose, dtype=float),
        float(max_mm),
        float(max_rad),
    )
    if code == 1:
        return f"following error {e_pos:.3f} mm exceeds {max_mm:g} mm at step {step}"
    if code == 2:
        return f"following error {e_ori:.5f} rad exceeds {max_rad:g} rad at step {step}"
    return ""


class ResetResult(NamedTuple):
    """The answer to a reset: success, the sentence for the caller, and the law's fresh state
    (zero accumulated error, warm start at the actual platform pose; None when refused)."""

    success: bool
    message: str
    state: ControlLawState | None


class Supervisor:
    """Mode, hold reason, resume shift and blend, watchdog and running error sums of one
    controller. ``step`` arguments are the controller's step counter (instants processed);
    the reference index of a step is ``step - shift``."""

    def __init__(
        self,
        period_s: float,
        max_following_mm: float,
        max_following_rad: float,
        feedback_timeout_s: float,
        resume_blend_s: float,
        reference_timeout_periods: int = 3,
    ) -> None:
        self.period_s = period_s
        self.reference_timeout_periods = reference_timeout_periods
        self.missing_periods = 0  # periods in a row without their reference sample
        self.max_following_mm = max_following_mm
        self.max_following_rad = max_following_rad
        self.feedback_timeout_s = feedback_timeout_s
        self.resume_blend_s = resume_blend_s
        self.mode = IDLE
        self.hold_reason = ""
        self.hold_index = 0  # reference index at which HOLD began
        self.holds = 0
        self.shift = 0  # reference index = step - shift (non-zero after a resume)
        self.blend: tuple[np.ndarray, int, int] | None = None  # (offset, first step, steps)
        self.samples = 0
        self.sum_p = self.sum_o = self.max_p = self.max_o = 0.0
        self.last_reading_s: float | None = None
        self.stale_reading_s: float | None = None  # last reading found too old by a check
        self.stale_found_at = 0.0  # ... and when
        following_error(np.zeros(6), np.zeros(6), 1.0, 1.0)  # compiled now, not in a period

    def reference_index(self, step: int) -> int:
        return step - self.shift

    # -- faults -----------------------------------------------------------------------------------
    def hold(self, reason: str, step: int) -> bool:
        """Enter HOLD (True), or False if already held: the first reason stands, counted once."""
        if self.mode == HOLD:
            return False
        self.mode = HOLD
        self.hold_reason = reason
        self.hold_index = self.reference_index(step)
        self.holds += 1
        return True

    def estop(self, source: str, step: int) -> bool:
        return self.hold(f"e-stop ({source})", step)

    def reference_missing(self, step: int) -> bool:
        """A period came (RUNNING) and its reference sample is not there. True: command zero
        motion this period (the path waits); False: the supervisor has just held (after
        ``reference_timeout_periods`` such periods in a row), or is not RUNNING."""
        if self.mode != RUNNING:
            return False
        self.missing_periods += 1
        if self.missing_periods < self.reference_timeout_periods:
            return True
        index = self.reference_index(step)
        self.hold(f"reference for step {index} missing for {self.missing_periods} periods", step)
        return False

    def reading_arrived(self, now: float) -> None:
        self.last_reading_s = now

    def check_feedback(self, now: float, step: int) -> bool:
        """The feedback watchdog, called every period: True when it has just held."""
        # Armed once the loop is established (100 periods processed): start-up, while the other
        # processes are still loading, has gaps that are not a fault.
        if (
            self.mode != RUNNING
            or self.last_reading_s is None
            or self.samples < WATCHDOG_ARM_SAMPLES
        ):
            return False
        limit = self.feedback_timeout_s
        silent = now - self.last_reading_s
        if silent <= limit:
            return False
        # Trip on a check at least one period after the one that first found the same last
        # reading too old: when this process (or the whole VM) was held up, readings wait in its
        # queue and are taken in between; only a driver that stays silent trips it (measured
        # here: single 60 ms stalls under load, with the driver publishing all along).
        if self.stale_reading_s != self.last_reading_s:
            self.stale_reading_s, self.stale_found_at = self.last_reading_s, now
            return False
        if now - self.stale_found_at < self.period_s:  # a late timer firing twice in a row
            return False
        return self.hold(
            f"feedback lost: no scale reading for {silent * 1e3:.1f} ms "
            f"(limit {limit * 1e3:.0f} ms)",
            step,
        )

    # -- a period ---------------------------------------------------------------------------------
    def blended(self, step: int, ref: ReferenceSample) -> ReferenceSample:
        """The reference of ``step`` after a resume: offset by what remains of the blend (the
        increment carries the offset's share of this period); ``ref`` itself otherwise."""
        if self.blend is None:
            return ref
        offset, first, steps = self.blend
        j = step - first
        if j >= steps:
            self.blend = None
            return ref
        return ref._replace(
            pose=ref.pose + offset * (1.0 - j / steps), increment=ref.increment - offset / steps
        )

    def check_period(self, step: int, reference_pose, tool_pose, fk_converged: bool) -> bool:
        """After the law ran for ``step``: True (and HOLD) when its result must not be used."""
        if not fk_converged:
            self.hold(
                f"forward kinematics did not converge at step {step} (residual leg lengths)", step
            )
            return True
        why = following_error_reason(
            step, reference_pose, tool_pose, self.max_following_mm, self.max_following_rad
        )
        if why:
            self.hold(why, step)
            return True
        return False

    def period_done(self, eps_p: float, eps_o: float, final: bool) -> None:
        """A period whose command goes out: mode, and the running sums of |E_r|, |E_or|."""
        self.mode = FINISHED if final else RUNNING
        self.missing_periods = 0
        self.samples += 1
        self.sum_p += eps_p
        self.sum_o += eps_o
        self.max_p, self.max_o = max(self.max_p, eps_p), max(self.max_o, eps_o)

    def indices(self) -> tuple[float, float, float, float]:
        """Running IAE (mean) and Er,max of position and orientation (0 before any period)."""
        if not self.samples:
            return 0.0, 0.0, self.max_p, self.max_o
        return self.sum_p / self.samples, self.sum_o / self.samples, self.max_p, self.max_o

    # -- leaving HOLD -----------------------------------------------------------------------------
    def reset(
        self, now: float, step: int, tool_pose, platform_pose, held_reference_pose
    ) -> ResetResult:
        """Resume from HOLD at ``step``, from the actual ``tool_pose`` / ``platform_pose`` (None:
        not known); ``held_reference_pose`` is the pose of the sample where it held (None if it
        is not kept). Refused when not held or when the readings are stale."""
        if self.mode != HOLD:
            return ResetResult(False, "not in HOLD: nothing to reset", None)
        fresh = self.last_reading_s is not None and (
            now - self.last_reading_s < max(3 * self.period_s, 0.5)
        )
        if not fresh or tool_pose is None or held_reference_pose is None:
            return ResetResult(
                False, "cannot resume: no fresh scale readings (is the card driver running?)", None
            )
        # Resume the path where it was left, from where the machine actually is: the reference
        # starts at the actual pose and blends back onto the path; the accumulated error
        # restarts at zero, so the command does not jump.
        self.shift = step - self.hold_index
        self.missing_periods = 0
        offset = tool_pose - held_reference_pose
        steps = max(1, int(round(self.resume_blend_s / self.period_s)))
        self.blend = (offset, step, steps)
        self.mode = RUNNING
        message = (
            f"resumed from '{self.hold_reason}' at path sample {self.hold_index}, offset "
            f"{np.linalg.norm(offset[:3]):.4f} mm blended out over {steps} periods"
        )
        self.hold_reason = ""
        return ResetResult(True, message, initial_control_state(platform_pose))
