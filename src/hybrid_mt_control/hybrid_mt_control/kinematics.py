"""Kinematics of the hybrid machine tool's 6-leg parallel platform (Chin & Chen 2007, Sec. 2).

ROS-free, plain numpy. Every function accepts a leading batch axis ``...``.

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
* Eq. 2: ``bT_e`` (``rotation_matrix``), columns n, o, a and translation p = (x, y, z).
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
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = [
    "LEG_NAMES",
    "PAIRINGS",
    "FKResult",
    "KinematicsError",
    "PlatformGeometry",
    "check_pose",
    "condition_number",
    "forward_kinematics",
    "home_pose",
    "inverse_kinematics",
    "leg_jacobian",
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
            raise ValueError(f"unknown pairing {self.pairing!r}; expected one of {sorted(PAIRINGS)}")
        if not 0.0 < self.stroke_min_mm < self.stroke_max_mm:
            raise ValueError(
                f"stroke limits must satisfy 0 < min < max, got {self.stroke_min_mm}..{self.stroke_max_mm} mm"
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
        """phi_i [6] of Eq. 1 (rad): the platform joint reached by leg i (depends on ``pairing``)."""
        return _joint_tables(self)[1]

    @property
    def base_joints(self) -> np.ndarray:
        """bB_i [6, 3] (Eq. 3), base coordinates, mm. Read-only."""
        return _joint_tables(self)[2]

    @property
    def platform_joints(self) -> np.ndarray:
        """eE_i [6, 3] (Eq. 1), platform frame, mm (z = 0: joints lie in the platform plane). Read-only."""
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
    a, b, g = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (alpha_rad, beta_rad, gamma_rad)))
    return np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(g), np.sin(g)


def rotation_matrix(alpha_rad, beta_rad, gamma_rad) -> np.ndarray:
    """Rotation part of bT_e, Eq. 2 exactly as printed: [..., 3, 3], columns n, o, a.

    Equals Rx(alpha) @ Ry(-beta) @ Rz(gamma); orthonormal, det +1.
    """
    ca, sa, cb, sb, cg, sg = _trig(alpha_rad, beta_rad, gamma_rad)
    r = np.empty(ca.shape + (3, 3))
    r[..., 0, 0] = cb * cg
    r[..., 0, 1] = -cb * sg
    r[..., 0, 2] = -sb
    r[..., 1, 0] = -sa * sb * cg + ca * sg
    r[..., 1, 1] = sa * sb * sg + ca * cg
    r[..., 1, 2] = -sa * cb
    r[..., 2, 0] = ca * sb * cg + sa * sg
    r[..., 2, 1] = -ca * sb * sg + sa * cg
    r[..., 2, 2] = ca * cb
    return r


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


def _as_pose(pose) -> np.ndarray:
    pose = np.asarray(pose, dtype=float)
    if pose.shape[-1:] != (6,):
        raise ValueError(f"pose must have shape [..., 6] (x, y, z mm; alpha, beta, gamma rad), got {pose.shape}")
    return pose


def _dot3(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Dot product over the last axis (length 3), written out so every element is computed by the
    same sequence of operations whatever the batch shape (batch and single results are bit-equal)."""
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1] + u[..., 2] * v[..., 2]


def _joint_combination(mat: np.ndarray, geometry: PlatformGeometry) -> np.ndarray:
    """mat @ eE_i for all six platform joints: [..., 3, 3] -> [..., 6, 3].

    eE_i has z = 0 (Eq. 1), so mat @ eE_i = eE_x,i * mat[:, 0] + eE_y,i * mat[:, 1] (as in Eq. 5).
    """
    joints = geometry.platform_joints
    ex = joints[:, 0, None]  # [6, 1]
    ey = joints[:, 1, None]
    return ex * mat[..., None, :, 0] + ey * mat[..., None, :, 1]


