"""The allocation objective f(mu) of Eq. 14 (Chin & Chen 2007), compiled: the one implementation,
used by the numpy path (``allocation.allocation_objective``), the exact solver and the GA.

One request (delta, P_PS) is reduced to a parameter vector ``params`` [PARAMS_SIZE] =
(dx, dy, L_i^2 [6], L_i [6], A_i [6], B_i [6], C_i [6]) by ``leg_coefficients``; with the
platform's own x-y shift (u, w) = ((1 - mu_x) dx, (1 - mu_y) dy) (Eq. 9):

    num_i = A_i + B_i u + C_i w + u^2 + w^2 = |v_i + r_i + (u, w, 0)|^2 - L_i^2
    Dl_i = num_i / (sqrt(L_i^2 + num_i) + L_i),   f = sum_i Dl_i^2   (mm^2)

(docs/allocation.md derives it; it is the exact IK difference without subtracting two ~280 mm
lengths). ROS-free.
"""

from __future__ import annotations

import numba
import numpy as np

from hybrid_mt_control.kinematics import rotation_columns

__all__ = [
    "PARAMS_SIZE",
    "batch_coefficients",
    "batch_objective",
    "leg_coefficients",
    "objective_at",
    "population_objective",
    "set_change_penalty",
]

#: Length of one request's parameter vector: dx, dy, five per-leg coefficients, then the GA's
#: optional change penalty (previous mu_x, mu_y and its weight; zero weight: Eq. 14 alone).
PARAMS_SIZE = 35
_LSQ, _LEN, _A, _B, _C, _PENALTY = 2, 8, 14, 20, 26, 32


@numba.njit(cache=True)
def leg_coefficients(delta, pose, base_joints, platform_joints, params):
    """``params`` [PARAMS_SIZE] of the request ``delta``, ``pose`` [6] (Eq. 1-3 via
    kinematics.rotation_columns): v_i the leg vector at P_PS, r_i its change by
    (Dz, Da, Db, Dg)."""
    n0x, n0y, n0z, o0x, o0y, o0z, _, _, _ = rotation_columns(pose[3], pose[4], pose[5])
    n1x, n1y, n1z, o1x, o1y, o1z, _, _, _ = rotation_columns(
        pose[3] + delta[3], pose[4] + delta[4], pose[5] + delta[5]
    )
    params[0], params[1] = delta[0], delta[1]
    params[_PENALTY], params[_PENALTY + 1], params[_PENALTY + 2] = 1.0, 1.0, 0.0
    for i in range(6):
        ex, ey = platform_joints[i, 0], platform_joints[i, 1]  # both joint sets have z = 0
        x0, y0, z0 = ex * n0x + ey * o0x, ex * n0y + ey * o0y, ex * n0z + ey * o0z
        vx, vy, vz = (
            x0 + pose[0] - base_joints[i, 0],
            y0 + pose[1] - base_joints[i, 1],
            z0 + pose[2],
        )
        rx = ex * n1x + ey * o1x - x0
        ry = ex * n1y + ey * o1y - y0
        rz = ex * n1z + ey * o1z - z0 + delta[2]
        lsq = vx * vx + vy * vy + vz * vz
        params[_LSQ + i] = lsq
        params[_LEN + i] = np.sqrt(lsq)
        params[_A + i] = 2.0 * (vx * rx + vy * ry + vz * rz) + (rx * rx + ry * ry + rz * rz)
        params[_B + i] = 2.0 * (vx + rx)
        params[_C + i] = 2.0 * (vy + ry)


@numba.njit(cache=True)
def objective_at(params, u, w, derivatives):
    """f (mm^2) at the platform x-y shift (u, w) (mm). If ``derivatives`` has five elements,
    also (df/du, df/dw, d2f/du2, d2f/dudw, d2f/dw2) into it (the exact solver's Newton model;
    pass an empty array to skip). With p_i = d Dl_i / du = (B_i + 2u) / (2 L_i'), L_i' the new
    length: d2 Dl_i / du2 = (1 - p_i^2) / L_i', d2 Dl_i / du dw = -p_i q_i / L_i'."""
    quad = u * u + w * w
    want = derivatives.size == 5
    f = gu = gw = huu = huw = hww = 0.0
    for i in range(6):
        num = params[_B + i] * u + params[_C + i] * w + quad + params[_A + i]
        if not want:
            g = num / (np.sqrt(params[_LSQ + i] + num) + params[_LEN + i])  # Dl_i, exact
            f += g * g
            continue
        ln = np.sqrt(params[_LSQ + i] + num)
        g = num / (ln + params[_LEN + i])
        inv = 1.0 / ln
        p = 0.5 * (params[_B + i] + 2.0 * u) * inv
        q = 0.5 * (params[_C + i] + 2.0 * w) * inv
        s = g * inv
        f += g * g
        gu += g * p
        gw += g * q
        pp, pq, qq = p * p, p * q, q * q
        huu += pp + s * (1.0 - pp)
        huw += pq - s * pq
        hww += qq + s * (1.0 - qq)
    if want:
        derivatives[0], derivatives[1] = 2.0 * gu, 2.0 * gw
        derivatives[2], derivatives[3], derivatives[4] = 2.0 * huu, 2.0 * huw, 2.0 * hww
    return f


@numba.njit(cache=True)
def population_objective(values, params, out):
    """f of candidates mu = ``values`` [K, 2] of one request into ``out`` [K] (the GA's cost,
    one call per generation), plus the change penalty w ((mu_x - p_x) dx)^2 + w ((mu_y - p_y)
    dy)^2 (mm^2: the jump of the base's share of the step) where ``set_change_penalty`` set one."""
    none = np.empty(0)
    px, py, weight = params[_PENALTY], params[_PENALTY + 1], params[_PENALTY + 2]
    for k in range(values.shape[0]):
        out[k] = objective_at(
            params, (1.0 - values[k, 0]) * params[0], (1.0 - values[k, 1]) * params[1], none
        )
        if weight > 0.0:
            jx = (values[k, 0] - px) * params[0]
            jy = (values[k, 1] - py) * params[1]
            out[k] += weight * (jx * jx + jy * jy)


def set_change_penalty(params, previous_mu, weight):
    """Add the GA's penalty on |mu(n) - mu(n-1)| to a request's ``params`` (weight >= 0)."""
    params[_PENALTY], params[_PENALTY + 1] = float(previous_mu[0]), float(previous_mu[1])
    params[_PENALTY + 2] = float(weight)


@numba.njit(cache=True)
def batch_coefficients(deltas, poses, base_joints, platform_joints, params):
    """``params`` [N, PARAMS_SIZE] of the requests deltas, poses [N, 6] (the numpy path)."""
    for n in range(deltas.shape[0]):
        leg_coefficients(deltas[n], poses[n], base_joints, platform_joints, params[n])


@numba.njit(cache=True)
def batch_objective(mu, params, out):
    """f of candidates mu [N, K, 2] of requests params [N, PARAMS_SIZE] into out [N, K]."""
    for n in range(mu.shape[0]):
        population_objective(mu[n], params[n], out[n])
