"""Deformation files (TOML): a free-form deformation lattice or a 2-D grid, read into :mod:`armctl.deform` objects.

Units: metres (and m/s); a file holds exactly one deformation, a ``[lattice]`` or a ``[grid]`` table. Every
problem raises :class:`~armctl.errors.ConfigError` naming the file and the key path (``lattice.move[1].index``),
unknown keys included. Every number is bounded (:data:`MAX_COORDINATE`, the ``MAX_*_DIVISIONS``,
:data:`MAX_CHILDREN`), so a file cannot ask for more memory or time than a few megabytes' worth.

A lattice (Sederberg–Parry FFD; points outside the lattice are left unchanged, so keep the outer control
points at rest for a smooth edit)::

    [lattice]
    origin = [0.10, -0.10, 0.05]   # corner P0, m
    s = [0.20, 0.0, 0.0]           # edge vectors S, T, U, m (any non-coplanar three)
    t = [0.0, 0.20, 0.0]
    u = [0.0, 0.0, 0.20]
    divisions = [2, 2, 2]          # l, m, n ≥ 1: (l+1)(m+1)(n+1) control points

    [[lattice.move]]               # displaced control points, any number
    index = [1, 1, 1]              # 0 ≤ i ≤ l, 0 ≤ j ≤ m, 0 ≤ k ≤ n; each point at most once
    by = [0.0, 0.0, 0.02]          # displacement, m ... or
    # to = [0.2, 0.0, 0.17]        # ... new position, m (exactly one of by / to)

    [[lattice.child]]              # optional refinement of one cell (hierarchical FFD): children first,
    cell = [0, 1, 1]               # then the parent; 0 ≤ i < l, 0 ≤ j < m, 0 ≤ k < n
    divisions = [2, 2, 2]          # the child's own divisions (default [1, 1, 1])
    [[lattice.child.move]]         # the child's control points, indices within the child
    index = [1, 1, 1]
    by = [0.0, 0.01, 0.0]

    [lattice.motion]               # optional: a moving lattice
    velocity = [0.0, 0.05, 0.0]    # m/s: the whole (deformed) lattice, children too, is carried along
                                   # velocity·t, t in s from the trajectory's first sample

A 2-D grid (bilinear, over the best-fit plane of the tool path, built around the path it is applied to;
points outside its rectangle are left unchanged, so give it a margin)::

    [grid]
    divisions = [2, 2]             # nu, nv ≥ 1 cells along the plane's u (≈ base x) and v axes
    margin = 0.02                  # m added around the path's bounding rectangle (default 0.01)
    corners_by = [[0, 0, 0], [0.01, 0, 0], [0.01, 0.01, 0], [0, 0, 0]]  # move the 4 outer corners, m ... or
    # corners = [[x, y, z], [x, y, z], [x, y, z], [x, y, z]]          # ... place them, m (world)
    #   corner order: (u0, v0), (u1, v0), (u1, v1), (u0, v1)
    [[grid.move]]                  # ... and/or move single vertices (after the corners)
    index = [1, 1]                 # 0 ≤ i ≤ nu, 0 ≤ j ≤ nv
    by = [0.0, 0.0, 0.01]          # m: (dx, dy, dz) world, or (du, dv) in the plane; or to = [x, y, z]

:func:`load_deformation` returns a :class:`LatticeFile` or :class:`GridFile`. Both are *edits* for
:func:`armctl.edit.path_edit.edit_trajectory` (call them with poses, times, orientation) and can list their
control nets for a plot (:meth:`control_nets`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from armctl.deform import Grid2D, HierarchicalFFD, Lattice, MovingLattice, PlaneFit, deform_poses, fit_plane
from armctl.errors import ConfigError, DeformError
from armctl.files import shorten
from armctl.model.toml_table import TomlTable, describe, read_toml, type_name

__all__ = [
    "load_deformation",
    "parse_deformation",
    "LatticeFile",
    "GridFile",
    "ControlNet",
    "MAX_COORDINATE",
    "MAX_LATTICE_DIVISIONS",
    "MAX_CHILDREN",
    "MAX_GRID_DIVISIONS",
    "LINE_WIDTH",
]


class ControlNet(NamedTuple):
    """A lattice's (or grid's) control points at rest and as moved, both (a, b, c, 3) m (a grid has c = 1)."""

    rest: NDArray[np.float64]
    moved: NDArray[np.float64]


# ---------------------------------------------------------------------------------------------- reader


MAX_COORDINATE = 10.0  # m: every position, edge, displacement and margin; m/s: a moving lattice's speed
MAX_LATTICE_DIVISIONS = 32  # per axis, a lattice's or child's: at most 33³ control points (0.9 MB)
MAX_CHILDREN = 64  # refined cells of one lattice
MAX_GRID_DIVISIONS = 256  # per axis of a grid: at most 257² vertices (1.6 MB)
# m: a tool path less than this wide across its main direction is a line to a grid: one encoder tick (0.088°)
# moves a tool 0.3-0.8 m out by 0.46-1.2 mm, so a narrower path's sideways spread is tracking noise or sag, and
# the plane it fits is that noise's (GridFile.plane says so).
LINE_WIDTH = 1e-3


class _Table(TomlTable):
    """A table of a deformation file: :class:`~armctl.model.toml_table.TomlTable` plus bounded vectors and
    index triples."""

    def bounded_numbers(self, value: object, name: str, sizes: tuple[int, ...], unit: str = "m") -> NDArray[np.float64]:
        """:meth:`numbers`, each within ±:data:`MAX_COORDINATE` ``unit``."""
        v = self.numbers(value, name, sizes)
        for i, x in enumerate(v):
            if abs(x) > MAX_COORDINATE:
                raise self.error(
                    f"{name}[{i}]", f"must be in [{-MAX_COORDINATE:g}, {MAX_COORDINATE:g}] {unit}, got {x:.6g}"
                )
        return v

    def vector(self, name: str, sizes: tuple[int, ...] = (3,), unit: str = "m") -> NDArray[np.float64]:
        return self.bounded_numbers(self.get(name), name, sizes, unit)

    def integers(
        self, name: str, count: int, minimum: int, default: tuple[int, ...] | None = None, *, maximum: int | None = None
    ) -> tuple[int, ...]:
        value = self.get(name, required=default is None)
        if value is None:
            assert default is not None  # absent and not required: there is a default
            return default
        if not isinstance(value, list) or len(value) != count:
            raise self.error(name, f"must be an array of {count} integers, got {describe(value)}")
        out = []
        for i, v in enumerate(value):
            if isinstance(v, bool) or not isinstance(v, int):
                raise self.error(f"{name}[{i}]", f"must be an integer, got {type_name(v)}")
            if v < minimum:
                raise self.error(f"{name}[{i}]", f"must be ≥ {minimum}, got {shorten(str(v))}")
            if maximum is not None and v > maximum:
                raise self.error(f"{name}[{i}]", f"must be ≤ {maximum}, got {shorten(str(v))}")
            out.append(v)
        return tuple(out)

    def points(self, name: str, count: int) -> NDArray[np.float64]:
        value = self.get(name)
        if not isinstance(value, list) or len(value) != count:
            raise self.error(name, f"must be an array of {count} points [x, y, z], got {describe(value)}")
        return np.stack([self.bounded_numbers(v, f"{name}[{i}]", (3,)) for i, v in enumerate(value)])


# ---------------------------------------------------------------------------------------------- lattice


@dataclass(frozen=True, eq=False)
class LatticeFile:
    """A ``[lattice]`` file: the ``lattice`` (control points moved), its ``children`` (each moved, applied
    before the parent) and the ``velocity`` (3,) m/s of a moving lattice, or None."""

    path: Path
    lattice: Lattice
    children: tuple[Lattice, ...] = ()
    velocity: NDArray[np.float64] | None = None

    @property
    def static(self) -> Lattice | HierarchicalFFD:
        """The deformation at t = 0 (the lattice alone, or the hierarchy when there are children)."""
        return HierarchicalFFD(self.lattice, self.children) if self.children else self.lattice

    @property
    def deformation(self) -> object:
        """The deformation: :attr:`static`, or a time-varying one (``at(t)``) when the lattice moves."""
        if self.velocity is None:
            return self.static
        if not self.children:
            v = self.velocity
            return MovingLattice.translating(self.lattice, lambda t: v * t)
        return _MovingHierarchy(self.lattice, self.children, self.velocity)

    def __call__(self, poses: NDArray[np.float64], times: NDArray[np.float64], orientation: str) -> NDArray[np.float64]:
        """As an edit: the poses deformed (a moving lattice at ``times − times[0]``)."""
        if self.velocity is None:
            return deform_poses(poses, self.static, orientation)
        t = np.asarray(times, dtype=float)
        return deform_poses(poses, self.deformation, orientation, times=t - t[0])  # type: ignore[arg-type]

    def control_nets(self, points: NDArray[np.float64] | None = None) -> list[ControlNet]:
        """The parent's and every child's control points at rest and moved (at t = 0), for plotting."""
        return [
            ControlNet(lat.rest_control_points(), np.asarray(lat.control_points))
            for lat in (self.lattice, *self.children)
        ]


class _MovingHierarchy:
    """A hierarchical lattice carried along ``velocity·t`` (every lattice in it translated alike)."""

    def __init__(self, parent: Lattice, children: tuple[Lattice, ...], velocity: NDArray[np.float64]) -> None:
        self.parent, self.children, self.velocity = parent, children, velocity

    def at(self, t: float) -> HierarchicalFFD:
        o = self.velocity * t

        def shifted(lat: Lattice) -> Lattice:
            return Lattice(lat.origin + o, lat.S, lat.T, lat.U, lat.divisions, np.asarray(lat.control_points) + o)

        return HierarchicalFFD(shifted(self.parent), tuple(shifted(c) for c in self.children))


def _moves(t: _Table, name: str, lattice: Lattice) -> Lattice:
    """``lattice`` with the control points of the ``[[…move]]`` tables moved."""
    cp = np.array(lattice.control_points)
    seen: dict[tuple[int, ...], str] = {}
    for m in t.tables(name):
        index = m.integers("index", 3, 0)
        if any(i > d for i, d in zip(index, lattice.divisions)):
            raise m.error(
                "index",
                f"{list(index)} is out of range for divisions {list(lattice.divisions)} (0 ≤ index ≤ divisions)",
            )
        if index in seen:
            raise m.error("index", f"control point {list(index)} is already moved by {seen[index]}")
        seen[index] = m.key
        cp[index] = _displaced(m, cp[index], (3,))
        m.finish()
    return lattice.with_control_points(cp)


def _displaced(m: _Table, rest: NDArray[np.float64], by_sizes: tuple[int, ...]) -> NDArray[np.float64]:
    """The new position of one point from a move table's ``by`` or ``to`` (exactly one of them)."""
    if m.has("by") == m.has("to"):
        m.get("by", required=False), m.get("to", required=False)
        raise m.error(None, "give exactly one of by = [dx, dy, dz] (displacement, m) or to = [x, y, z] (m)")
    if m.has("to"):
        return m.vector("to")
    return rest + m.vector("by", by_sizes)


