"""Orientation along a warped path: the polar rotation of the Jacobian turns the tool with the material."""

from __future__ import annotations

import numpy as np
import pytest

from armctl.deform import (
    AffineDeformation,
    FunctionDeformation,
    Lattice,
    MovingLattice,
    Twist,
    compose,
    deform_poses,
    polar_rotation,
)
from armctl.errors import DeformError
from armctl.transforms import matrix_from_rotvec, rotation_angle


def random_poses(rng: np.random.Generator, count: int, lo, hi) -> np.ndarray:
    T = np.tile(np.eye(4), (count, 1, 1))
    T[:, :3, :3] = matrix_from_rotvec(rng.normal(size=(count, 3)))
    T[:, :3, 3] = rng.uniform(lo, hi, (count, 3))
    return T


def test_rigid_ffd_premultiplies_every_rotation_by_its_rotation() -> None:
    rng = np.random.default_rng(0)
    R, b = matrix_from_rotvec([0.3, -0.5, 0.8]), np.array([0.1, -0.2, 0.05])
    lat = Lattice((0.1, -0.2, 0.0), (0.4, 0.05, 0), (-0.1, 0.5, 0.02), (0.03, 0.0, 0.3), (3, 2, 2)).affine(R, b)
    stu = rng.uniform(0, 1, (100, 3))
    T = random_poses(rng, 100, 0, 1)
    T[:, :3, 3] = lat.origin + stu[:, :1] * lat.S + stu[:, 1:2] * lat.T + stu[:, 2:] * lat.U
    out = deform_poses(T, lat, "rotate")
    assert np.max(np.abs(out[:, :3, :3] - R @ T[:, :3, :3])) < 1e-12
    assert np.max(np.abs(out[:, :3, 3] - (T[:, :3, 3] @ R.T + b))) < 1e-12
    kept = deform_poses(T, lat, "keep")
    assert np.array_equal(kept[:, :3, :3], T[:, :3, :3]) and np.array_equal(kept[:, :3, 3], out[:, :3, 3])
    assert np.array_equal(out[:, 3], T[:, 3])


def test_rotations_stay_proper_under_a_general_deformation() -> None:
    rng = np.random.default_rng(1)
    lat = Lattice.box((0, 0, 0), (1, 1, 1), (3, 3, 3))
    lat = lat.with_control_points(lat.control_points + rng.normal(scale=0.15, size=lat.control_points.shape))
    d = compose(lat, Twist(2.0), AffineDeformation(np.diag([1.0, -1.0, 1.0])))  # ends with a mirror: det J < 0
    out = deform_poses(random_poses(rng, 300, 0, 1), d)
    Rs = out[:, :3, :3]
    assert np.max(np.abs(Rs @ Rs.transpose(0, 2, 1) - np.eye(3))) < 1e-12
    assert np.max(np.abs(np.linalg.det(Rs) - 1)) < 1e-12


def test_polar_rotation_recovers_r_from_r_times_spd() -> None:
    rng = np.random.default_rng(2)
    R = matrix_from_rotvec(rng.normal(size=(50, 3)))
    A = rng.normal(size=(50, 3, 3))
    Sym = A @ A.transpose(0, 2, 1) + 0.5 * np.eye(3)  # symmetric positive definite
    assert np.max(np.abs(polar_rotation(R @ Sym) - R)) < 1e-10
    assert np.max(rotation_angle(polar_rotation(R).transpose(0, 2, 1) @ R)) < 1e-12


def test_twist_turns_a_tool_on_its_axis_by_k_z() -> None:
    T = np.tile(np.eye(4), (5, 1, 1))
    T[:, 2, 3] = np.linspace(0, 0.4, 5)
    out = deform_poses(T, Twist(1.5))
    angles = np.arctan2(out[:, 1, 0], out[:, 0, 0])
    assert np.allclose(angles, 1.5 * T[:, 2, 3], atol=1e-12)


def test_timed_poses_and_single_pose() -> None:
    bent = Lattice.box((0, -0.1, -0.1), (0.2, 0.1, 0.1), (2, 2, 2)).moved((1, 1, 1), (0, 0, 0.05))
    moving = MovingLattice.translating(bent, lambda t: (0.1 * t, 0.0, 0.0))
    T = np.tile(np.eye(4), (3, 1, 1))
    T[:, 0, 3] = 0.1
    out = deform_poses(T, moving, times=[0.0, 5.0, 10.0])
    assert out[0, 2, 3] == pytest.approx(0.05 / 8) and np.array_equal(out[1:], T[1:])  # only met at t = 0
    one = deform_poses(T[0], moving.at(0.0))
    assert one.shape == (4, 4) and np.allclose(one, out[0], atol=1e-15)
    fd = deform_poses(T[0], FunctionDeformation(moving.at(0.0).apply))  # finite-difference fallback
    assert np.allclose(fd, one, atol=1e-8)


@pytest.mark.parametrize(
    "call",
    [
        lambda: deform_poses(np.tile(np.eye(4), (2, 1, 1)), Twist(1.0), orientation="spin"),
        lambda: deform_poses(np.zeros((2, 3, 4)), Twist(1.0)),
        lambda: deform_poses(np.zeros((2, 4, 4)), Twist(1.0)),  # last row not [0, 0, 0, 1]
        lambda: deform_poses(np.tile(np.eye(4), (2, 1, 1)), "twist"),
        lambda: deform_poses(np.tile(np.eye(4), (2, 1, 1)), Twist(1.0), times=[0.0, 1.0]),  # not time-varying
        lambda: polar_rotation(np.zeros((2, 2))),
    ],
)
def test_bad_input_raises_deform_error(call) -> None:
    with pytest.raises(DeformError):
        call()
