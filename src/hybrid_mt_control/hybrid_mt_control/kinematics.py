"""Kinematics of the hybrid machine tool's 6-leg parallel platform (Chin & Chen 2007, Sec. 2).

ROS-free: numpy arrays in and out, the per-pose laws compiled with numba. Every public
function accepts a leading batch axis ``...``. One concept in one file (about 700 lines): the
geometry, Eq. 2's rotation, inverse kinematics with its Jacobian and forward kinematics share
the joint tables and the compiled per-pose kernels; split, each part would import the others'
internals.

Conventions
-----------
* A platform pose is an array ``[..., 6] = (x_mm, y_mm, z_mm, alpha_rad, beta_rad, gamma_rad)``:
  the platform centroid in base coordinates and the three angles of Eq. 2.
* Leg lengths are arrays ``[..., 6]`` in mm, leg ``i`` (``leg_1`` .. ``leg_6``) joins base joint
  ``i`` (Eq. 3) to platform joint ``i`` (Eq. 1).
* Eq. 2 is implemented element by element as printed. It equals the product of elementary
  rotations ``Rx(alpha) @ Ry(-beta) @ Rz(gamma)`` and is orthonormal with det +1.

Equations implemented
---------------------
* Eq. 1: ``bE_i = bT_e eE_i`` with ``eE_i = (Le cos phi_i, Le sin phi_i, 0)``.
* Eq. 2: ``bT_e`` (``rotation_columns``, compiled; ``rotation_matrix`` for arrays), columns n, o,
a and translation p = (x, y, z).
* Eq. 3: ``bB_i = (Lb cos theta_i, Lb sin theta_i, 0)``.
* Eq. 4: ``L_i = |bE_i - bB_i|`` (``inverse_kinematics``).
* Eq. 5-7: Newton iteration on ``F_i(P) = |bE_i - bB_i|^2 - L_i^2 = 0`` with the analytic
  Jacobian ``dF_i/dP = 2 L_i(P) dL_i/dP`` (``forward_kinematics``).
* Eq. 13: tool pose = platform pose + (base_x, base_y, 0, 0, 0, 0) (``tool_pose``).

Joint pairing (see docs/kinematics.md)
--------------------------------------
The paper gives radii and the 18 deg angle of each joint pair but not which platform joint each
leg reaches. Putting platform joint i at the same angle as base joint i makes every leg lie in a
radial plane, so a rotation about z (gamma) changes no leg length to first order at level poses;
the two joint hexagons are then similar, and the Jacobian is singular at every pose. The default
``"offset_60"`` layout is the usual 6-6 Stewart layout: base pairs centred at 0/120/240 deg
(+/-9 deg), platform pairs centred at 60/180/300 deg (+/-9 deg), each leg going from a base joint
to the nearest platform joint of the neighbouring pair (an angular span of 42 deg). Of the two
regular layouts that keep 18 deg pairs on both plates it is the better conditioned (condition
number 3.4..4.1 over the whole stroke against ~8..17 for ``"swapped"``), and unlike ``"swapped"``
its legs do not intersect each other at symmetric poses.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

__all__ = [
    "LEG_NAMES",
    "PAIRINGS",
    "FKResult",
    "KinematicsError",
    "PlatformGeometry",
    "check_pose",
    "condition_number",
    "flat_batch",
    "forward_kinematics",
    "home_pose",
    "inverse_kinematics",
    "leg_jacobian",
    "orientation_quaternion",
    "rotation_columns",
    "rotation_matrix",
    "rotation_matrix_derivatives",
    "stroke_violations",
    "tool_pose",
]

LEG_NAMES = tuple(f"leg_{i}" for i in range(1, 7))

#: Platform-joint angular offset (deg) from the base joint of the same leg, for the first and the
#: second joint of each base pair; the base pairs are centred at 0/120/240 deg.
PAIRINGS = {
    # Platform pairs centred at 60/180/300 deg; base joint c-9 -> platform joint c-51, base joint
    # c+9 -> platform joint c+51 (nearest joint of the neighbouring pair). Regular.
    "offset_60": (-42.0, +42.0),
    # Platform pairs centred at the same angles as the base pairs, the two joints of each pair
    # swapped so the two legs of a pair cross (c-9 -> c+9, c+9 -> c-9). Regular, weaker in gamma.
    "swapped": (+18.0, -18.0),
    # Platform joint i at the same angle as base joint i. SINGULAR (gamma); kept for tests/docs.
    "same_angle": (0.0, 0.0),
}


class KinematicsError(ValueError):
    """A pose that the platform cannot or must not take (stroke limit, singular, non-finite)."""


@dataclass(frozen=True)
class PlatformGeometry:
    """Geometry and limits of the parallel platform (paper Sec. 4.1), lengths in mm.

    ``joint_separation_deg`` is the angular separation of the two joints inside each joint pair,
    on the base (theta, Eq. 3) and on the platform (phi, Eq. 1). ``pairing`` selects which
    platform joint each leg reaches (keys of ``PAIRINGS``; default ``"offset_60"``, see module
    docstring). ``max_condition_number`` bounds the condition number returned by
    ``condition_number`` (dimensionless Jacobian). The default 20 is about 5x the worst value
    measured anywhere inside the stroke with the default layout (4.09); at 20, a 1 um leg error
    (optical-scale resolution) maps to at most ~9 um of pose error.
    """

    base_radius_mm: float = 150.0
    platform_radius_mm: float = 120.0
    joint_separation_deg: float = 18.0
    stroke_min_mm: float = 258.0
    stroke_max_mm: float = 308.0
    max_condition_number: float = 20.0
    pairing: str = "offset_60"

    def __post_init__(self) -> None:
        if self.pairing not in PAIRINGS:
            raise ValueError(
                f"unknown pairing {self.pairing!r}; expected one of {sorted(PAIRINGS)}"
            )
        if not 0.0 < self.stroke_min_mm < self.stroke_max_mm:
            raise ValueError(
                "stroke limits must satisfy 0 < min < max, got "
                f"{self.stroke_min_mm}..{self.stroke_max_mm} mm"
            )
        if self.base_radius_mm <= 0.0 or self.platform_radius_mm <= 0.0:
            raise ValueError("radii must be positive")

    @property
    def stroke_mid_mm(self) -> float:
        """Middle of the leg stroke, mm."""
        return 0.5 * (self.stroke_min_mm + self.stroke_max_mm)

    @property
    def base_angles_rad(self) -> np.ndarray:
        """theta_i [6] of Eq. 3 (rad): pairs centred at 0/120/240 deg, +/- half the separation."""
        return _joint_tables(self)[0]

    @property
    def platform_angles_rad(self) -> np.ndarray:
        """phi_i [6] of Eq. 1 (rad): the platform joint reached by leg i (depends on
        ``pairing``)."""
        return _joint_tables(self)[1]

    @property
    def base_joints(self) -> np.ndarray:
        """bB_i [6, 3] (Eq. 3), base coordinates, mm. Read-only."""
        return _joint_tables(self)[2]

    @property
    def platform_joints(self) -> np.ndarray:
        """eE_i [6, 3] (Eq. 1), platform frame, mm (z = 0: joints lie in the platform plane).
        Read-only."""
        return _joint_tables(self)[3]

    def home_pose(self) -> np.ndarray:
        """Level, centred pose [6] whose six legs are all at mid-stroke.

        At a level centred pose every leg has the same horizontal span h, so
        z_home = sqrt(L_mid^2 - h^2). Default geometry: z_home = 264.4659 mm (L_mid = 283 mm).
        """
        b = self.base_joints[0]
        e = self.platform_joints[0]
        h2 = (e[0] - b[0]) ** 2 + (e[1] - b[1]) ** 2
        z = np.sqrt(self.stroke_mid_mm**2 - h2)
        return np.array([0.0, 0.0, z, 0.0, 0.0, 0.0])


@functools.lru_cache(maxsize=32)
def _joint_tables(geometry: PlatformGeometry) -> tuple[np.ndarray, ...]:
    """(theta [6], phi [6], bB [6, 3], eE [6, 3]) of a geometry, computed once, read-only."""
    half = 0.5 * geometry.joint_separation_deg
    centres_deg = np.repeat([0.0, 120.0, 240.0], 2)
    theta = np.deg2rad(centres_deg + np.tile([-half, +half], 3))
    phi = theta + np.deg2rad(np.tile(PAIRINGS[geometry.pairing], 3))
    zeros = np.zeros(6)
    rb, re = geometry.base_radius_mm, geometry.platform_radius_mm
    base = np.stack([rb * np.cos(theta), rb * np.sin(theta), zeros], axis=-1)
    platform = np.stack([re * np.cos(phi), re * np.sin(phi), zeros], axis=-1)
    tables = (theta, phi, base, platform)
    for t in tables:
        t.setflags(write=False)
    return tables


def home_pose(geometry: PlatformGeometry | None = None) -> np.ndarray:
    """Level, centred, mid-stroke pose [6] of ``geometry`` (default geometry if None)."""
    return (geometry or PlatformGeometry()).home_pose()


# --------------------------------------------------------------------------------------------
# Eq. 2 and its derivatives
# --------------------------------------------------------------------------------------------


def _trig(alpha_rad, beta_rad, gamma_rad):
    a, b, g = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (alpha_rad, beta_rad, gamma_rad))
    )
    return np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(g), np.sin(g)


@numba.njit(cache=True)
def rotation_columns(alpha, beta, gamma):
    """Eq. 2 exactly as printed, for one pose: the columns n, o, a of bR_e as nine floats
    (n_x, n_y, n_z, o_x, o_y, o_z, a_x, a_y, a_z). Equals Rx(alpha) @ Ry(-beta) @ Rz(gamma).

    The one implementation of Eq. 2: the inverse kinematics and Jacobian (``pose_kinematics``),
    ``rotation_matrix`` and the allocation's objective coefficients call it.
    """
    ca, sa = np.cos(alpha), np.sin(alpha)
    cb, sb = np.cos(beta), np.sin(beta)
    cg, sg = np.cos(gamma), np.sin(gamma)
    sb_cg, sb_sg = sb * cg, sb * sg
    return (
        cb * cg,
        -sa * sb_cg + ca * sg,
        ca * sb_cg + sa * sg,
        -cb * sg,
        sa * sb_sg + ca * cg,
        -ca * sb_sg + sa * cg,
        -sb,
        -sa * cb,
        ca * cb,
    )


@numba.njit(cache=True)
def _rotation_batch(alpha, beta, gamma, out):
    for k in range(alpha.size):
        c = rotation_columns(alpha[k], beta[k], gamma[k])
        for j in range(3):
            out[k, 0, j] = c[3 * j]
            out[k, 1, j] = c[3 * j + 1]
            out[k, 2, j] = c[3 * j + 2]


def rotation_matrix(alpha_rad, beta_rad, gamma_rad) -> np.ndarray:
    """Rotation part of bT_e, Eq. 2 (``rotation_columns``): [..., 3, 3], columns n, o, a.

    Equals Rx(alpha) @ Ry(-beta) @ Rz(gamma); orthonormal, det +1.
    """
    a, b, g = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (alpha_rad, beta_rad, gamma_rad))
    )
    out = np.empty(a.shape + (3, 3))
    _rotation_batch(
        np.ascontiguousarray(a).reshape(-1),
        np.ascontiguousarray(b).reshape(-1),
        np.ascontiguousarray(g).reshape(-1),
        out.reshape(-1, 3, 3),
    )
    return out


def orientation_quaternion(
    alpha_rad: float, beta_rad: float, gamma_rad: float
) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w), w >= 0, of Eq. 2's rotation for one pose.

    Eq. 2 is Rx(alpha) Ry(-beta) Rz(gamma), so q = q_x(alpha) q_y(-beta) q_z(gamma) (Hamilton
    products in that order). Written out in scalars because the controller converts one pose per
    period, where a general matrix-to-quaternion call costs tens of microseconds (tested against
    scipy's ``Rotation.from_matrix(rotation_matrix(...))``).
    """
    sa, ca = math.sin(0.5 * alpha_rad), math.cos(0.5 * alpha_rad)
    sb, cb = -math.sin(0.5 * beta_rad), math.cos(0.5 * beta_rad)
    sg, cg = math.sin(0.5 * gamma_rad), math.cos(0.5 * gamma_rad)
    # q_x q_y = (sa cb, ca sb, sa sb, ca cb); then times q_z = (0, 0, sg, cg)
    x0, y0, z0, w0 = sa * cb, ca * sb, sa * sb, ca * cb
    x = x0 * cg + y0 * sg
    y = y0 * cg - x0 * sg
    z = z0 * cg + w0 * sg
    w = w0 * cg - z0 * sg
    return (x, y, z, w) if w >= 0.0 else (-x, -y, -z, -w)


