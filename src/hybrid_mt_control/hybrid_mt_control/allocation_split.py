"""How the splitter hands the allocation its step and turns mu into axis commands, ROS-free.

Two readings of the paper, each a setting of the machine file (``ik_splitter`` section) that the
ik_splitter node and the closed-loop simulator both take (docs/allocation.md, "Split and input"):

``allocation_input``
    ``command``: the allocation is asked for the controller's command Dp(n+1) (Sec. 4.3 step 5),
    as the displacement it makes in one period: ``command * v * T`` with v the velocity gain
    through which each coordinate moves (:func:`command_displacement`).
    ``reference``: the planned reference increment P_f(n+1) - P_f(n) (the Eq. 8 reading).

``split``
    ``literal``: Eq. 24-26 as written: the platform's x-y share ``(1 - mu) U`` goes through the
    leg Jacobian in the card units of the x-y command, so the legs (velocity gain about 0.26 mm/s
    per unit) move it faster than the base would (0.18 / 0.17): mu < 1 raises the x-y loop gain.
    ``plant_normalised``: that share is first converted with the plants' velocity gains,
    ``(1 - mu) U v_base / v_leg``, so a card unit of x-y command moves the tool as far whichever
    way it goes and the allocation leaves the loop gain alone.

The velocity gains are the identified models' mid-band gains (:data:`PAPER_VELOCITY_GAINS`).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "ALLOCATION_INPUTS",
    "BASE_X_TF",
    "BASE_Y_TF",
    "LEG_TF",
    "PAPER_VELOCITY_GAINS",
    "SPLITS",
    "command_displacement",
    "displacement_per_command",
    "velocity_gain",
    "xy_leg_scale",
]

SPLITS = ("plant_normalised", "literal")
ALLOCATION_INPUTS = ("command", "reference")

# (numerator, denominator) coefficients in descending powers of s; command -> displacement [mm].
#: Eq. 15, identical for all six legs.
LEG_TF: tuple[tuple[float, ...], tuple[float, ...]] = (
    (0.1479, 3.161, 297.8),
    (1.0, 18.79, 1142.0, 651.2),
)
#: Eq. 16, XY-base X axis.
BASE_X_TF: tuple[tuple[float, ...], tuple[float, ...]] = (
    (0.237, 9.691, 462.2),
    (1.0, 12.79, 2526.0, 43.27),
)
#: Eq. 17, XY-base Y axis (numerator degree 3 < denominator degree 4: strictly proper).
BASE_Y_TF: tuple[tuple[float, ...], tuple[float, ...]] = (
    (0.2041, 19.76, 878.7, 18840.0),
    (1.0, 48.05, 2865.0, 110900.0, 9507.0),
)


def velocity_gain(model: tuple[tuple[float, ...], tuple[float, ...]]) -> float:
    """mm/s per card unit: b0 / a1, the model as the integrator it is between its slow pole
    (0.017-0.58 rad/s) and its resonance (34-50 rad/s), where a held command acts."""
    num, den = model
    if len(den) < 2 or den[-2] == 0.0:
        raise ValueError(f"velocity gain needs a nonzero s^1 denominator coefficient, got {den}")
    return float(num[-1]) / float(den[-2])


#: (legs 1-6, base x, base y), mm/s per card unit: 0.2608, 0.1830, 0.1699.
PAPER_VELOCITY_GAINS = np.array(
    [velocity_gain(LEG_TF)] * 6 + [velocity_gain(BASE_X_TF), velocity_gain(BASE_Y_TF)]
)


def _check_split(split: str) -> None:
    if split not in SPLITS:
        raise ValueError(f"split must be one of {list(SPLITS)}, got {split!r}")


def xy_leg_scale(split: str, velocity_gains=PAPER_VELOCITY_GAINS) -> np.ndarray:
    """[6, 2]: the factor on the platform's x (column 0) and y share before leg i's Jacobian row
    (:func:`control_law.split_period`): 1 (literal) or v_base_j / v_leg_i (plant_normalised)."""
    _check_split(split)
    v = np.asarray(velocity_gains, dtype=float)
    if v.shape != (8,) or not (np.isfinite(v).all() and (v > 0.0).all()):
        raise ValueError(f"velocity_gains must be 8 positive finite numbers, got {v.tolist()}")
    if split == "literal":
        return np.ones((6, 2))
    return v[None, 6:] / v[:6, None]


def displacement_per_command(split: str, period_s: float, velocity_gains=PAPER_VELOCITY_GAINS):
    """[6]: mm (rad) a card unit of each task coordinate's command moves the tool in one period
    through the platform (:func:`command_displacement` is the command times this)."""
    _check_split(split)
    v = np.asarray(velocity_gains, dtype=float)
    leg = float(np.mean(v[:6]))
    xy = v[6:] if split == "plant_normalised" else (leg, leg)
    return np.array([*xy, leg, leg, leg, leg]) * float(period_s)


def command_displacement(
    command, split: str, period_s: float, velocity_gains=PAPER_VELOCITY_GAINS
) -> np.ndarray:
    """[..., 6] mm, rad: how far the command [..., 6] (card units) moves the tool in one period
    if the platform took all of it: x-y at the base's velocity gain (plant_normalised) or the
    legs' (literal), z and the rotations at the legs'."""
    return np.asarray(command, dtype=float) * displacement_per_command(
        split, period_s, velocity_gains
    )