def _lattice(t: _Table) -> LatticeFile:
    origin, S, T, U = t.vector("origin"), t.vector("s"), t.vector("t"), t.vector("u")
    divisions = t.integers("divisions", 3, 1, maximum=MAX_LATTICE_DIVISIONS)
    try:
        rest = Lattice(origin, S, T, U, divisions)
    except DeformError as exc:
        raise ConfigError(t.path, f"{t.sub('s')}, {t.sub('t')}, {t.sub('u')}", str(exc)) from None
    lattice = _moves(t, "move", rest)
    children = []
    child_tables = t.tables("child")
    if len(child_tables) > MAX_CHILDREN:
        raise t.error("child", f"{len(child_tables)} refined cells; at most {MAX_CHILDREN}")
    for c in child_tables:
        cell = c.integers("cell", 3, 0)
        if any(i >= d for i, d in zip(cell, divisions)):
            raise c.error(
                "cell",
                f"{list(cell)} is out of range for the parent's divisions {list(divisions)} (0 ≤ cell < divisions)",
            )
        child = rest.cell(cell, c.integers("divisions", 3, 1, default=(1, 1, 1), maximum=MAX_LATTICE_DIVISIONS))
        children.append(_moves(c, "move", child))
        c.finish()
    velocity = None
    motion = t.table("motion")
    if motion is not None:
        velocity = motion.vector("velocity", unit="m/s")
        motion.finish()
    t.finish()
    return LatticeFile(t.path, lattice, tuple(children), velocity)