def rotation_matrix_derivatives(alpha_rad, beta_rad, gamma_rad) -> np.ndarray:
    """Analytic partial derivatives of Eq. 2: [..., 3 (d/dalpha, d/dbeta, d/dgamma), 3, 3].

    Differentiated element by element from Eq. 2 (no finite differences). Useful identities,
    checked in the tests: dR/dalpha = [x]_cross R, dR/dgamma = R [z]_cross.
    """
    ca, sa, cb, sb, cg, sg = _trig(alpha_rad, beta_rad, gamma_rad)
    d = np.zeros(ca.shape + (3, 3, 3))
    da, db, dg = d[..., 0, :, :], d[..., 1, :, :], d[..., 2, :, :]
    # d/dalpha (row 1 of Eq. 2 does not depend on alpha)
    da[..., 1, 0] = -ca * sb * cg - sa * sg
    da[..., 1, 1] = ca * sb * sg - sa * cg
    da[..., 1, 2] = -ca * cb
    da[..., 2, 0] = -sa * sb * cg + ca * sg
    da[..., 2, 1] = sa * sb * sg + ca * cg
    da[..., 2, 2] = -sa * cb
    # d/dbeta
    db[..., 0, 0] = -sb * cg
    db[..., 0, 1] = sb * sg
    db[..., 0, 2] = -cb
    db[..., 1, 0] = -sa * cb * cg
    db[..., 1, 1] = sa * cb * sg
    db[..., 1, 2] = sa * sb
    db[..., 2, 0] = ca * cb * cg
    db[..., 2, 1] = -ca * cb * sg
    db[..., 2, 2] = -ca * sb
    # d/dgamma (column a of Eq. 2 does not depend on gamma)
    dg[..., 0, 0] = -cb * sg
    dg[..., 0, 1] = -cb * cg
    dg[..., 1, 0] = sa * sb * sg + ca * cg
    dg[..., 1, 1] = sa * sb * cg - ca * sg
    dg[..., 2, 0] = -ca * sb * sg + sa * cg
    dg[..., 2, 1] = -ca * sb * cg - sa * sg
    return d


