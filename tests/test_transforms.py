"""Rotation helpers: roll-pitch-yaw (URDF convention) and rotation vectors, including near π."""

from __future__ import annotations

import math

import numpy as np
import pytest

from armctl.transforms import matrix_from_rotvec, pose, rotvec_from_matrix, rpy_from_matrix, rpy_to_matrix


def test_rpy_is_fixed_axis_xyz() -> None:
    r, p, y = 0.3, -0.4, 1.2
    Rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    Ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    Rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    assert rpy_to_matrix([r, p, y]) == pytest.approx(Rz @ Ry @ Rx, abs=1e-15)
    assert rpy_from_matrix(Rz @ Ry @ Rx) == pytest.approx([r, p, y], abs=1e-14)
    T = pose([1, 2, 3], [r, p, y])
    assert T[:3, 3] == pytest.approx([1, 2, 3]) and T[3] == pytest.approx([0, 0, 0, 1])


def test_rpy_round_trip_and_gimbal_lock() -> None:
    rng = np.random.default_rng(0)
    rpy = rng.uniform([-math.pi, -math.pi / 2 + 1e-3, -math.pi], [math.pi, math.pi / 2 - 1e-3, math.pi], (500, 3))
    assert rpy_from_matrix(rpy_to_matrix(rpy)) == pytest.approx(rpy, abs=1e-9)
    R = rpy_to_matrix([0.7, math.pi / 2, 0.2])
    assert rpy_to_matrix(rpy_from_matrix(R)) == pytest.approx(R, abs=1e-9)


def test_rotvec_round_trip_over_the_whole_range() -> None:
    rng = np.random.default_rng(1)
    axes = rng.normal(size=(2000, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate(
        [rng.uniform(0, math.pi, 1500), np.pi - rng.uniform(0, 1e-3, 400), rng.uniform(0, 1e-7, 100)]
    )
    w = axes * angles[:, None]
    R = matrix_from_rotvec(w)
    w2 = rotvec_from_matrix(R)
    assert matrix_from_rotvec(w2) == pytest.approx(R, abs=1e-9)
    assert np.linalg.norm(w2, axis=1) == pytest.approx(angles, abs=1e-8)
    assert rotvec_from_matrix(np.diag([1.0, -1.0, -1.0])) == pytest.approx([math.pi, 0, 0])
