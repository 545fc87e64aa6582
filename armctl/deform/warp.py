"""Attenuated warp of a waypoint sequence: drag one waypoint, its neighbours follow with a falloff.

This acts on *indices* along a path, not on space, so it is not a :class:`~armctl.deform.base.Deformation`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.deform.base import as_array, as_float, as_int, as_points
from armctl.errors import DeformError

__all__ = ["attenuation", "attenuated_warp", "attenuated_warp_poses"]


def attenuation(d: ArrayLike, n: int, k: float) -> NDArray[np.float64] | float:
    """Falloff S(d) at index distance ``d`` (scalar or array, |d| is used) for reach ``n`` and shape ``k``.

    ``S(d) = 1 − (d/(n+1))^(k+1)`` for k ≥ 0 (flat near the dragged point, steeper as k grows) and
    ``S(d) = (1 − d/(n+1))^(1−k)`` for k < 0 (sharp peak). S(0) = 1, S(n+1) = 0, non-increasing, and 0 for
    d ≥ n + 1.
    """
    n = as_int(n, "n", 0)
    k = as_float(k, "k")
    r = np.minimum(np.abs(as_array(d, "d")) / (n + 1), 1.0)
    s = 1.0 - r ** (k + 1.0) if k >= 0 else (1.0 - r) ** (1.0 - k)
    return float(s) if np.ndim(s) == 0 else s


def _weights(count: int, i: object, n: object, k: object) -> tuple[int, NDArray[np.float64]]:
    i = as_int(i, "i", 0)
    if i >= count:
        raise DeformError(f"waypoint index i = {i} is out of range for {count} waypoints")
    n = as_int(n, "n", 0)
    d = np.abs(np.arange(count) - i)
    w = np.where(d <= n, attenuation(d, n, as_float(k, "k")), 0.0)
    return i, w


def attenuated_warp(points: ArrayLike, i: int, delta: ArrayLike, n: int, k: float) -> NDArray[np.float64]:
    """Waypoints (N, 3) m with waypoint ``i`` moved by ``delta`` (3,) m and waypoint j, at d = |j − i| ≤ n,
    moved by ``attenuation(d, n, k)·delta``; waypoints farther than n stay put. Returns a new (N, 3) array.

    ``i`` must be in 0..N−1 (no negative indexing), ``n`` an integer ≥ 0, ``k`` and ``delta`` finite.
    """
    P = as_points(points)
    delta = as_array(delta, "delta", (3,))
    _, w = _weights(len(P), i, n, k)
    return P + w[:, None] * delta


def attenuated_warp_poses(poses: ArrayLike, i: int, delta: ArrayLike, n: int, k: float) -> NDArray[np.float64]:
    """:func:`attenuated_warp` of the positions of poses (N, 4, 4); orientations are left unchanged."""
    T = as_array(poses, "poses", (-1, 4, 4))
    out = T.copy()
    out[:, :3, 3] = attenuated_warp(T[:, :3, 3], i, delta, n, k)
    return out
