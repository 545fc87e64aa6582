"""Attenuated warp of a waypoint sequence: the falloff's end values and monotonicity, exact moves."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armctl.deform import attenuated_warp, attenuated_warp_poses, attenuation
from armctl.errors import DeformError
from armctl.transforms import pose

ks = st.floats(-6, 6, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 40), ks)
def test_attenuation_is_one_at_zero_zero_at_n_plus_one_and_non_increasing(n: int, k: float) -> None:
    assert attenuation(0, n, k) == 1.0
    assert attenuation(n + 1, n, k) == 0.0
    assert attenuation(n + 7, n, k) == 0.0
    S = attenuation(np.linspace(0, n + 1, 500), n, k)
    assert np.all(np.diff(S) <= 0) and np.all((S >= 0) & (S <= 1))


def test_attenuation_values() -> None:
    assert attenuation(1, 3, 1.0) == pytest.approx(1 - (1 / 4) ** 2)
    assert attenuation(2, 3, 0.0) == pytest.approx(0.5)  # k = 0: linear
    assert attenuation(1, 3, -1.0) == pytest.approx((1 - 1 / 4) ** 2)
    assert attenuation(-1, 3, -1.0) == attenuation(1, 3, -1.0)


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 60), st.data(), ks)
def test_warp_moves_i_by_delta_and_nothing_beyond_n(count: int, data, k: float) -> None:
    i = data.draw(st.integers(0, count - 1))
    n = data.draw(st.integers(0, 70))
    rng = np.random.default_rng(count * 1000 + i)
    P = rng.uniform(-1, 1, (count, 3))
    delta = rng.normal(size=3)
    W = attenuated_warp(P, i, delta, n, k)
    d = np.abs(np.arange(count) - i)
    assert np.array_equal(W[i], P[i] + delta)
    assert np.array_equal(W[d > n], P[d > n])
    near = d <= n
    assert np.allclose(W[near] - P[near], attenuation(d[near], n, k)[:, None] * delta, rtol=0, atol=1e-15)


def test_warp_poses_moves_positions_only() -> None:
    T = np.stack([pose([0.1 * j, 0, 0.2], [0.1, 0.2 * j, 0.3]) for j in range(10)])
    W = attenuated_warp_poses(T, 4, [0, 0, 0.05], 2, 1.0)
    assert np.array_equal(W[:, :3, :3], T[:, :3, :3]) and W[4, 2, 3] == pytest.approx(0.25)
    assert np.array_equal(W[:, :3, 3], attenuated_warp(T[:, :3, 3], 4, [0, 0, 0.05], 2, 1.0))


@pytest.mark.parametrize(
    "args",
    [
        (5, (0, 0, 1), -1, 1.0),
        (5, (0, 0, 1), 2.0, 1.0),
        (5, (0, 0, 1), True, 1.0),  # bad n
        (10, (0, 0, 1), 2, 1.0),
        (-1, (0, 0, 1), 2, 1.0),
        (1.0, (0, 0, 1), 2, 1.0),  # bad i
        (5, (0, np.nan, 1), 2, 1.0),
        (5, (0, 1), 2, 1.0),
        (5, (0, 0, 1), 2, np.inf),  # bad delta, k
    ],
)
def test_bad_input_raises_deform_error(args) -> None:
    i, delta, n, k = args
    with pytest.raises(DeformError):
        attenuated_warp(np.zeros((10, 3)), i, delta, n, k)
