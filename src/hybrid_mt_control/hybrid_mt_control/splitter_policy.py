"""The splitter's limits on a period's axis commands, ROS-free and compiled: the one policy the
ik_splitter node and the closed-loop simulator both apply (docs/safety.md).

A period's commands go out only if every value is finite and within the per-period limit of its
axis (a speed limit, card units), and no leg at a stroke end is driven further out. Otherwise
the period's axis command is a stop: every axis zero (the card would go on with its previous
command until its watchdog if nothing were sent).

The platform's workspace band (:func:`band_limited_mu`): the allocation may give the platform
an x-y share only as far as its x-y offset stays within +/- ``platform_xy_band_mm`` of centre
(Eq. 14 looks one step ahead, so a long straight segment would otherwise walk it to a stroke
end); a platform already outside the band (drift: its x-y is not servoed) is a stop.
"""

from __future__ import annotations

import numba
import numpy as np

from hybrid_mt_control.validation import JOINTS as JOINT_NAMES

#: Refusal codes of :func:`axis_command_refusal`.
ACCEPTED, AT_STROKE_END, BEYOND_LIMIT = 0, 1, 2
AXIS_XY = ("x", "y")
#: A platform more than this fraction of its band beyond the band is a stop. Between the band
#: and this, outward shares are refused (mu = 1 on that axis): the legs' own tracking error
#: carries a platform held at the edge a little past it.
BAND_TOLERANCE = 0.05


@numba.njit(cache=True)
def band_limited_mu(mu, full_share_mm, platform_xy, band_mm, out):
    """``out`` [2]: ``mu`` [2] raised on each axis j where the platform's share (1 - mu_j)
    ``full_share_mm[j]`` (the period's x-y step if the platform took all of it, mm) would carry
    its offset ``platform_xy[j]`` outward beyond +/- ``band_mm``. Returns the number of axes
    raised, or -1 - j when axis j is beyond the band by more than BAND_TOLERANCE of it (no
    allocation brings it back)."""
    raised = 0
    for j in range(2):
        out[j] = mu[j]
    for j in range(2):
        if abs(platform_xy[j]) > band_mm * (1.0 + BAND_TOLERANCE):
            return -1 - j
    for j in range(2):
        offset = platform_xy[j]
        share = (1.0 - mu[j]) * full_share_mm[j]
        end = offset + share
        if abs(end) > band_mm and share * end > 0.0:  # outward past the band
            room = band_mm - offset if share > 0.0 else -band_mm - offset
            out[j] = min(1.0, max(mu[j], 1.0 - room / full_share_mm[j]))
            raised += 1
    return raised


def band_text(step: int, axis: int, platform_xy, band_mm: float) -> str:
    """The stop's sentence when ``band_limited_mu`` returned -1 - axis."""
    name = AXIS_XY[axis]
    return (
        f"step {step}: platform {name} offset {float(platform_xy[axis]):.3f} mm is outside its "
        f"band +/-{band_mm:g} mm (platform_xy_band_mm, {BAND_TOLERANCE:.0%} tolerance): no "
        "allocation brings it back"
    )


@numba.njit(cache=True)
def axis_command_refusal(
    leg_command, base_command, leg_lengths, max_leg, max_base, stroke_min, stroke_max
):
    """(code, axis): ACCEPTED and -1, or why the commands of the period must not go out and the
    first axis (0..7, JOINT_NAMES order) that says so. Stroke ends are checked first."""
    for i in range(6):
        v = leg_command[i]
        if (leg_lengths[i] >= stroke_max and v > 0.0) or (
            leg_lengths[i] <= stroke_min and v < 0.0
        ):
            return AT_STROKE_END, i
    for i in range(8):
        v = leg_command[i] if i < 6 else base_command[i - 6]
        limit = max_leg if i < 6 else max_base
        if not (np.isfinite(v) and abs(v) <= limit):
            return BEYOND_LIMIT, i
    return ACCEPTED, -1


def refusal_text(
    step: int,
    code: int,
    axis: int,
    leg_command,
    base_command,
    leg_lengths,
    max_leg: float,
    max_base: float,
    stroke_min: float,
    stroke_max: float,
) -> str:
    """The sentence the node logs and puts in /diagnostics for a refusal ('' if accepted)."""
    if code == ACCEPTED:
        return ""
    name = JOINT_NAMES[axis]
    value = float(leg_command[axis] if axis < 6 else base_command[axis - 6])
    if code == AT_STROKE_END:
        return (
            f"step {step}: {name} at {float(leg_lengths[axis]):.3f} mm is at its stroke end "
            f"[{stroke_min:g}, {stroke_max:g}] mm and the command {value:.6g} drives it further"
        )
    limit = max_leg if axis < 6 else max_base
    return f"step {step}: {name} command {value:.6g} beyond limit {limit:g}"


class AllocationBreaker:
    """The allocation service's circuit breaker. Closed: each period asks the service and waits
    up to its budget. A request that times out opens it: the following periods take the
    fallback mu = (1, 1) at once instead of each waiting the whole budget for a service that is
    gone (a killed process still looks available for seconds), and a probe request goes out
    every ``probe_period_s``; the first answer to a probe closes it again. Methods return True
    when the state changed (the node then reports it at once)."""

    def __init__(self, probe_period_s: float) -> None:
        self.probe_period_s = probe_period_s
        self.open = False
        self.trips = 0
        self.probes = 0
        self.next_probe_s = 0.0

    @property
    def state(self) -> str:
        return "open" if self.open else "closed"

    def timed_out(self, now_s: float) -> bool:
        if self.open:
            return False
        self.open = True
        self.trips += 1
        self.next_probe_s = now_s + self.probe_period_s
        return True

    def probe_due(self, now_s: float) -> bool:
        """Open and a probe is due (it is then counted and the next one scheduled)."""
        if not self.open or now_s < self.next_probe_s:
            return False
        self.probes += 1
        self.next_probe_s = now_s + self.probe_period_s
        return True

    def answered(self) -> bool:
        if not self.open:
            return False
        self.open = False
        return True