# ------------------------------------------------------------------------------------------------- grid


@dataclass(frozen=True, eq=False)
class GridFile:
    """A ``[grid]`` file: a :class:`~armctl.deform.Grid2D` of ``divisions`` laid around the path it is applied
    to with ``margin`` m, its corners placed (``corners``) or moved (``corners_by``), then single vertices
    moved (``moves``: (index, kind "by" | "to", value))."""

    path: Path
    divisions: tuple[int, int]
    margin: float
    corners: NDArray[np.float64] | None = None
    corners_by: NDArray[np.float64] | None = None
    moves: tuple[tuple[tuple[int, int], str, NDArray[np.float64]], ...] = ()

    def plane(self, points: NDArray[np.float64]) -> PlaneFit:
        """The plane the grid is laid on around tool points (N, 3) m: their best-fit plane, or — a path
        nearly on a line or at a point (:data:`LINE_WIDTH`) — the plane through its line
        whose normal is nearest +z (``degenerate``, with the extents that made it so)."""
        try:
            return fit_plane(points, LINE_WIDTH)
        except DeformError as exc:
            raise DeformError(f"{self.path}: grid: {exc}") from None

    def grid(self, points: NDArray[np.float64]) -> Grid2D:
        """The grid around tool points (N, 3) m, deformed as the file says, on :meth:`plane`."""
        try:
            g = Grid2D.around(points, self.divisions, self.margin, frame=self.plane(points).frame)
        except DeformError as exc:
            raise DeformError(f"{self.path}: grid: {exc}") from None
        if self.corners is not None:
            g = g.with_corners(self.corners)
        elif self.corners_by is not None:
            rest = g.rest_vertices()
            nu, nv = self.divisions
            g = g.with_corners(rest[[0, nu, nu, 0], [0, 0, nv, nv]] + self.corners_by)
        for index, kind, value in self.moves:
            g = g.moved(index, value) if kind == "by" else g.with_vertex(index, value)
        return g

    def __call__(self, poses: NDArray[np.float64], times: NDArray[np.float64], orientation: str) -> NDArray[np.float64]:
        """As an edit: the poses deformed by the grid built around their positions."""
        return deform_poses(poses, self.grid(np.asarray(poses)[:, :3, 3]), orientation)

    def control_nets(self, points: NDArray[np.float64] | None = None) -> list[ControlNet]:
        """The grid's vertices at rest and moved, (nu+1, nv+1, 1, 3) m, around tool points (N, 3) m."""
        if points is None:
            raise ValueError("a grid is laid around a path: give its points")
        g = self.grid(points)
        return [ControlNet(g.rest_vertices()[:, :, None], np.asarray(g.vertices)[:, :, None])]