def _rotated_joints(pose: np.ndarray, geometry: PlatformGeometry):
    """(r_i = R eE_i [..., 6, 3], cos and sin of the angles [..., 3] each), R of Eq. 2.

    Only the n and o columns of Eq. 2 are formed: eE_i has no z component (Eq. 1). This is the
    hot path of forward kinematics, so it is written with few, whole-array operations; every
    element is still computed by the same sequence of operations whatever the batch shape.
    """
    angles = pose[..., 3:]
    c, s = np.cos(angles), np.sin(angles)
    ca, cb, cg = c[..., 0], c[..., 1], c[..., 2]
    sa, sb, sg = s[..., 0], s[..., 1], s[..., 2]
    sb_cg, sb_sg = sb * cg, sb * sg
    n = np.stack((cb * cg, -sa * sb_cg + ca * sg, ca * sb_cg + sa * sg), axis=-1)  # column n of Eq. 2
    o = np.stack((-cb * sg, sa * sb_sg + ca * cg, -ca * sb_sg + sa * cg), axis=-1)  # column o of Eq. 2
    ex, ey = geometry.platform_joints[:, 0, None], geometry.platform_joints[:, 1, None]  # [6, 1]
    n6, o6 = n[..., None, :], o[..., None, :]
    return ex * n6 + ey * o6, (-ey) * n6 + ex * o6, c, s


def _leg_vectors(pose: np.ndarray, geometry: PlatformGeometry) -> np.ndarray:
    """Leg vectors bE_i - bB_i [..., 6, 3] in mm (Eq. 1, 3, 5)."""
    return _rotated_joints(pose, geometry)[0] + (pose[..., None, :3] - geometry.base_joints)


def inverse_kinematics(pose, geometry: PlatformGeometry | None = None) -> np.ndarray:
    """Leg lengths [..., 6] in mm of platform pose(s) [..., 6] (Eq. 1-4)."""
    geometry = geometry or PlatformGeometry()
    legs = _leg_vectors(_as_pose(pose), geometry)
    return np.sqrt(_dot3(legs, legs))


def _legs_lengths_jacobian(pose: np.ndarray, geometry: PlatformGeometry):
    """(leg vectors [..., 6, 3], lengths [..., 6] mm, analytic dL/dpose [..., 6, 6]).

    dL_i/dp = u_i (unit leg vector). For the angles, with r_i = R eE_i, the derivatives of Eq. 2
    satisfy dR/dalpha = [x]_x R, dR/dbeta = -[Rx(alpha) y]_x R and dR/dgamma = R [z]_x (Eq. 2 is
    Rx(alpha) Ry(-beta) Rz(gamma)), so
        dL_i/dalpha = u_i . (x cross r_i)
        dL_i/dbeta  = -u_i . ((0, cos alpha, sin alpha) cross r_i)
        dL_i/dgamma = u_i . (R (z cross eE_i))
    (checked against the element-wise derivatives of Eq. 2 and finite differences in the tests).
    """
    r, r_perp, c, _s = _rotated_joints(pose, geometry)
    legs = r + (pose[..., None, :3] - geometry.base_joints)
    lengths = np.sqrt(_dot3(legs, legs))
    u = legs / lengths[..., None]
    ux, uy, uz = u[..., 0], u[..., 1], u[..., 2]
    rx, ry, rz = r[..., 0], r[..., 1], r[..., 2]
    ca, sa = c[..., 0, None], np.sin(pose[..., 3, None])
    d_alpha = uz * ry - uy * rz
    d_beta = -(ux * (ca * rz - sa * ry) + (uy * sa - uz * ca) * rx)
    d_gamma = _dot3(u, r_perp)
    jac = np.concatenate((u, d_alpha[..., None], d_beta[..., None], d_gamma[..., None]), axis=-1)
    return legs, lengths, jac


