"""2D grid deformation: identity, continuity across cell edges, corner mapping, outside points, Jacobian."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.deform import Grid2D, fit_plane, plane_frame
from armctl.errors import DeformError
from armctl.transforms import matrix_from_rotvec

seeds = st.integers(0, 2**32 - 1)


def tilted_drawing(rng: np.random.Generator, count: int = 200, offset: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Points on a random tilted plane (plus an optional out-of-plane jitter) and that plane's 4x4 frame."""
    F = np.eye(4)
    F[:3, :3] = matrix_from_rotvec(rng.normal(scale=0.8, size=3))
    F[:3, 3] = rng.uniform(-0.5, 0.5, 3)
    ab = rng.uniform([-0.2, -0.1], [0.3, 0.15], (count, 2))
    h = rng.uniform(-offset, offset, count) if offset else np.zeros(count)
    return F[:3, 3] + ab[:, :1] * F[:3, 0] + ab[:, 1:] * F[:3, 1] + h[:, None] * F[:3, 2], F


@settings(max_examples=40, deadline=None)
@given(seeds, st.integers(1, 5), st.integers(1, 5))
def test_rest_grid_is_the_identity(seed: int, nu: int, nv: int) -> None:
    rng = np.random.default_rng(seed)
    pts, _ = tilted_drawing(rng, offset=0.01)
    grid = Grid2D.around(pts, (nu, nv), margin=0.01)
    assert grid.inside(pts).all()
    assert np.max(np.abs(grid.apply(pts) - pts)) < 1e-12
    assert np.max(np.abs(grid.jacobian(pts) - np.eye(3))) < 1e-12


def test_plane_frame_of_a_horizontal_drawing_is_the_base_axes() -> None:
    pts = np.random.default_rng(0).uniform([0.1, -0.1, 0.2], [0.3, 0.1, 0.2], (50, 3))
    F = plane_frame(pts)
    assert np.allclose(F[:3, :3], np.eye(3), atol=1e-12) and F[2, 3] == pytest.approx(0.2)
    vertical = pts[:, [0, 2, 1]]  # the same drawing in the x-z plane
    Fv = plane_frame(vertical)
    assert np.allclose(Fv[:3, 0], [1, 0, 0]) and np.allclose(Fv[:3, 1], [0, 0, 1])  # v points up
    assert np.linalg.det(Fv[:3, :3]) == pytest.approx(1.0)


def random_bent_grid(rng: np.random.Generator, divisions=(4, 3)) -> tuple[Grid2D, np.ndarray]:
    pts, F = tilted_drawing(rng)
    grid = Grid2D.around(pts, divisions, margin=0.02, frame=F)
    V = grid.vertices + rng.normal(scale=0.02, size=grid.vertices.shape)
    return grid.with_vertices(V), F