def _grid(t: _Table) -> GridFile:
    divisions = t.integers("divisions", 2, 1, maximum=MAX_GRID_DIVISIONS)
    margin = t.number("margin", 0.01)
    if margin < 0:
        raise t.error("margin", f"must be ≥ 0, got {margin:.6g}")
    if margin > MAX_COORDINATE:
        raise t.error("margin", f"must be ≤ {MAX_COORDINATE:g} m, got {margin:.6g}")
    corners = corners_by = None
    if t.has("corners") and t.has("corners_by"):
        raise t.error("corners", "give corners (new positions) or corners_by (displacements), not both")
    if t.has("corners"):
        corners = t.points("corners", 4)
    elif t.has("corners_by"):
        corners_by = t.points("corners_by", 4)
    moves = []
    seen: dict[tuple[int, ...], str] = {}
    for m in t.tables("move"):
        index = m.integers("index", 2, 0)
        if any(i > d for i, d in zip(index, divisions)):
            raise m.error(
                "index", f"{list(index)} is out of range for divisions {list(divisions)} (0 ≤ index ≤ divisions)"
            )
        if index in seen:
            raise m.error("index", f"vertex {list(index)} is already moved by {seen[index]}")
        seen[index] = m.key
        if m.has("by") == m.has("to"):
            m.get("by", required=False), m.get("to", required=False)
            raise m.error(None, "give exactly one of by = [dx, dy, dz] or [du, dv] (m) or to = [x, y, z] (m)")
        kind = "to" if m.has("to") else "by"
        moves.append(((index[0], index[1]), kind, m.vector(kind, (3,) if kind == "to" else (2, 3))))
        m.finish()
    t.finish()
    return GridFile(t.path, (divisions[0], divisions[1]), margin, corners, corners_by, tuple(moves))


# --------------------------------------------------------------------------------------------- entry


def parse_deformation(data: dict[str, Any], path: str | Path = "<deformation>") -> LatticeFile | GridFile:
    """Validate parsed TOML ``data`` (from the file at ``path``, for messages) into a deformation file."""
    path = Path(path)
    top = _Table(data, path, "")
    kinds = [k for k in ("lattice", "grid") if top.has(k)]
    if len(kinds) != 1:
        top.get("lattice", required=False), top.get("grid", required=False)
        top.finish()  # an unknown table is the likelier mistake: name it first
        raise ConfigError(
            path,
            None,
            "expected exactly one deformation: a [lattice] or a [grid] table"
            + (" (found both)" if len(kinds) == 2 else ""),
        )
    table = top.table(kinds[0])
    assert table is not None
    top.finish()
    return _lattice(table) if kinds[0] == "lattice" else _grid(table)


def load_deformation(path: str | Path) -> LatticeFile | GridFile:
    """Read and validate the deformation file at ``path``. Raises :class:`ConfigError` naming file and key."""
    return parse_deformation(read_toml(path), path)