# --------------------------------------------------------------------------------------------
# Inverse kinematics and Jacobian
# --------------------------------------------------------------------------------------------


def flat_batch(value, batch_shape: tuple[int, ...], tail: tuple[int, ...]) -> np.ndarray:
    """``value`` broadcast to ``batch_shape + tail`` and flattened to [members, *tail]: a
    C-contiguous float copy, the layout the compiled batch loops take (and may write into)."""
    arr = np.asarray(value, dtype=float)
    shape = tuple(batch_shape) + tuple(tail)
    if arr.shape != shape:  # broadcast_to costs more than the copy: only where it is needed
        arr = np.broadcast_to(arr, shape)
    return np.array(arr.reshape((-1,) + tuple(tail)), dtype=float, order="C")


def _as_pose(pose) -> np.ndarray:
    pose = np.asarray(pose, dtype=float)
    if pose.shape[-1:] != (6,):
        raise ValueError(
            f"pose must have shape [..., 6] (x, y, z mm; alpha, beta, gamma rad), got {pose.shape}"
        )
    return pose


# The per-pose laws below are compiled (numba, nopython) and written pose by pose: they are the
# one implementation of Eq. 1-7, called by the numpy functions of this module (any batch shape)
# and, member by member, by the closed-loop simulator of the offline tuner. At six legs the
# interpreter and call overhead of whole-array numpy dominated the tuner's run time.


