"""2D grid deformation of a planar path: move the vertices of a grid laid over the plane, points follow
bilinearly.

The grid lives in a plane frame (4x4: origin, in-plane axes u = x column, v = y column, normal w = z column).
In plane coordinates (a, b, h) = ((X−o)·u, (X−o)·v, (X−o)·w) the grid covers the rectangle
[a0, a1] × [b0, b1], cut into nu × nv equal cells with (nu+1) × (nv+1) vertices stored in world coordinates.
A point in the rectangle maps to the bilinear blend of its cell's four (moved) vertices, **plus its
out-of-plane offset h along the rest normal w** (``keep_offset=True``, the default) or without it (projected
onto the deformed sheet, ``keep_offset=False``). **Points outside the rectangle (whatever h) are left
unchanged**, so moving a border vertex makes the map jump at the border: give the grid a margin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.deform.base import as_array, as_float, as_frame, as_ints, as_points, read_only
from armctl.errors import DeformError

__all__ = ["Grid2D", "PlaneFit", "fit_plane", "plane_frame"]


@dataclass(frozen=True)
class PlaneFit:
    """The plane :func:`fit_plane` laid through points: ``frame`` (4, 4) (origin, in-plane u, v, normal w as
    columns); ``shape`` "plane", "line" (the points are nearly on a line: the plane's tilt about it is not
    defined by them) or "point"; ``rule`` how the normal was chosen: "best fit" (the SVD's least-variance
    axis) or "nearest +z" (collinear to rounding or one point: the plane through them whose normal is nearest
    +z); ``length_m``, ``width_m``: the points' extents (max − min, m) along their first and second principal
    axes, ``thickness_m`` along the normal."""

    frame: NDArray[np.float64]
    shape: str
    rule: str
    length_m: float
    width_m: float
    thickness_m: float

    @property
    def degenerate(self) -> bool:
        """Whether the points are too nearly a line or a point to define the plane's normal."""
        return self.shape != "plane"

    @property
    def normal(self) -> NDArray[np.float64]:
        """The plane's unit normal w (3,)."""
        return np.array(self.frame[:3, 2])


def fit_plane(points: ArrayLike, line_width: float = 0.0) -> PlaneFit:
    """The plane :func:`plane_frame` fits to points (N, 3) m, and what it rests on.

    The frame is always :func:`plane_frame`'s. ``shape`` says whether the points define it: a **point** when
    their length (extent along the first principal axis) is at most ``line_width`` m, a **line** when their
    width (along the second) is, or when they are collinear to rounding (then ``rule`` is "nearest +z").
    """
    P = as_points(points)
    if len(P) == 0:
        raise DeformError("plane_frame needs at least one point")
    tol = as_float(line_width, "line_width")
    c = P.mean(axis=0)
    _, sv, Vt = np.linalg.svd(P - c, full_matrices=False)  # Vt has min(N, 3) rows
    sv = np.r_[sv, np.zeros(3 - len(sv))]
    axes = np.vstack([Vt, np.zeros((3 - len(Vt), 3))])
    length, width = (float(e) for e in np.ptp((P - c) @ axes[:2].T, axis=0))
    if sv[1] > 1e-9 * max(sv[0], 1e-300):
        rule, w = "best fit", Vt[2]
    else:  # a point or a line: any plane through it; take the one whose normal is closest to z
        rule = "nearest +z"
        line = Vt[0] if sv[0] > 0 else np.zeros(3)
        w = np.array([0.0, 0.0, 1.0]) - line[2] * line
        if np.linalg.norm(w) < 1e-6:
            w = np.array([1.0, 0.0, 0.0]) - line[0] * line
        w /= np.linalg.norm(w)
    if sv[0] == 0 or length <= tol:
        shape = "point"
    elif rule == "nearest +z" or width <= tol:
        shape = "line"
    else:
        shape = "plane"
    u = np.array([1.0, 0.0, 0.0]) - w[0] * w
    if np.linalg.norm(u) < 1e-6:
        u = np.array([0.0, 1.0, 0.0]) - w[1] * w
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    for axis in (1, 2, 0):
        if abs(v[axis]) > 1e-12:
            v = v if v[axis] > 0 else -v
            break
    F = np.eye(4)
    F[:3, 0], F[:3, 1], F[:3, 2], F[:3, 3] = u, v, np.cross(u, v), c
    thickness = float(np.ptp((P - c) @ F[:3, 2]))
    return PlaneFit(F, shape, rule, length, width, thickness)


def plane_frame(points: ArrayLike) -> NDArray[np.float64]:
    """A 4x4 plane frame for points (N, 3) m lying (nearly) in a plane: best-fit plane by SVD.

    Origin: the centroid. u: the base x axis projected onto the plane (the base y axis if x is normal to it).
    v ⊥ u in the plane, signed to point toward +y (then +z, +x); normal w = u × v. A horizontal drawing gets
    u = x, v = y, w = z. One point or collinear points: the plane through them whose normal is nearest +z
    (:func:`fit_plane`, with a tolerance, also says when points are too *nearly* collinear to define it).
    """
    return fit_plane(points).frame


