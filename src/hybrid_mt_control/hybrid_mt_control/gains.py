"""The gains of Table 1 (with Kp, our departure) and the three control levels (US, CCS, CCPM),
without the law's compiled kernels: what the gains file, the preflight and the tuner's command
line need, at the cost of numpy alone. control_law re-exports all of it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "GAIN_AXES",
    "GAIN_FAMILIES",
    "LEVELS",
    "LEVEL_CCPM",
    "LEVEL_CCS",
    "LEVEL_NAMES",
    "LEVEL_US",
    "Gains",
]

LEVEL_US, LEVEL_CCS, LEVEL_CCPM = 0, 1, 2
LEVELS = {"US": LEVEL_US, "CCS": LEVEL_CCS, "CCPM": LEVEL_CCPM}
LEVEL_NAMES = {v: k for k, v in LEVELS.items()}
GAIN_AXES = ("x", "y", "z", "alpha", "beta", "gamma")
#: The gain families, in the order of the fields of :class:`Gains`.
GAIN_FAMILIES = ("kc", "ke", "kv", "kp")
#: Gains' kp when none is given (replaced by zeros shaped as kc).
_NO_KP = np.zeros(0)


@dataclass(frozen=True)
class Gains:
    """The 18 gains of Table 1 and our 6 Kp, each [..., 6] ordered x, y, z, alpha, beta, gamma.

    kc: conventional tracking gains (card units per mm or rad of accumulated error);
    ke: cross-coupling gains (per mm or rad of contour error);
    kv: speed pre-compensation gains (per mm or rad of reference increment per period);
    kp: proportional gains on the tracking error P_f - P_a (card units per mm or rad); a
    departure from the paper (law profile ``tracking_p``); zero is the paper's law. Optional:
    omitted, it is zero.
    A leading batch axis holds a GA population of gain sets.
    """

    kc: np.ndarray
    ke: np.ndarray
    kv: np.ndarray
    kp: np.ndarray = field(default_factory=lambda: _NO_KP)

    def __post_init__(self) -> None:
        if self.kp is _NO_KP:
            object.__setattr__(self, "kp", np.zeros(np.shape(self.kc)))
        shapes = set()
        for name in GAIN_FAMILIES:
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape[-1:] != (6,):
                raise ValueError(f"gains {name} must have shape [..., 6], got {arr.shape}")
            if not np.isfinite(arr).all():
                raise ValueError(f"gains {name} must be finite, got {arr.tolist()}")
            object.__setattr__(self, name, arr)
            shapes.add(arr.shape)
        if len(shapes) != 1:
            raise ValueError(f"kc, ke, kv, kp must have the same shape, got {sorted(shapes)}")

    @classmethod
    def zeros(cls, batch_shape: tuple[int, ...] = ()) -> "Gains":
        z = np.zeros(batch_shape + (6,))
        return cls(z, z.copy(), z.copy(), z.copy())

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return self.kc.shape[:-1]

    def at_level(self, level: int) -> "Gains":
        """These gains with those that ``level`` does not use set to zero (Table 1). Kp is kept at
        every level: with Kc it belongs to US, the uncoupled servo loops."""
        if level not in LEVEL_NAMES:
            raise ValueError(
                f"unknown control level {level}; expected one of {sorted(LEVEL_NAMES)}"
            )
        ke = self.ke if level >= LEVEL_CCS else np.zeros_like(self.ke)
        kv = self.kv if level >= LEVEL_CCPM else np.zeros_like(self.kv)
        return Gains(self.kc, ke, kv, self.kp)

    def level(self) -> int:
        """The Table 1 level these gains form (all members must agree)."""
        if np.any(self.kv != 0.0):
            return LEVEL_CCPM
        if np.any(self.ke != 0.0):
            return LEVEL_CCS
        return LEVEL_US

    def member(self, index) -> "Gains":
        return Gains(self.kc[index], self.ke[index], self.kv[index], self.kp[index])

    def as_dict(self) -> dict[str, float]:
        """{"kc_x": ..., ..., "kv_gamma": ..., "kp_x": ..., "kp_gamma": ...} of a single gain
        set."""
        if self.batch_shape:
            raise ValueError("as_dict needs a single gain set")
        return {
            f"{name}_{axis}": float(getattr(self, name)[i])
            for name in GAIN_FAMILIES
            for i, axis in enumerate(GAIN_AXES)
        }

    @classmethod
    def from_dict(cls, values: dict[str, float]) -> "Gains":
        """The inverse of :meth:`as_dict`; a missing gain is zero (no kp_*: the paper's law)."""
        arrays = {
            name: np.array([float(values.get(f"{name}_{axis}", 0.0)) for axis in GAIN_AXES])
            for name in GAIN_FAMILIES
        }
        return cls(**arrays)