@numba.njit(cache=True)
def pose_kinematics(pose, base_joints, platform_joints, lengths, jac):
    """Leg lengths (mm) of one pose [6] into ``lengths`` [6] and, if ``jac`` has six rows, the
    analytic Jacobian dL/dpose into ``jac`` [6, 6] (pass a [0, 6] array to skip it).

    Leg vector i: bE_i - bB_i = R eE_i + p - bB_i (Eq. 1-5); R eE_i = eE_x,i n + eE_y,i o, the n
    and o columns of Eq. 2 (eE_i has no z component). dL_i/dp = u_i (unit leg vector). For the
    angles, with r_i = R eE_i, dR/dalpha = [x]_x R, dR/dbeta = -[Rx(alpha) y]_x R and
    dR/dgamma = R [z]_x (Eq. 2 is Rx(alpha) Ry(-beta) Rz(gamma)), so
        dL_i/dalpha = u_i . (x cross r_i)
        dL_i/dbeta  = -u_i . ((0, cos alpha, sin alpha) cross r_i)
        dL_i/dgamma = u_i . (R (z cross eE_i))
    (checked against the element-wise derivatives of Eq. 2 and finite differences in the tests).
    """
    n0, n1, n2, o0, o1, o2, _, _, _ = rotation_columns(pose[3], pose[4], pose[5])
    ca, sa = np.cos(pose[3]), np.sin(pose[3])  # for dR/dbeta below
    want_jac = jac.shape[0] == 6
    for i in range(6):
        ex, ey = platform_joints[i, 0], platform_joints[i, 1]
        rx, ry, rz = ex * n0 + ey * o0, ex * n1 + ey * o1, ex * n2 + ey * o2
        lx = rx + (pose[0] - base_joints[i, 0])
        ly = ry + (pose[1] - base_joints[i, 1])
        lz = rz + (pose[2] - base_joints[i, 2])
        length = np.sqrt(lx * lx + ly * ly + lz * lz)
        lengths[i] = length
        if want_jac:
            ux, uy, uz = lx / length, ly / length, lz / length
            jac[i, 0], jac[i, 1], jac[i, 2] = ux, uy, uz
            jac[i, 3] = uz * ry - uy * rz
            jac[i, 4] = -(ux * (ca * rz - sa * ry) + (uy * sa - uz * ca) * rx)
            # R (z cross eE_i) = -eE_y,i n + eE_x,i o
            jac[i, 5] = (
                ux * (-ey * n0 + ex * o0) + uy * (-ey * n1 + ex * o1) + uz * (-ey * n2 + ex * o2)
            )