@settings(max_examples=30, deadline=None)
@given(seeds)
def test_continuous_across_interior_cell_edges(seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid, F = random_bent_grid(rng)
    (a0, a1), (b0, b1) = grid.extent
    nu, nv = grid.divisions
    eps = 1e-9
    for i in range(1, nu):  # edges a = const
        a = a0 + (a1 - a0) * i / nu
        b = rng.uniform(b0, b1, 20)
        h = rng.uniform(-0.01, 0.01, 20)
        lo = F[:3, 3] + (a - eps) * F[:3, 0] + b[:, None] * F[:3, 1] + h[:, None] * F[:3, 2]
        assert np.max(np.linalg.norm(grid.apply(lo + 2 * eps * F[:3, 0]) - grid.apply(lo), axis=1)) < 100 * eps
    for j in range(1, nv):  # edges b = const
        b = b0 + (b1 - b0) * j / nv
        a = rng.uniform(a0, a1, 20)
        lo = F[:3, 3] + a[:, None] * F[:3, 0] + (b - eps) * F[:3, 1]
        assert np.max(np.linalg.norm(grid.apply(lo + 2 * eps * F[:3, 1]) - grid.apply(lo), axis=1)) < 100 * eps


def test_corner_mapping_is_exact_at_corners_and_bilinear_along_edges() -> None:
    rng = np.random.default_rng(1)
    pts, F = tilted_drawing(rng)
    grid = Grid2D.around(pts, (3, 4), frame=F)
    quad = np.array(grid.rest_vertices()[[0, -1, -1, 0], [0, 0, -1, -1]]) + rng.normal(scale=0.05, size=(4, 3))
    fit = grid.with_corners(quad)
    (a0, a1), (b0, b1) = grid.extent
    o, u, v = F[:3, 3], F[:3, 0], F[:3, 1]
    corners = o + np.array([[a0, b0], [a1, b0], [a1, b1], [a0, b1]]) @ np.stack([u, v])
    assert np.max(np.abs(fit.apply(corners) - quad)) < 1e-15 * 10
    lam = np.linspace(0, 1, 41)[:, None]
    for c in range(4):  # along each edge: the straight segment between the mapped corners, at the same fraction
        edge = (1 - lam) * corners[c] + lam * corners[(c + 1) % 4]
        assert np.max(np.abs(fit.apply(edge) - ((1 - lam) * quad[c] + lam * quad[(c + 1) % 4]))) < 1e-12
    s, t = rng.uniform(0, 1, (2, 100, 1))  # inside: one bilinear map, whatever the cell
    x = o + (a0 + s * (a1 - a0)) * u + (b0 + t * (b1 - b0)) * v
    want = (1 - s) * (1 - t) * quad[0] + s * (1 - t) * quad[1] + s * t * quad[2] + (1 - s) * t * quad[3]
    assert np.max(np.abs(fit.apply(x) - want)) < 1e-12


def test_points_outside_the_rectangle_are_unchanged() -> None:
    rng = np.random.default_rng(2)
    grid, F = random_bent_grid(rng)
    (a0, a1), (b0, b1) = grid.extent
    ab = rng.uniform([a0 - 0.3, b0 - 0.3], [a1 + 0.3, b1 + 0.3], (500, 2))
    x = F[:3, 3] + ab @ F[:3, :2].T + rng.uniform(-0.05, 0.05, (500, 1)) * F[:3, 2]
    out = ~((ab[:, 0] >= a0) & (ab[:, 0] <= a1) & (ab[:, 1] >= b0) & (ab[:, 1] <= b1))
    assert out.sum() > 100 and np.array_equal(grid.inside(x), ~out)
    assert np.array_equal(grid.apply(x)[out], x[out])
    assert np.max(np.abs(grid.apply(x)[~out] - x[~out])) > 1e-3


def test_jacobian_matches_central_differences() -> None:
    rng = np.random.default_rng(3)
    grid, F = random_bent_grid(rng)
    (a0, a1), (b0, b1) = grid.extent
    nu, nv = grid.divisions
    cell = rng.integers(0, [nu, nv], (100, 2))
    frac = rng.uniform(0.01, 0.99, (100, 2))  # away from cell edges, where the Jacobian jumps
    ab = np.array([a0, b0]) + (cell + frac) / [nu, nv] * [a1 - a0, b1 - b0]
    x = F[:3, 3] + ab @ F[:3, :2].T + rng.uniform(-0.05, 0.05, (100, 1)) * F[:3, 2]
    for g in (grid, Grid2D(grid.frame, grid.extent, grid.divisions, grid.vertices, keep_offset=False)):
        h = 1e-6
        fd = np.stack([(g.apply(x + h * e) - g.apply(x - h * e)) / (2 * h) for e in np.eye(3)], axis=-1)
        assert np.max(np.abs(g.jacobian(x) - fd)) < 1e-7


def test_vertex_edits_and_offsets() -> None:
    pts = np.random.default_rng(4).uniform([0, 0, 0], [0.4, 0.2, 0], (30, 3))
    grid = Grid2D.around(pts, (2, 2), margin=0.05)
    rest = grid.rest_vertices()
    moved = grid.moved((1, 1), (0.01, -0.02))  # in-plane (du, dv)
    assert np.allclose(moved.apply(rest[1, 1][None])[0], rest[1, 1] + [0.01, -0.02, 0], atol=1e-15)
    lifted = grid.with_vertex((1, 1), rest[1, 1] + [0, 0, 0.03])
    above = rest[1, 1] + [0, 0, 0.01]
    assert np.allclose(lifted.apply(above[None])[0], rest[1, 1] + [0, 0, 0.04], atol=1e-15)  # offset kept
    flat = Grid2D(grid.frame, grid.extent, grid.divisions, lifted.vertices, keep_offset=False)
    assert np.allclose(flat.apply(above[None])[0], rest[1, 1] + [0, 0, 0.03], atol=1e-15)  # projected
    assert np.array_equal(grid.vertices, rest)  # the editors return new grids


@pytest.mark.parametrize(
    "make",
    [
        lambda: Grid2D(np.eye(4), [[0, 1], [0, 1]], (0, 1)),
        lambda: Grid2D(np.eye(4), [[0, 1], [0, 1]], (1.5, 1)),
        lambda: Grid2D(np.eye(4), [[0, 0], [0, 1]]),  # zero-width rectangle
        lambda: Grid2D(np.eye(4) * 2, [[0, 1], [0, 1]]),  # not a rigid frame
        lambda: Grid2D(np.eye(4), [[0, 1], [0, 1]], (1, 1), np.zeros((3, 2, 3))),
        lambda: Grid2D(np.eye(4), [[0, 1], [0, np.nan]]),
        lambda: Grid2D.around([[0, 0, 0], [1, 0, 0], [2, 0, 0]]),  # collinear, no margin: zero height
        lambda: Grid2D.around([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 0.1]], plane_tol=0.01),
        lambda: Grid2D(np.eye(4), [[0, 1], [0, 1]]).apply([[0.5, 0.5]]),
        lambda: Grid2D(np.eye(4), [[0, 1], [0, 1]]).moved((2, 0), (0.1, 0)),
        lambda: Grid2D(np.eye(4), [[0, 1], [0, 1]]).with_corners(np.zeros((3, 3))),
    ],
)
def test_bad_input_raises_deform_error(make) -> None:
    with pytest.raises(DeformError):
        make()


