"""Global deformations: the classic taper profile, twist angles, frames, analytic Jacobians."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.deform import Taper, Twist, taper, taper_matrix, taper_scale, twist, twist_matrix
from armctl.errors import DeformError
from armctl.transforms import matrix_from_rotvec

seeds = st.integers(0, 2**32 - 1)


def random_frame(rng: np.random.Generator) -> np.ndarray:
    F = np.eye(4)
    F[:3, :3] = matrix_from_rotvec(rng.normal(size=3))
    F[:3, 3] = rng.uniform(-1, 1, 3)
    return F


def central_differences(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    return np.stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(3)], axis=-1)


def test_classic_taper_is_one_at_z_min_and_zero_at_z_max() -> None:
    for z_min, z_max in [(0.0, 1.0), (-0.3, 0.2), (0.1, 0.7)]:
        M = taper_matrix([[0.3, -0.2, z_min], [0.3, -0.2, z_max]], z_min, z_max)
        assert np.array_equal(M[0], np.eye(3)) and np.array_equal(M[1], np.diag([0.0, 0.0, 1.0]))
        z = np.linspace(z_min - 0.5, z_max + 0.5, 50)
        assert np.allclose(taper_scale(z, z_min, z_max)[0], (z_max - z) / (z_max - z_min), rtol=0, atol=1e-15)
        p = np.array([[0.3, -0.2, z_max]])
        assert np.array_equal(taper(p, z_min, z_max), [[0.0, 0.0, z_max]])  # the apex: on the axis


def test_taper_to_a_factor_and_clamped() -> None:
    h, _ = taper_scale(np.array([0.0, 0.5, 1.0, 2.0, -1.0]), 0.0, 1.0, factor=0.5)
    assert h == pytest.approx([1.0, 0.75, 0.5, 0.0, 1.5])
    h, dh = taper_scale(np.array([0.0, 0.5, 1.0, 2.0, -1.0]), 0.0, 1.0, factor=0.5, clamp=True)
    assert h == pytest.approx([1.0, 0.75, 0.5, 0.5, 1.0]) and dh[3:] == pytest.approx([0, 0])


def test_taper_is_m_of_p_times_p_and_follows_its_frame() -> None:
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (100, 3))
    M = taper_matrix(x, -0.5, 0.8, 0.3)
    assert np.allclose(taper(x, -0.5, 0.8, 0.3), np.einsum("nij,nj->ni", M, x), atol=1e-15)
    F = random_frame(rng)
    local = (x - F[:3, 3]) @ F[:3, :3]
    want = local * np.c_[taper_scale(local[:, 2], -0.5, 0.8, 0.3)[0][:, None].repeat(2, 1), np.ones(100)]
    assert np.allclose(taper(x, -0.5, 0.8, 0.3, frame=F), want @ F[:3, :3].T + F[:3, 3], atol=1e-14)


@settings(max_examples=100, deadline=None)
@given(seeds, st.floats(-20, 20))
def test_twist_turns_by_k_z_and_keeps_radius_and_height(seed: int, k: float) -> None:
    rng = np.random.default_rng(seed)
    x = rng.uniform(-0.5, 0.5, (50, 3))
    y = twist(x, k)
    turn = np.arctan2(y[:, 1], y[:, 0]) - np.arctan2(x[:, 1], x[:, 0]) - k * x[:, 2]
    assert np.max(np.abs(np.angle(np.exp(1j * turn)))) < 1e-12
    assert np.max(np.abs(np.hypot(y[:, 0], y[:, 1]) - np.hypot(x[:, 0], x[:, 1]))) < 1e-15 * 10
    assert np.array_equal(y[:, 2], x[:, 2])
    assert np.allclose(np.einsum("nij,nj->ni", twist_matrix(x, k), x), y, atol=1e-15)


def test_twist_about_another_axis_keeps_distance_to_it_and_position_along_it() -> None:
    rng = np.random.default_rng(1)
    F = random_frame(rng)
    axis, c = F[:3, 2], F[:3, 3]
    x = rng.uniform(-1, 1, (100, 3))
    y = twist(x, 3.0, frame=F)
    along = lambda p: (p - c) @ axis  # noqa: E731
    radial = lambda p: np.linalg.norm((p - c) - along(p)[:, None] * axis, axis=1)  # noqa: E731
    assert np.allclose(along(y), along(x), atol=1e-14) and np.allclose(radial(y), radial(x), atol=1e-14)


@pytest.mark.parametrize(
    "make",
    [
        lambda F: Taper(-0.4, 0.6),
        lambda F: Taper(-0.4, 0.6, factor=2.5, frame=F),
        lambda F: Taper(-0.2, 0.3, factor=0.4, clamp=True, frame=F),
        lambda F: Twist(2.7),
        lambda F: Twist(-5.0, frame=F),
    ],
)
def test_analytic_jacobians_match_central_differences(make) -> None:
    rng = np.random.default_rng(2)
    F = random_frame(rng)
    d = make(F)
    x = rng.uniform(-1, 1, (200, 3))
    if getattr(d, "clamp", False):  # keep finite differences off the two kinks of a clamped taper
        z = (x - F[:3, 3]) @ F[:3, 2]
        x = x[(np.abs(z - d.z_min) > 1e-4) & (np.abs(z - d.z_max) > 1e-4)]
    assert np.max(np.abs(d.jacobian(x) - central_differences(d.apply, x))) < 1e-8


@pytest.mark.parametrize(
    "make",
    [
        lambda: Taper(1.0, 1.0),
        lambda: Taper(1.0, 0.0),
        lambda: Taper(0.0, np.nan),
        lambda: Taper(0, 1, "x"),
        lambda: Twist(np.inf),
        lambda: Twist(1.0, frame=np.eye(3)),
        lambda: twist([[0, 0, np.nan]], 1.0),
        lambda: taper(np.zeros((2, 2)), 0, 1),
    ],
)
def test_bad_input_raises_deform_error(make) -> None:
    with pytest.raises(DeformError):
        make()
