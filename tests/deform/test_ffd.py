"""Free-form deformation: the vectorised Bernstein evaluation against a direct triple sum, exact reproduction,
linear precision, the analytic Jacobian against finite differences, composition, hierarchy, time, bad input."""

from __future__ import annotations

from math import comb

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.deform import (
    HierarchicalFFD,
    Lattice,
    MovingLattice,
    bernstein,
    bernstein_derivative,
    child_lattice,
    compose,
)
from armctl.errors import ArmctlError, DeformError

seeds = st.integers(0, 2**32 - 1)
divs = st.tuples(st.integers(1, 4), st.integers(1, 4), st.integers(1, 4))


def random_lattice(rng: np.random.Generator, divisions: tuple[int, int, int], moved: float = 0.0) -> Lattice:
    """A skewed (non-orthogonal, diagonally dominant so well conditioned) lattice, control points jittered."""
    E = np.eye(3) + rng.uniform(-0.4, 0.4, (3, 3)) * (1 - np.eye(3))
    E = E * rng.uniform(0.05, 1.5, 3)[None, :]  # column c = edge c
    lat = Lattice(rng.uniform(-1, 1, 3), E[:, 0], E[:, 1], E[:, 2], divisions)
    if moved:
        lat = lat.with_control_points(lat.control_points + rng.normal(scale=moved, size=lat.control_points.shape))
    return lat


def points_inside(rng: np.random.Generator, lat: Lattice, count: int, lo: float = 0.0, hi: float = 1.0):
    stu = rng.uniform(lo, hi, (count, 3))
    return lat.origin + stu[:, :1] * lat.S + stu[:, 1:2] * lat.T + stu[:, 2:] * lat.U


def triple_sum(lat: Lattice, x: np.ndarray) -> np.ndarray:
    """Sederberg–Parry by the book, one point at a time: local coordinates by cross products, then Σ_ijk."""
    S, T, U, P0 = lat.S, lat.T, lat.U, lat.origin
    s = np.dot(np.cross(T, U), x - P0) / np.dot(np.cross(T, U), S)
    t = np.dot(np.cross(S, U), x - P0) / np.dot(np.cross(S, U), T)
    u = np.dot(np.cross(S, T), x - P0) / np.dot(np.cross(S, T), U)
    l, m, n = lat.divisions
    out = np.zeros(3)
    for i in range(l + 1):
        bi = comb(l, i) * (1 - s) ** (l - i) * s**i
        for j in range(m + 1):
            bj = comb(m, j) * (1 - t) ** (m - j) * t**j
            for k in range(n + 1):
                bk = comb(n, k) * (1 - u) ** (n - k) * u**k
                out += bi * bj * bk * lat.control_points[i, j, k]
    return out


@settings(max_examples=40, deadline=None)
@given(seeds, divs)
def test_vectorised_evaluation_matches_the_direct_triple_sum(seed: int, divisions) -> None:
    rng = np.random.default_rng(seed)
    lat = random_lattice(rng, divisions, moved=0.1)
    x = points_inside(rng, lat, 20)
    expected = np.array([triple_sum(lat, p) for p in x])
    assert np.max(np.abs(lat.apply(x) - expected)) < 1e-12


@settings(max_examples=60, deadline=None)
@given(seeds, divs)
def test_rest_lattice_reproduces_every_point(seed: int, divisions) -> None:
    rng = np.random.default_rng(seed)
    lat = random_lattice(rng, divisions)
    x = points_inside(rng, lat, 50)
    assert np.max(np.abs(lat.apply(x) - x)) < 1e-12
    assert np.max(np.abs(lat.jacobian(x) - np.eye(3))) < 1e-12


@settings(max_examples=40, deadline=None)
@given(seeds, divs)
def test_linear_precision_and_affine_invariance(seed: int, divisions) -> None:
    rng = np.random.default_rng(seed)
    lat = random_lattice(rng, divisions)
    A, b = rng.normal(size=(3, 3)), rng.normal(size=3)
    x = points_inside(rng, lat, 40)
    # control points at rest mapped by an affine map: the points are mapped by the same map
    assert np.max(np.abs(lat.affine(A, b).apply(x) - (x @ A.T + b))) < 1e-12
    assert np.max(np.abs(lat.affine(A, b).jacobian(x) - A)) < 1e-11
    # and for a deformed lattice, the affine map commutes with the deformation (partition of unity)
    bent = random_lattice(np.random.default_rng(seed), divisions, moved=0.1)
    assert np.max(np.abs(bent.affine(A, b).apply(x) - (bent.apply(x) @ A.T + b))) < 1e-12


