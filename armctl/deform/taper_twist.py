"""Global deformations (Barr): taper and twist, ``P' = M(P)·P`` with M a point-dependent 3x3 matrix.

Both act about the z axis of a ``frame`` (4x4 pose in the base frame; default the base z axis through the
origin): a point is expressed in the frame, deformed there, and mapped back. ``taper_matrix`` and
``twist_matrix`` take points already expressed in that frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.deform.base import as_float, as_frame, as_points, read_only
from armctl.errors import DeformError

__all__ = ["Taper", "Twist", "taper", "twist", "taper_matrix", "twist_matrix", "taper_scale"]


def taper_scale(
    z: ArrayLike, z_min: float, z_max: float, factor: float = 0.0, clamp: bool = False
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Scale h(z) (N,) applied to x and y, and its derivative dh/dz (N,) in 1/m, at heights z (N,) m.

    ``h(z) = ((z_max − z) + factor·(z − z_min)) / (z_max − z_min)``: 1 at z_min, ``factor`` at z_max, linear
    between. ``factor = 0`` is exactly Barr's classic ``h = (z_max − z)/(z_max − z_min)`` (1 → 0). Outside
    [z_min, z_max] h extrapolates linearly (classic), or with ``clamp`` holds its end value (dh/dz = 0 there).
    """
    z0, z1, f = as_float(z_min, "z_min"), as_float(z_max, "z_max"), as_float(factor, "factor")
    if not z1 > z0:
        raise DeformError(f"taper needs z_max > z_min, got z_min = {z0}, z_max = {z1}")
    heights = np.asarray(z, dtype=np.float64)
    slope = np.full(heights.shape, (f - 1.0) / (z1 - z0))
    if clamp:
        slope = np.where((heights < z0) | (heights > z1), 0.0, slope)
        heights = np.clip(heights, z0, z1)
    return ((z1 - heights) + f * (heights - z0)) / (z1 - z0), slope


def taper_matrix(
    points: ArrayLike, z_min: float, z_max: float, factor: float = 0.0, clamp: bool = False
) -> NDArray[np.float64]:
    """M(P) = diag(h(z), h(z), 1) (N, 3, 3) at points (N, 3) m in the taper's frame; see :func:`taper_scale`."""
    P = as_points(points)
    h, _ = taper_scale(P[:, 2], z_min, z_max, factor, clamp)
    M = np.zeros((len(P), 3, 3))
    M[:, 0, 0] = M[:, 1, 1] = h
    M[:, 2, 2] = 1.0
    return M


def twist_matrix(points: ArrayLike, k: float) -> NDArray[np.float64]:
    """M(P) = Rz(k·z) (N, 3, 3) at points (N, 3) m in the twist's frame; ``k`` in rad/m."""
    P = as_points(points)
    th = as_float(k, "k") * P[:, 2]
    c, s = np.cos(th), np.sin(th)
    M = np.zeros((len(P), 3, 3))
    M[:, 0, 0], M[:, 0, 1], M[:, 1, 0], M[:, 1, 1] = c, -s, s, c
    M[:, 2, 2] = 1.0
    return M


class _AboutFrame:
    """Shared frame handling: local = Rᵀ(X − o), X' = R·local' + o, J = R·J_local·Rᵀ."""

    _R: NDArray[np.float64]
    _o: NDArray[np.float64]

    def _set_frame(self, frame: ArrayLike | None) -> None:
        R, o = as_frame(frame)
        object.__setattr__(self, "_R", read_only(R))
        object.__setattr__(self, "_o", read_only(o))

    def _local(self, points: ArrayLike) -> NDArray[np.float64]:
        return (as_points(points) - self._o) @ self._R

    def _world(self, local: NDArray[np.float64]) -> NDArray[np.float64]:
        return local @ self._R.T + self._o

    def _world_jacobian(self, J: NDArray[np.float64]) -> NDArray[np.float64]:
        return self._R @ J @ self._R.T


@dataclass(frozen=True, eq=False)
class Taper(_AboutFrame):
    """Taper about the z axis of ``frame``: x and y (in the frame) scaled by h(z) (see :func:`taper_scale`).

    ``z_min``, ``z_max`` in m along the frame's z axis; ``factor`` the scale at z_max (0 = classic Barr taper).
    """

    z_min: float
    z_max: float
    factor: float = 0.0
    clamp: bool = False
    frame: ArrayLike | None = None

    def __post_init__(self) -> None:
        taper_scale(np.zeros(0), self.z_min, self.z_max, self.factor)  # validates the numbers
        self._set_frame(self.frame)

    def apply(self, points: ArrayLike) -> NDArray[np.float64]:
        """Tapered points (N, 3) m of points (N, 3) m (base frame)."""
        L = self._local(points)
        h, _ = taper_scale(L[:, 2], self.z_min, self.z_max, self.factor, self.clamp)
        L[:, :2] *= h[:, None]
        return self._world(L)

    def jacobian(self, points: ArrayLike) -> NDArray[np.float64]:
        """Analytic Jacobian (N, 3, 3): locally [[h, 0, h'x], [0, h, h'y], [0, 0, 1]]."""
        L = self._local(points)
        h, dh = taper_scale(L[:, 2], self.z_min, self.z_max, self.factor, self.clamp)
        J = np.zeros((len(L), 3, 3))
        J[:, 0, 0] = J[:, 1, 1] = h
        J[:, 0, 2], J[:, 1, 2] = dh * L[:, 0], dh * L[:, 1]
        J[:, 2, 2] = 1.0
        return self._world_jacobian(J)


@dataclass(frozen=True, eq=False)
class Twist(_AboutFrame):
    """Twist about the z axis of ``frame``: a point at height z (in the frame) turns by ``k·z`` rad about it.

    ``k`` in rad/m. Radius about the axis and z are preserved.
    """

    k: float
    frame: ArrayLike | None = None

    def __post_init__(self) -> None:
        as_float(self.k, "k")
        self._set_frame(self.frame)

    def apply(self, points: ArrayLike) -> NDArray[np.float64]:
        """Twisted points (N, 3) m of points (N, 3) m (base frame)."""
        L = self._local(points)
        return self._world(np.einsum("nij,nj->ni", twist_matrix(L, self.k), L))

    def jacobian(self, points: ArrayLike) -> NDArray[np.float64]:
        """Analytic Jacobian (N, 3, 3): Rz(kz) plus k·(−y', x', 0) in the z column (x', y' the turned point)."""
        L = self._local(points)
        J = twist_matrix(L, self.k)
        turned = np.einsum("nij,nj->ni", J, L)
        J[:, 0, 2] = -self.k * turned[:, 1]
        J[:, 1, 2] = self.k * turned[:, 0]
        return self._world_jacobian(J)


def taper(
    points: ArrayLike,
    z_min: float,
    z_max: float,
    factor: float = 0.0,
    clamp: bool = False,
    frame: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Tapered points (N, 3) m; see :class:`Taper` (default: classic Barr taper about the base z axis)."""
    return Taper(z_min, z_max, factor, clamp, frame).apply(points)


def twist(points: ArrayLike, k: float, frame: ArrayLike | None = None) -> NDArray[np.float64]:
    """Twisted points (N, 3) m, angle ``k·z`` (k in rad/m) about the z axis of ``frame``; see :class:`Twist`."""
    return Twist(k, frame).apply(points)