class Grid2D:
    """Bilinear grid over the rectangle ``extent`` = ((a0, a1), (b0, b1)) m of the plane ``frame`` (4x4),
    ``divisions`` = (nu, nv) cells, ``vertices`` (nu+1, nv+1, 3) m in world coordinates (default: at rest).

    Treat as immutable (its arrays are read-only): :meth:`with_vertex`, :meth:`moved`, :meth:`with_corners` and
    :meth:`with_vertices` return new grids.
    """

    def __init__(
        self,
        frame: ArrayLike,
        extent: ArrayLike,
        divisions: tuple[int, int] = (1, 1),
        vertices: ArrayLike | None = None,
        keep_offset: bool = True,
    ) -> None:
        R, o = as_frame(frame)
        ext = as_array(extent, "extent", (2, 2))
        if not (ext[0, 1] > ext[0, 0] and ext[1, 1] > ext[1, 0]):
            raise DeformError(
                f"grid extent must satisfy a0 < a1 and b0 < b1, got {ext.tolist()} (points on a line? give a margin)"
            )
        nu, nv = as_ints(divisions, "divisions", 2, minimum=1)
        self.frame = read_only(np.block([[R, o[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]))
        self.extent, self.divisions, self.keep_offset = read_only(ext), (nu, nv), bool(keep_offset)
        self._R, self._o = read_only(R), read_only(o)
        V = self.rest_vertices() if vertices is None else as_array(vertices, "vertices", (nu + 1, nv + 1, 3))
        self.vertices = read_only(V)

    @classmethod
    def around(
        cls,
        points: ArrayLike,
        divisions: tuple[int, int] = (1, 1),
        margin: float = 0.0,
        frame: ArrayLike | None = None,
        plane_tol: float | None = None,
        keep_offset: bool = True,
    ) -> Grid2D:
        """A rest grid over the bounding rectangle of points (N, 3) m in their plane, grown by ``margin`` m.

        ``frame`` (4x4) fixes the plane and its axes; default :func:`plane_frame` (best fit). With
        ``plane_tol`` (m), points farther than that from the plane raise DeformError.
        """
        P = as_points(points)
        pad = as_float(margin, "margin")
        if len(P) == 0 or pad < 0:
            raise DeformError("Grid2D.around needs at least one point and a margin ≥ 0")
        F = plane_frame(P) if frame is None else frame
        R, o = as_frame(F)
        abh = (P - o) @ R
        if plane_tol is not None and np.max(np.abs(abh[:, 2])) > as_float(plane_tol, "plane_tol"):
            raise DeformError(
                f"points are up to {np.max(np.abs(abh[:, 2])):.3g} m off their plane (plane_tol = {plane_tol} m)"
            )
        lo, hi = abh[:, :2].min(axis=0) - pad, abh[:, :2].max(axis=0) + pad
        return cls(F, np.stack([lo, hi], axis=1), divisions, keep_offset=keep_offset)

    # ------------------------------------------------------------------------------------------- geometry
    def rest_vertices(self) -> NDArray[np.float64]:
        """Undeformed vertices (nu+1, nv+1, 3) m: the rectangle's regular grid in world coordinates."""
        (nu, nv), ((a0, a1), (b0, b1)) = self.divisions, self.extent
        a = a0 + (a1 - a0) * np.arange(nu + 1) / nu
        b = b0 + (b1 - b0) * np.arange(nv + 1) / nv
        return self._o + a[:, None, None] * self._R[:, 0] + b[None, :, None] * self._R[:, 1]

    def plane_coords(self, points: ArrayLike) -> NDArray[np.float64]:
        """Plane coordinates (a, b, h) (N, 3) m of points (N, 3) m (world)."""
        return (as_points(points) - self._o) @ self._R

    def inside(self, points: ArrayLike) -> NDArray[np.bool_]:
        """Whether each point's (a, b) lies in the grid rectangle (edges included), (N,) bool."""
        return self._locate(self.plane_coords(points))[0]

    def _locate(self, abh: NDArray[np.float64]) -> tuple[NDArray[np.bool_], ...]:
        """Inside mask, then for inside points: cell indices i, j and in-cell fractions α, β."""
        (nu, nv), ((a0, a1), (b0, b1)) = self.divisions, self.extent
        s, t = (abh[:, 0] - a0) / (a1 - a0), (abh[:, 1] - b0) / (b1 - b0)
        tol = 1e-12
        ins = (s >= -tol) & (s <= 1 + tol) & (t >= -tol) & (t <= 1 + tol)
        s, t = s[ins] * nu, t[ins] * nv
        i, j = np.clip(np.floor(s), 0, nu - 1).astype(int), np.clip(np.floor(t), 0, nv - 1).astype(int)
        return ins, i, j, s - i, t - j

    # ----------------------------------------------------------------------------------------- deformation
    def apply(self, points: ArrayLike) -> NDArray[np.float64]:
        """Deformed points (N, 3) m; points outside the rectangle are returned unchanged."""
        X = as_points(points)
        abh = self.plane_coords(X)
        ins, i, j, al, be = self._locate(abh)
        out = X.copy()
        V = self.vertices
        al, be = al[:, None], be[:, None]
        y = (
            (1 - al) * (1 - be) * V[i, j]
            + al * (1 - be) * V[i + 1, j]
            + (1 - al) * be * V[i, j + 1]
            + al * be * V[i + 1, j + 1]
        )
        if self.keep_offset:
            y += abh[ins, 2:3] * self._R[:, 2]
        out[ins] = y
        return out

    def jacobian(self, points: ArrayLike) -> NDArray[np.float64]:
        """Analytic Jacobian (N, 3, 3): ∂B/∂α ⊗ u·nu/(a1−a0) + ∂B/∂β ⊗ v·nv/(b1−b0) (+ w ⊗ w); I outside."""
        X = as_points(points)
        ins, i, j, al, be = self._locate(self.plane_coords(X))
        (nu, nv), ((a0, a1), (b0, b1)) = self.divisions, self.extent
        V, (u, v, w) = self.vertices, self._R.T
        al, be = al[:, None], be[:, None]
        dal = (1 - be) * (V[i + 1, j] - V[i, j]) + be * (V[i + 1, j + 1] - V[i, j + 1])
        dbe = (1 - al) * (V[i, j + 1] - V[i, j]) + al * (V[i + 1, j + 1] - V[i + 1, j])
        Jin = np.einsum("nr,c->nrc", dal, u * (nu / (a1 - a0))) + np.einsum("nr,c->nrc", dbe, v * (nv / (b1 - b0)))
        if self.keep_offset:
            Jin += np.outer(w, w)
        J = np.broadcast_to(np.eye(3), (len(X), 3, 3)).copy()
        J[ins] = Jin
        return J

    # --------------------------------------------------------------------------------------------- editing
    def with_vertices(self, vertices: ArrayLike) -> Grid2D:
        """The same grid with new vertices (nu+1, nv+1, 3) m (world)."""
        return Grid2D(self.frame, self.extent, self.divisions, vertices, self.keep_offset)

    def _world(self, p: ArrayLike, name: str) -> NDArray[np.float64]:
        """(3,) world point, or (2,) plane coordinates (a, b) on the plane → world."""
        q = as_array(p, name)
        if q.shape == (2,):
            return self._o + q[0] * self._R[:, 0] + q[1] * self._R[:, 1]
        if q.shape != (3,):
            raise DeformError(f"{name} must have shape (3,) (world) or (2,) (plane a, b), got {q.shape}")
        return q

    def _index(self, index: tuple[int, int]) -> tuple[int, int]:
        i, j = as_ints(index, "index", 2, minimum=0)
        if i > self.divisions[0] or j > self.divisions[1]:
            raise DeformError(f"vertex index {(i, j)} out of range for divisions {self.divisions}")
        return i, j

    def with_vertex(self, index: tuple[int, int], position: ArrayLike) -> Grid2D:
        """A new grid with vertex ``index`` = (i, j) at ``position``: (3,) m world or (2,) m plane (a, b)."""
        V = np.array(self.vertices)
        V[self._index(index)] = self._world(position, "position")
        return self.with_vertices(V)

    def moved(self, index: tuple[int, int], displacement: ArrayLike) -> Grid2D:
        """A new grid with vertex (i, j) moved by ``displacement``: (3,) m world or (2,) m in-plane (du, dv)."""
        d = as_array(displacement, "displacement")
        if d.shape not in ((2,), (3,)):
            raise DeformError(f"displacement must have shape (3,) (world) or (2,) (in-plane), got {d.shape}")
        step = d[0] * self._R[:, 0] + d[1] * self._R[:, 1] if d.shape == (2,) else d
        V = np.array(self.vertices)
        V[self._index(index)] += step
        return self.with_vertices(V)

    def with_corners(self, corners: ArrayLike) -> Grid2D:
        """A new grid mapping the rectangle bilinearly onto the quadrilateral ``corners`` (4, 3) m world or
        (4, 2) m plane (a, b), in the order (a0, b0), (a1, b0), (a1, b1), (a0, b1); all vertices are placed on
        that one bilinear map (e.g. to fit a drawing onto a skewed sheet)."""
        C = as_array(corners, "corners")
        if C.shape not in ((4, 2), (4, 3)):
            raise DeformError(f"corners must have shape (4, 3) or (4, 2), got {C.shape}")
        Q = np.stack([self._world(c, f"corners[{n}]") for n, c in enumerate(C)])
        nu, nv = self.divisions
        s = (np.arange(nu + 1) / nu)[:, None, None]
        t = (np.arange(nv + 1) / nv)[None, :, None]
        V = (1 - s) * (1 - t) * Q[0] + s * (1 - t) * Q[1] + s * t * Q[2] + (1 - s) * t * Q[3]
        return self.with_vertices(V)

    def __repr__(self) -> str:
        return f"Grid2D(extent={self.extent.tolist()}, divisions={self.divisions}, keep_offset={self.keep_offset})"