@numba.njit(cache=True)
def _kinematics_batch(poses, base_joints, platform_joints, lengths, jacs):
    no_jac = np.empty((0, 6))
    for k in range(poses.shape[0]):
        pose_kinematics(
            poses[k],
            base_joints,
            platform_joints,
            lengths[k],
            jacs[k] if jacs.shape[0] else no_jac,
        )


def _flat_kinematics(pose: np.ndarray, geometry: PlatformGeometry, with_jacobian: bool):
    flat = np.ascontiguousarray(pose.reshape(-1, 6))
    lengths = np.empty((flat.shape[0], 6))
    jacs = np.empty((flat.shape[0] if with_jacobian else 0, 6, 6))
    _kinematics_batch(flat, geometry.base_joints, geometry.platform_joints, lengths, jacs)
    return lengths.reshape(pose.shape), jacs.reshape(pose.shape + (6,)) if with_jacobian else None


def inverse_kinematics(pose, geometry: PlatformGeometry | None = None) -> np.ndarray:
    """Leg lengths [..., 6] in mm of platform pose(s) [..., 6] (Eq. 1-4)."""
    geometry = geometry or PlatformGeometry()
    return _flat_kinematics(_as_pose(pose), geometry, False)[0]


def leg_endpoints(pose, geometry: PlatformGeometry | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(bB [6, 3], bE [6, 3]): each leg's base joint and platform joint in base coordinates, mm,
    for one platform pose [6] (Eq. 1-3: bE_i = R eE_i + p); |bE_i - bB_i| is the leg length
    ``inverse_kinematics`` gives. For drawing the machine (the live view)."""
    geometry = geometry or PlatformGeometry()
    pose = np.asarray(pose, dtype=float)
    rotation = rotation_matrix(pose[3], pose[4], pose[5])
    platform = geometry.platform_joints @ rotation.T + pose[:3]
    return geometry.base_joints.copy(), platform


def _lengths_and_jacobian(
    pose: np.ndarray, geometry: PlatformGeometry
) -> tuple[np.ndarray, np.ndarray]:
    """Leg lengths [..., 6] (mm) and analytic Jacobian dL/dpose [..., 6, 6]."""
    return _flat_kinematics(pose, geometry, True)


def leg_jacobian(pose, geometry: PlatformGeometry | None = None) -> np.ndarray:
    """Analytic Jacobian dL_i/dpose_j [..., 6, 6]: rows legs, columns (x, y, z mm; alpha, beta,
    gamma rad).

    Units: translation columns dimensionless (mm/mm), angle columns mm/rad.
    """
    geometry = geometry or PlatformGeometry()
    return _lengths_and_jacobian(_as_pose(pose), geometry)[1]


def condition_number(pose, geometry: PlatformGeometry | None = None) -> np.ndarray:
    """2-norm condition number [...] of the dimensionless leg Jacobian.

    The angle columns of ``leg_jacobian`` (mm/rad) are divided by the platform radius (mm), i.e.
    angles are measured as arc length at the platform joints, so that all columns are
    dimensionless and the number does not depend on the choice of length unit. Exactly singular
    Jacobians give ``inf``.
    """
    geometry = geometry or PlatformGeometry()
    jac = leg_jacobian(pose, geometry)
    scale = np.array([1.0, 1.0, 1.0] + [1.0 / geometry.platform_radius_mm] * 3)
    sv = np.linalg.svd(jac * scale, compute_uv=False)
    with np.errstate(divide="ignore", invalid="ignore"):
        cond = sv[..., 0] / sv[..., -1]
    return np.where(sv[..., -1] > sv[..., 0] * 1e-15, cond, np.inf)


# --------------------------------------------------------------------------------------------
# Limits
# --------------------------------------------------------------------------------------------


def stroke_violations(leg_lengths, geometry: PlatformGeometry | None = None) -> np.ndarray:
    """Bool mask [..., 6]: True where a leg length (mm) is outside [stroke_min, stroke_max] or
    non-finite."""
    geometry = geometry or PlatformGeometry()
    lengths = np.asarray(leg_lengths, dtype=float)
    inside = (lengths >= geometry.stroke_min_mm) & (lengths <= geometry.stroke_max_mm)
    return ~inside


def check_pose(pose, geometry: PlatformGeometry | None = None) -> np.ndarray:
    """Return leg lengths [..., 6] (mm) of pose(s) [..., 6], or raise ``KinematicsError``.

    Refuses non-finite poses, leg lengths outside the stroke (message names the leg, its length
    and the limit, e.g. ``leg_3 length 312.400 mm exceeds stroke max 308.0 mm``) and poses whose
    ``condition_number`` exceeds ``geometry.max_condition_number``. For a batch the first bad
    member is reported, with its batch index.
    """
    geometry = geometry or PlatformGeometry()
    pose = _as_pose(pose)
    batch_shape = pose.shape[:-1]

    def where(flat_index: int) -> str:
        if not batch_shape:
            return ""
        index = tuple(int(i) for i in np.unravel_index(flat_index, batch_shape))
        return f"pose at batch index {index}: "

    flat_pose = pose.reshape(-1, 6)
    bad = ~np.isfinite(flat_pose).all(axis=-1)
    if bad.any():
        k = int(np.argmax(bad))
        raise KinematicsError(f"{where(k)}pose {flat_pose[k].tolist()} is not finite")

    lengths = inverse_kinematics(pose, geometry)
    flat_len = lengths.reshape(-1, 6)
    viol = stroke_violations(flat_len, geometry)
    if viol.any():
        k, leg = (int(v) for v in np.argwhere(viol)[0])
        value = flat_len[k, leg]
        if value > geometry.stroke_max_mm:
            limit = f"exceeds stroke max {geometry.stroke_max_mm:.1f} mm"
        else:
            limit = f"is below stroke min {geometry.stroke_min_mm:.1f} mm"
        raise KinematicsError(f"{where(k)}{LEG_NAMES[leg]} length {value:.3f} mm {limit}")

    cond = condition_number(flat_pose, geometry)
    too_high = ~(cond <= geometry.max_condition_number)
    if too_high.any():
        k = int(np.argmax(too_high))
        raise KinematicsError(
            f"{where(k)}pose is (near) singular: Jacobian condition number {cond[k]:.4g} "
            f"exceeds limit {geometry.max_condition_number:.4g}"
        )
    return lengths


# --------------------------------------------------------------------------------------------
# Forward kinematics
# --------------------------------------------------------------------------------------------


class FKResult(NamedTuple):
    """Result of ``forward_kinematics``; every field has the batch shape of the input.

    pose:        [..., 6] solved pose (x, y, z mm; alpha, beta, gamma rad). For members with
                 ``converged == False`` this is the last finite Newton iterate, NOT a solution.
    converged:   [...] bool, True iff residual_mm <= tol_mm.
    iterations:  [...] int, Newton steps taken (0 if the initial pose already fits).
    residual_mm: [...] max_i |IK(pose)_i - L_i| in mm (inf if it could not be evaluated).
    """

    pose: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray
    residual_mm: np.ndarray


@numba.njit(cache=True)
def solve_linear_6(a, b, x) -> bool:
    """Solve a x = b for one small dense system by Gaussian elimination with partial pivoting
    (as LAPACK's gesv); ``a`` and ``b`` are overwritten. False if a pivot is exactly zero or the
    solution is not finite. Written out because a LAPACK call costs more than the 6 x 6 solve."""
    n = b.shape[0]
    for col in range(n):
        pivot, best = col, abs(a[col, col])
        for row in range(col + 1, n):
            if abs(a[row, col]) > best:
                pivot, best = row, abs(a[row, col])
        if best == 0.0:
            return False
        if pivot != col:
            for j in range(col, n):
                a[col, j], a[pivot, j] = a[pivot, j], a[col, j]
            b[col], b[pivot] = b[pivot], b[col]
        for row in range(col + 1, n):
            factor = a[row, col] / a[col, col]
            if factor != 0.0:
                for j in range(col + 1, n):
                    a[row, j] -= factor * a[col, j]
                b[row] -= factor * b[col]
    for row in range(n - 1, -1, -1):
        acc = b[row]
        for j in range(row + 1, n):
            acc -= a[row, j] * x[j]
        x[row] = acc / a[row, row]
        if not np.isfinite(x[row]):
            return False
    return True


@numba.njit(cache=True)
def pose_forward_kinematics(
    target, start, base_joints, platform_joints, tol_mm, max_iterations, pose
):
    """Newton iteration on Eq. 5-7 for one set of leg lengths ``target`` [6] (mm) from ``start``
    [6]; the solution (or the last finite iterate) goes into ``pose`` [6].

    Returns (converged, iterations, residual_mm): F = L(P)^2 - L^2, dF/dP = 2 L(P) dL/dP,
    J_F dP = -F, P <- P + dP until max_i |L(P)_i - L_i| <= tol_mm. Fails (converged False) on
    non-finite input, a singular Jacobian, a non-finite iterate or too many steps.
    """
    for j in range(6):
        pose[j] = start[j]
    residual = np.inf
    for j in range(6):
        if not (np.isfinite(target[j]) and np.isfinite(start[j])):
            return False, 0, residual
    lengths = np.empty(6)
    jac = np.empty((6, 6))
    jac_f = np.empty((6, 6))
    rhs = np.empty(6)
    delta = np.empty(6)
    iterations = 0
    for step in range(max_iterations + 1):
        pose_kinematics(pose, base_joints, platform_joints, lengths, jac)
        res = 0.0
        for i in range(6):
            d = abs(lengths[i] - target[i])
            if not d <= res:  # also catches NaN
                res = d
        if not np.isfinite(res):
            return False, iterations, residual
        residual = res
        if res <= tol_mm:
            return True, iterations, residual
        if step == max_iterations:
            break
        for i in range(6):
            rhs[i] = -(lengths[i] ** 2 - target[i] ** 2)
            two_l = 2.0 * lengths[i]
            for j in range(6):
                jac_f[i, j] = two_l * jac[i, j]
        if not solve_linear_6(jac_f, rhs, delta):
            return False, iterations, residual
        for j in range(6):
            if not np.isfinite(pose[j] + delta[j]):
                return False, iterations, residual
        for j in range(6):
            pose[j] += delta[j]
        iterations += 1
    return False, iterations, residual


@numba.njit(cache=True)
def _forward_kinematics_batch(
    targets,
    starts,
    base_joints,
    platform_joints,
    tol_mm,
    max_iterations,
    poses,
    converged,
    iterations,
    residual,
):
    for k in range(targets.shape[0]):
        converged[k], iterations[k], residual[k] = pose_forward_kinematics(
            targets[k], starts[k], base_joints, platform_joints, tol_mm, max_iterations, poses[k]
        )


@numba.njit(cache=True, parallel=True)
def _forward_kinematics_batch_parallel(
    targets,
    starts,
    base_joints,
    platform_joints,
    tol_mm,
    max_iterations,
    poses,
    converged,
    iterations,
    residual,
):
    for k in numba.prange(targets.shape[0]):
        converged[k], iterations[k], residual[k] = pose_forward_kinematics(
            targets[k], starts[k], base_joints, platform_joints, tol_mm, max_iterations, poses[k]
        )


#: Batches at least this large are solved on all cores (below it, starting the threads costs
#: more than it saves; measured break-even about 100 poses).
PARALLEL_FK_BATCH = 512


def forward_kinematics(
    leg_lengths,
    geometry: PlatformGeometry | None = None,
    initial_pose=None,
    tol_mm: float = 1e-9,
    max_iterations: int = 50,
) -> FKResult:
    """Platform pose(s) from leg lengths [..., 6] (mm) by Newton iteration on Eq. 5-7.

    Solves F_i(P) = |bE_i(P) - bB_i|^2 - L_i^2 = 0 with J_F = 2 diag(L(P)) dL/dP (analytic),
    J_F dP = -F, P <- P + dP, warm-started from ``initial_pose`` ([..., 6] or [6], normally the
    previous pose; default the home pose). Each member stops as soon as its leg-length residual
    max|IK(P) - L| <= tol_mm. Members that do not converge within ``max_iterations`` steps, whose
    Jacobian is singular or whose iterate becomes non-finite are returned with converged=False and
    their last finite iterate (which, after a divergence near a singularity, can be far from any
    meaningful pose: always check ``converged``); this function does not raise for unreachable leg
    lengths. The FK solution is not unique (paper Sec. 2.2): Newton returns the assembly mode
    nearest the start, which is why a warm start matters.
    """
    geometry = geometry or PlatformGeometry()
    lengths = np.asarray(leg_lengths, dtype=float)
    if lengths.shape[-1:] != (6,):
        raise ValueError(f"leg_lengths must have shape [..., 6], got {lengths.shape}")
    start = geometry.home_pose() if initial_pose is None else _as_pose(initial_pose)
    batch_shape = np.broadcast_shapes(lengths.shape[:-1], start.shape[:-1])
    target = flat_batch(lengths, batch_shape, (6,))
    starts = flat_batch(start, batch_shape, (6,))
    n = target.shape[0]
    pose = np.empty((n, 6))
    converged = np.zeros(n, dtype=np.bool_)
    iterations = np.zeros(n, dtype=np.int64)
    residual = np.full(n, np.inf)
    solve = (
        _forward_kinematics_batch_parallel if n >= PARALLEL_FK_BATCH else _forward_kinematics_batch
    )
    solve(
        target,
        starts,
        geometry.base_joints,
        geometry.platform_joints,
        float(tol_mm),
        int(max_iterations),
        pose,
        converged,
        iterations,
        residual,
    )
    return FKResult(
        pose=pose.reshape(batch_shape + (6,)),
        converged=converged.reshape(batch_shape),
        iterations=iterations.reshape(batch_shape),
        residual_mm=residual.reshape(batch_shape),
    )


# --------------------------------------------------------------------------------------------
# Hybrid machine (Eq. 13)
# --------------------------------------------------------------------------------------------


def tool_pose(base_xy_mm, platform_pose) -> np.ndarray:
    """Tool pose [..., 6] = platform pose + (base_x_mm, base_y_mm, 0, 0, 0, 0) (Eq. 13)."""
    base_xy = np.asarray(base_xy_mm, dtype=float)
    if base_xy.shape[-1:] != (2,):
        raise ValueError(f"base_xy_mm must have shape [..., 2], got {base_xy.shape}")
    platform_pose = _as_pose(platform_pose)
    offset = np.concatenate([base_xy, np.zeros(base_xy.shape[:-1] + (4,))], axis=-1)
    return platform_pose + offset
