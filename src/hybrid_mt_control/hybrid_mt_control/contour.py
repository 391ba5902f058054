"""Contour error and the paper's tracking indices (IAE, Er,max), ROS-free.

The paper does not define its contour error. This module implements (see docs/control-law.md):

* ``contour_error_estimate``: the Koren-style estimate at the reference point. With
  e = P_f - P_a (reference minus actual) and t the unit tangent of the path at the reference,
      eps = (I - t t^T) e                                  (first order)
      eps = (I - t t^T) e + (kappa / 2) (t . e)^2 n        (with the curvature term)
  where n is the principal normal and kappa the curvature. eps points from the actual point
  towards the path, like e, so it can be fed back with the same sign. Lag along the path
  (e parallel to t) is not a contour error. Where the path stands still (t = 0) the whole error
  counts. The same construction applies to the orientation (alpha, beta, gamma) with the
  orientation path's tangent. Error of |eps| against the true distance for a point at arc
  distance s behind the reference and offset d from the path (curvature kappa, torsion tau):
  about (1 + kappa d) kappa s^2 / 2 without the curvature term; with it, about
  kappa |tau| s^3 / 6 + (kappa^2 + tau^2) |d| s^2 / 2 + kappa^3 s^4 / 8. On a circle (tau = 0)
  these are rigorous bounds (d > 0 away from the centre): <= (1 + kappa d) kappa s^2 / 2 and
  <= (1 + kappa d) kappa^2 s^2 (|d| + (1 + kappa d) kappa s^2 / 4) / 2. The term is only
  meaningful while kappa s << 1.
* ``path_distance``: the true nearest distance from a point to the whole sampled path (a
  polyline). Reported beside the estimate; it is not the paper's index, because a machine that
  lags far behind sits near an earlier part of the path and looks accurate.
* ``iae`` (mean |eps|) and ``er_max`` (max |eps|), section 3.2 and Tables 3-11.
"""

from __future__ import annotations

import numba
import numpy as np

from hybrid_mt_control.kinematics import flat_batch

__all__ = [
    "contour_error_3",
    "contour_error_estimate",
    "er_max",
    "iae",
    "path_distance",
    "windowed_path_distance",
]


@numba.njit(cache=True)
def contour_error_3(reference, actual, tangent, normal, curvature, curvature_term, out):
    """The estimate for one point: ``reference``, ``actual``, ``tangent``, ``normal`` [3],
    ``curvature`` scalar; writes ``out`` [3]. The one implementation, compiled, called by
    :func:`contour_error_estimate` and by the control law."""
    e0, e1, e2 = reference[0] - actual[0], reference[1] - actual[1], reference[2] - actual[2]
    along = e0 * tangent[0] + e1 * tangent[1] + e2 * tangent[2]
    out[0] = e0 - along * tangent[0]
    out[1] = e1 - along * tangent[1]
    out[2] = e2 - along * tangent[2]
    if curvature_term:
        bend = 0.5 * curvature * along**2
        for i in range(3):
            out[i] = out[i] + bend * normal[i]


@numba.njit(cache=True)
def _contour_batch(reference, actual, tangent, normal, curvature, curvature_term, out):
    for k in range(out.shape[0]):
        contour_error_3(
            reference[k], actual[k], tangent[k], normal[k], curvature[k], curvature_term, out[k]
        )


def contour_error_estimate(
    reference,
    actual,
    tangent,
    normal=None,
    curvature=None,
    curvature_term: bool = False,
) -> np.ndarray:
    """Contour-error vector(s) [..., 3] of ``actual`` [..., 3] against the path through
    ``reference``.

    ``tangent`` [..., 3] is the path's unit tangent at the reference (zero where the path stands
    still); with ``curvature_term`` also ``normal`` [..., 3] (unit principal normal) and
    ``curvature`` [...] (1/unit length). Units follow the inputs (mm, or rad for orientation).
    """
    if curvature_term and (normal is None or curvature is None):
        raise ValueError("curvature_term needs normal and curvature")
    vectors = [np.asarray(v, dtype=float) for v in (reference, actual, tangent)]
    vectors.append(np.zeros(3) if normal is None else np.asarray(normal, dtype=float))
    kappa = np.asarray(0.0 if curvature is None else curvature, dtype=float)
    for name, v in zip(("reference", "actual", "tangent", "normal"), vectors):
        if v.shape[-1:] != (3,):
            raise ValueError(f"{name} must have shape [..., 3], got {v.shape}")
    batch = np.broadcast_shapes(*(v.shape[:-1] for v in vectors), kappa.shape)
    flat = [flat_batch(v, batch, (3,)) for v in vectors]
    out = np.empty((flat[0].shape[0], 3))
    _contour_batch(
        flat[0], flat[1], flat[2], flat[3], flat_batch(kappa, batch, ()), bool(curvature_term), out
    )
    return out.reshape(batch + (3,))