def test_collinear_points_with_a_margin_get_a_grid() -> None:
    line = np.stack([np.linspace(0, 1, 5), np.zeros(5), np.zeros(5)], axis=1)
    grid = Grid2D.around(line, (2, 1), margin=0.1)
    assert np.allclose(grid.frame[:3, 2], [0, 0, 1]) and np.allclose(grid.apply(line), line, atol=1e-15)


def test_fit_plane_says_when_points_do_not_define_their_plane() -> None:
    x = np.linspace(0.0, 0.05, 21)
    sagged = np.column_stack([x, np.zeros(21), 2e-4 * (1 - ((x - 0.025) / 0.025) ** 2)])  # 50 mm, sag 0.2 mm
    fit = fit_plane(sagged, line_width=1e-3)
    assert (fit.shape, fit.rule) == ("line", "best fit") and fit.degenerate
    assert fit.length_m == pytest.approx(0.05, abs=1e-12) and fit.width_m == pytest.approx(2e-4, abs=1e-12)
    assert np.array_equal(fit.frame, plane_frame(sagged))  # the frame is plane_frame's, whatever the tolerance
    assert abs(fit.normal[1]) == pytest.approx(1.0) and fit.thickness_m == pytest.approx(0.0, abs=1e-15)
    assert fit_plane(sagged).shape == "plane"  # no tolerance: any resolved width is a plane
    straight = np.column_stack([x, 2 * x, np.zeros(21)])
    exact = fit_plane(straight)
    assert (exact.shape, exact.rule) == ("line", "nearest +z") and exact.normal == pytest.approx([0, 0, 1])
    dot = fit_plane(np.array([[0.1, 0.2, 0.3], [0.1, 0.2, 0.3004]]), line_width=1e-3)
    assert dot.shape == "point" and dot.length_m == pytest.approx(4e-4, abs=1e-12)
    sheet = np.column_stack([x, (x - 0.025) ** 2 * 8, np.full(21, 0.1)])  # 50 × 5 mm, flat
    assert fit_plane(sheet, line_width=1e-3).shape == "plane"