def _lengths_and_jacobian(pose: np.ndarray, geometry: PlatformGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Leg lengths [..., 6] (mm) and analytic Jacobian dL/dpose [..., 6, 6]."""
    _legs, lengths, jac = _legs_lengths_jacobian(pose, geometry)
    return lengths, jac


def leg_jacobian(pose, geometry: PlatformGeometry | None = None) -> np.ndarray:
    """Analytic Jacobian dL_i/dpose_j [..., 6, 6]: rows legs, columns (x, y, z mm; alpha, beta, gamma rad).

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
    """Bool mask [..., 6]: True where a leg length (mm) is outside [stroke_min, stroke_max] or non-finite."""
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
    previous pose; default the home pose). All batch members iterate together; a member is frozen
    as soon as its leg-length residual max|IK(P) - L| <= tol_mm. Members that do not converge
    within ``max_iterations`` steps, whose Jacobian is singular or whose iterate becomes non-finite
    are returned with converged=False and their last finite iterate (which, after a divergence
    near a singularity, can be far from any meaningful pose: always check ``converged``); this
    function does not raise for unreachable leg lengths. The FK solution is not unique (paper Sec. 2.2): Newton returns
    the assembly mode nearest the start, which is why a warm start matters.
    """
    geometry = geometry or PlatformGeometry()
    lengths = np.asarray(leg_lengths, dtype=float)
    if lengths.shape[-1:] != (6,):
        raise ValueError(f"leg_lengths must have shape [..., 6], got {lengths.shape}")
    start = geometry.home_pose() if initial_pose is None else _as_pose(initial_pose)
    batch_shape = np.broadcast_shapes(lengths.shape[:-1], start.shape[:-1])
    target = np.broadcast_to(lengths, batch_shape + (6,)).reshape(-1, 6)
    pose = np.array(np.broadcast_to(start, batch_shape + (6,)), dtype=float).reshape(-1, 6)

    n = pose.shape[0]
    converged = np.zeros(n, dtype=bool)
    iterations = np.zeros(n, dtype=np.int64)
    residual = np.full(n, np.inf)
    # Members still being iterated: finite inputs, not yet converged, not failed.
    active = np.flatnonzero(np.isfinite(target).all(axis=-1) & np.isfinite(pose).all(axis=-1))

    for step in range(max_iterations + 1):
        if active.size == 0:
            break
        everyone = active.size == n  # skip the gather/scatter while all members iterate
        p = pose if everyone else pose[active]
        tgt = target if everyone else target[active]
        _legs, current, jac = _legs_lengths_jacobian(p, geometry)
        res = np.max(np.abs(current - tgt), axis=-1)
        ok = np.isfinite(res)
        done = ok & (res <= tol_mm)
        if everyone and ok.all():
            residual[:] = res
        else:
            residual[active[ok]] = res[ok]
        converged[active[done]] = True
        keep = ok & ~done
        if step == max_iterations or not keep.any():
            break
        if not keep.all():
            active, p, tgt, current, jac = active[keep], p[keep], tgt[keep], current[keep], jac[keep]
        # Eq. 5-7: F = L(P)^2 - L^2, dF/dP = 2 L(P) dL/dP.
        f = current**2 - tgt**2
        jac_f = 2.0 * current[..., None] * jac
        delta, solved = _solve_stack(jac_f, -f)
        new = p + delta
        good = solved & np.isfinite(new).all(axis=-1)
        if good.all():
            pose[active] = new
            iterations[active] += 1
        else:
            pose[active[good]] = new[good]
            iterations[active[good]] += 1
            active = active[good]

    return FKResult(
        pose=pose.reshape(batch_shape + (6,)),
        converged=converged.reshape(batch_shape),
        iterations=iterations.reshape(batch_shape),
        residual_mm=residual.reshape(batch_shape),
    )


def _solve_stack(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve a[k] x[k] = b[k] for a stack; returns (x, solved mask). Singular members: solved=False."""
    try:
        x = np.linalg.solve(a, b[..., None])[..., 0]
        return x, np.isfinite(x).all(axis=-1)
    except np.linalg.LinAlgError:
        # Rare path: at least one member is exactly singular; solve the members one by one.
        x = np.zeros_like(b)
        solved = np.zeros(b.shape[0], dtype=bool)
        for k in range(b.shape[0]):
            try:
                x[k] = np.linalg.solve(a[k], b[k])
                solved[k] = np.isfinite(x[k]).all()
            except np.linalg.LinAlgError:
                pass
        return x, solved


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