@numba.njit(cache=True)
def _segment_distance2(point, path, j):
    """Squared distance from ``point`` [3] to the segment path[j] -> path[j + 1]."""
    seg_len2 = 0.0
    for i in range(3):
        d = path[j + 1, i] - path[j, i]
        seg_len2 += d * d
    s = 0.0
    if seg_len2 > 0.0:
        for i in range(3):
            s += (point[i] - path[j, i]) * (path[j + 1, i] - path[j, i])
        s = min(max(s / seg_len2, 0.0), 1.0)
    dist2 = 0.0
    for i in range(3):
        r = point[i] - path[j, i] - s * (path[j + 1, i] - path[j, i])
        dist2 += r * r
    return dist2


@numba.njit(cache=True)
def _nearest(point, path, first, last):
    """Distance from ``point`` to the polyline's segments first .. last - 1 (a single-point
    path: to that point)."""
    if path.shape[0] == 1:
        best = 0.0
        for i in range(3):
            best += (point[i] - path[0, i]) ** 2
        return np.sqrt(best)
    best = np.inf
    for j in range(first, last):
        best = min(best, _segment_distance2(point, path, j))
    return np.sqrt(best)


@numba.njit(cache=True)
def _path_distance_batch(points, path, out):
    for k in range(points.shape[0]):
        out[k] = _nearest(points[k], path, 0, path.shape[0] - 1)


@numba.njit(cache=True)
def _windowed_distance_batch(points, path, window, out):
    n_seg = path.shape[0] - 1
    for m in range(points.shape[0]):
        for n in range(points.shape[1]):
            first = max(0, n - window)
            out[m, n] = _nearest(points[m, n], path, first, max(first + 1, min(n_seg, n + window)))


def windowed_path_distance(points, path, window: int) -> np.ndarray:
    """[P, N]: the distance of each point [P, N, 3] (sample n of a run) to the polyline through
    ``path`` [N, 3] near sample n (its segments n - window .. n + window - 1). Not below the
    nearest distance to the whole path; it sees a tool that overshoots where the path stops
    (an exact-stop corner, the end of a rapid move), which a contour-error estimate across the
    path does not, in time linear in N."""
    points = np.ascontiguousarray(points, dtype=float)
    path = np.ascontiguousarray(path, dtype=float)
    if path.ndim != 2 or path.shape[1] != 3 or points.shape[1:] != path.shape:
        raise ValueError(
            f"path must have shape [N, 3] and points [P, N, 3], got {path.shape} and "
            f"{points.shape}"
        )
    if int(window) < 1:
        raise ValueError(f"window must be >= 1 sample, got {window}")
    out = np.empty(points.shape[:2])
    _windowed_distance_batch(points, path, int(window), out)
    return out


def path_distance(points, path) -> np.ndarray:
    """Nearest distance [...] from each point [..., 3] to the polyline through ``path`` [M, 3].

    Exact for the polyline (segment by segment, compiled: the controller reports it every
    period); the sampled path is within kappa * h^2 / 8 of the true curve for sample spacing h.
    """
    points = np.asarray(points, dtype=float)
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[0] < 1 or path.shape[1] != 3 or points.shape[-1:] != (3,):
        raise ValueError(
            f"path must have shape [M, 3] and points [..., 3], got {path.shape} and {points.shape}"
        )
    flat = np.ascontiguousarray(points.reshape(-1, 3))
    out = np.empty(flat.shape[0])
    _path_distance_batch(flat, np.ascontiguousarray(path), out)
    return out.reshape(points.shape[:-1])


def iae(contour_error_magnitude, axis: int = -1) -> np.ndarray:
    """IAE = (1/N) sum |eps(i)| over the samples (section 3.2)."""
    return np.mean(np.abs(np.asarray(contour_error_magnitude, dtype=float)), axis=axis)


def er_max(contour_error_magnitude, axis: int = -1) -> np.ndarray:
    """Er,max = max |eps(i)| over the samples (Tables 3-11)."""
    return np.max(np.abs(np.asarray(contour_error_magnitude, dtype=float)), axis=axis)