def test_points_outside_are_unchanged() -> None:
    rng = np.random.default_rng(3)
    lat = random_lattice(rng, (2, 3, 2), moved=0.2)
    stu = rng.uniform(-0.5, 1.5, (300, 3))
    x = lat.origin + stu[:, :1] * lat.S + stu[:, 1:2] * lat.T + stu[:, 2:] * lat.U
    outside = ~np.all((stu >= 0) & (stu <= 1), axis=1)
    assert outside.sum() > 100 and np.array_equal(~lat.inside(x), outside)
    assert np.array_equal(lat.apply(x)[outside], x[outside])
    assert np.array_equal(lat.jacobian(x)[outside], np.broadcast_to(np.eye(3), (outside.sum(), 3, 3)))
    assert np.max(np.abs(lat.apply(x)[~outside] - x[~outside])) > 1e-3  # while the inside ones did move


def central_differences(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    J = np.empty((len(x), 3, 3))
    for c in range(3):
        e = np.zeros(3)
        e[c] = h
        J[:, :, c] = (f(x + e) - f(x - e)) / (2 * h)
    return J


@settings(max_examples=30, deadline=None)
@given(seeds, divs)
def test_jacobian_matches_central_differences(seed: int, divisions) -> None:
    rng = np.random.default_rng(seed)
    lat = random_lattice(rng, divisions, moved=0.15)
    x = points_inside(rng, lat, 25, 0.02, 0.98)
    assert np.max(np.abs(lat.jacobian(x) - central_differences(lat.apply, x))) < 1e-6


def test_bernstein_basis_sums_to_one_and_its_derivative() -> None:
    x = np.linspace(0, 1, 101)
    for degree in range(6):
        B = bernstein(degree, x)
        assert np.max(np.abs(B.sum(axis=1) - 1)) < 1e-14
        h = 1e-6
        fd = (bernstein(degree, x + h) - bernstein(degree, x - h)) / (2 * h)
        assert np.max(np.abs(bernstein_derivative(degree, x) - fd)) < 1e-6


def bent_pair() -> tuple[Lattice, Lattice]:
    a = Lattice.box((0, 0, 0), (1, 1, 1), (2, 2, 2)).moved((1, 1, 1), (0.3, 0.0, 0.1))
    b = Lattice.box((0.2, 0.2, 0.2), (1.2, 1.1, 1.3), (2, 1, 2)).moved((1, 0, 1), (0.0, -0.2, 0.25))
    return a, b


def test_composition_is_sequential_and_order_matters() -> None:
    a, b = bent_pair()
    x = np.random.default_rng(4).uniform(0.35, 0.85, (200, 3))  # a(x) stays well inside b: no face in the way
    ab, ba = compose(a, b), compose(b, a)
    assert np.array_equal(ab.apply(x), b.apply(a.apply(x)))  # first applied first
    assert np.array_equal(ba.apply(x), a.apply(b.apply(x)))
    assert np.max(np.abs(ab.apply(x) - ba.apply(x))) > 1e-3  # far beyond rounding: the orders differ
    assert np.max(np.abs(ab.jacobian(x) - central_differences(ab.apply, x))) < 1e-6
    assert np.array_equal(compose().apply(x), x)


def test_hierarchy_applies_the_child_in_a_parent_cell_first() -> None:
    parent = Lattice.box((0, 0, 0), (1, 2, 1), (2, 2, 2)).moved((1, 1, 1), (0.2, 0.1, -0.1))
    child = child_lattice(parent, (1, 0, 1), (2, 2, 2))
    assert child.origin == pytest.approx([0.5, 0, 0.5]) and pytest.approx([0, 1, 0]) == child.T
    child = child.moved((1, 1, 1), (0.05, 0.05, 0.1))
    h = HierarchicalFFD(parent, [child])
    x = np.random.default_rng(5).uniform([0.51, 0.01, 0.51], [0.99, 0.99, 0.99], (100, 3))  # in the refined cell
    assert np.array_equal(h.apply(x), parent.apply(child.apply(x)))
    assert np.max(np.abs(h.apply(x) - child.apply(parent.apply(x)))) > 1e-3  # the other order differs
    # (away from the child's faces: its Jacobian jumps there, the finite differences would straddle the jump)
    assert np.max(np.abs(h.jacobian(x) - central_differences(h.apply, x))) < 1e-6
    elsewhere = np.random.default_rng(6).uniform([0, 1.1, 0], [0.45, 2, 0.45], (50, 3))
    assert np.array_equal(h.apply(elsewhere), parent.apply(elsewhere))  # the child only acts in its cell
    with pytest.raises(DeformError):
        parent.cell((2, 0, 0))


def test_moving_lattice_bends_only_the_samples_it_meets() -> None:
    bent = Lattice.box((0, -0.1, -0.1), (0.2, 0.1, 0.1), (2, 2, 2)).moved((1, 1, 1), (0, 0, 0.05))
    moving = MovingLattice.translating(bent, lambda t: (0.1 * t, 0.0, 0.0))  # 0.1 m/s along x
    t = np.linspace(0, 10, 401)
    path = np.stack([0.5 * np.ones_like(t), np.zeros_like(t), np.zeros_like(t)], axis=1)  # a tool at rest
    out = moving.apply(path, t)
    region = np.array([moving.at(ti).inside(p[None])[0] for ti, p in zip(t, path)])
    strictly = (0.1 * t < 0.5 - 1e-9) & (0.1 * t + 0.2 > 0.5 + 1e-9)
    assert region.sum() > 50 and (~region).sum() > 50
    assert np.array_equal(out[~region], path[~region])
    assert np.all(out[strictly, 2] > 1e-6)  # the bump lifts the tool while the region passes over it
    for n in np.flatnonzero(region)[::5]:  # the batched evaluation agrees with the lattice at each sample's time
        assert np.allclose(out[n], moving.at(t[n]).apply(path[n : n + 1])[0], rtol=0, atol=1e-15)
        assert np.allclose(
            moving.jacobian(path[n : n + 1], t[n : n + 1])[0],
            moving.at(t[n]).jacobian(path[n : n + 1])[0],
            rtol=0,
            atol=1e-13,
        )
    general = MovingLattice(moving.at)  # the same motion through the general path (one lattice per time)
    assert np.allclose(general.apply(path, t), out, rtol=0, atol=1e-15)


def test_keyframed_lattice_interpolates_control_points() -> None:
    lat = Lattice.box((0, 0, 0), (1, 1, 1), (1, 1, 1))
    rest = lat.control_points
    keys = np.stack([rest, rest + [0, 0, 0.1], rest + [0.2, 0, 0]])
    moving = MovingLattice.keyframed(lat, [0.0, 1.0, 3.0], keys)
    assert np.array_equal(moving.at(-5).control_points, keys[0])
    assert np.array_equal(moving.at(1.0).control_points, keys[1])
    assert np.allclose(moving.at(2.0).control_points, (keys[1] + keys[2]) / 2, atol=1e-15)
    assert np.array_equal(moving.at(9).control_points, keys[2])
    x = np.full((3, 3), 0.5)
    assert np.allclose(
        moving.apply(x, [0.0, 0.5, 3.0]), [[0.5, 0.5, 0.5], [0.5, 0.5, 0.55], [0.7, 0.5, 0.5]], atol=1e-14
    )
    rng = np.random.default_rng(7)
    lat2 = Lattice.box((0, 0, 0), (1, 1, 1), (2, 3, 2))
    bent = lat2.control_points + rng.normal(scale=0.05, size=(4, *lat2.control_points.shape))
    moving = MovingLattice.keyframed(lat2, [0.0, 1.0, 2.5, 3.0], bent)
    x, t = rng.uniform(-0.2, 1.2, (500, 3)), rng.uniform(-1, 4, 500)
    general = MovingLattice(moving.at)  # the batched blend of keys against one lattice per sample time
    assert np.allclose(moving.apply(x, t), general.apply(x, t), rtol=0, atol=1e-14)
    assert np.allclose(moving.jacobian(x, t), general.jacobian(x, t), rtol=0, atol=1e-13)
    with pytest.raises(DeformError):
        MovingLattice.keyframed(lat, [0.0, 0.0, 1.0], keys)


@pytest.mark.parametrize(
    "make",
    [
        lambda: Lattice((0, 0, 0), (1, 0, 0), (0, 1, 0), (1, 1, 0)),  # coplanar edges
        lambda: Lattice((0, 0, 0), (1, 0, 0), (0, 1, 0), (1, 1, 1e-12)),  # nearly coplanar
        lambda: Lattice((0, 0, 0), (0, 0, 0), (0, 1, 0), (0, 0, 1)),  # zero edge
        lambda: Lattice((0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (0, 1, 1)),  # zero divisions
        lambda: Lattice((0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (2, -1, 1)),
        lambda: Lattice((0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (2.0, 1, 1)),  # not an integer
        lambda: Lattice((0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (2, 1)),
        lambda: Lattice((0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1), np.zeros((2, 2, 3, 3))),
        lambda: Lattice((0, np.nan, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)),
        lambda: Lattice((0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)),
        lambda: Lattice((0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, np.inf)),
        lambda: Lattice.box((0, 0, 0), (1, 1, 1)).apply([0.5, 0.5, 0.5]),  # one point must be (1, 3)
        lambda: Lattice.box((0, 0, 0), (1, 1, 1)).apply([[0.5, np.nan, 0.5]]),
        lambda: Lattice.box((0, 0, 0), (1, 1, 1)).moved((2, 0, 0), (0, 0, 1)),
        lambda: Lattice.box((0, 0, 0), (1, 1, 1)).moved((0, 0, 0), (0, 0, np.nan)),
        lambda: Lattice.box((0, 0, 0), (1, 1, 1)).with_control_points(np.full((2, 2, 2, 3), np.nan)),
        lambda: compose(Lattice.box((0, 0, 0), (1, 1, 1)), "not a deformation"),
    ],
)
def test_bad_input_raises_deform_error(make) -> None:
    with pytest.raises(DeformError) as info:
        make()
    assert isinstance(info.value, ArmctlError) and str(info.value)


def test_degenerate_message_is_clear() -> None:
    with pytest.raises(DeformError, match="coplanar"):
        Lattice((0, 0, 0), (1, 0, 0), (0, 1, 0), (2, 3, 0))
