"""Forward kinematics and the Jacobian against published DH examples, hand derivations and finite differences."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

import armctl
from armctl import parse_arm
from armctl.kinematics.chain import dh_transform
from tests.helpers import load


def Rz(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def Rx(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def Tx(a: float) -> np.ndarray:
    T = np.eye(4)
    T[0, 3] = a
    return T


def Tz(d: float) -> np.ndarray:
    T = np.eye(4)
    T[2, 3] = d
    return T


def test_dh_transform_is_the_product_of_elementary_transforms() -> None:
    rng = np.random.default_rng(0)
    for a, alpha, d, theta in rng.uniform(-2, 2, size=(50, 4)):
        assert dh_transform(a, alpha, d, theta, "standard") == pytest.approx(
            Rz(theta) @ Tz(d) @ Tx(a) @ Rx(alpha), abs=1e-14
        )
        assert dh_transform(a, alpha, d, theta, "modified") == pytest.approx(
            Rx(alpha) @ Tx(a) @ Rz(theta) @ Tz(d), abs=1e-14
        )


def _puma560() -> armctl.Arm:
    # Unimation PUMA 560, standard DH as in Corke's Robotics Toolbox model `p560` (after Paul & Zhang).
    rows = [
        (0.0, 90.0, 0.0),
        (0.4318, 0.0, 0.0),
        (0.0203, -90.0, 0.15005),
        (0.0, 90.0, 0.4318),
        (0.0, -90.0, 0.0),
        (0.0, 0.0, 0.0),
    ]
    joints = [
        {"name": f"j{i + 1}", "a": a, "alpha": al, "d": d, "lower": -180.0, "upper": 180.0, "max_velocity": 90.0}
        for i, (a, al, d) in enumerate(rows)
    ]
    return parse_arm({"name": "puma560", "dh": "standard", "joints": joints})


def test_puma560_matches_the_published_poses() -> None:
    """Robotics Toolbox documentation: p560.fkine(qz) and p560.fkine(qn), qn = [0, 45°, 180°, 0, 45°, 0]."""
    puma = _puma560()
    T = puma.fk(np.zeros(6))
    assert T[:3, 3] == pytest.approx([0.4521, -0.15005, 0.4318], abs=1e-4)
    assert T[:3, :3] == pytest.approx(np.eye(3), abs=1e-12)
    T = puma.fk([0, math.pi / 4, math.pi, 0, math.pi / 4, 0])
    assert T[:3, 3] == pytest.approx([0.5963, -0.15005, -0.01435], abs=1e-4)
    assert T[:3, :3] == pytest.approx(np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0.0]]), abs=1e-12)


def test_planar_two_link_matches_the_hand_derivation() -> None:
    arm = load("planar_2link")
    rng = np.random.default_rng(1)
    for q1, q2 in arm.random_q(rng, 100):
        T = arm.fk([q1, q2])
        assert T[:3, 3] == pytest.approx(
            [math.cos(q1) + math.cos(q1 + q2), math.sin(q1) + math.sin(q1 + q2), 0], abs=1e-12
        )
        assert T[:3, :3] == pytest.approx(Rz(q1 + q2)[:3, :3], abs=1e-12)


def test_textbook_planar_chain_matches_the_hand_derivation() -> None:
    arm = load("textbook_planar_abc")
    LA, LB, LC = 1.0, 0.8, 0.5
    rng = np.random.default_rng(2)
    for a, b, c in arm.random_q(rng, 100):
        x = LA * math.cos(a) + LB * math.cos(a + b) + LC * math.cos(a + b + c)
        y = LA * math.sin(a) + LB * math.sin(a + b) + LC * math.sin(a + b + c)
        assert arm.fk([a, b, c])[:3, 3] == pytest.approx([x, y, 0], abs=1e-12)


def test_textbook_ball_and_socket_chain_follows_its_table() -> None:
    """The text's V_i = Tx(a_i)·Rx(α_i)·Tz(d_i+1)·Rz(θ_i+1), row by row, written out by hand."""
    arm = load("textbook_ball_socket")
    LA, LB, LC = 1.0, 0.8, 0.5
    rng = np.random.default_rng(3)
    for tA, tB1, tB2, tB3, tC in arm.random_q(rng, 100):
        V = (
            Rz(tA)
            @ Tx(LA)
            @ Rx(math.pi / 2)
            @ Rz(tB1)
            @ Rx(math.pi / 2)
            @ Rz(math.pi / 2 + tB2)
            @ Rz(tB3)
            @ Tx(LB)
            @ Rz(tC)
            @ Tx(LC)
        )
        assert arm.fk([tA, tB1, tB2, tB3, tC]) == pytest.approx(V, abs=1e-12)
    # a ball joint has no length: the joint centre B stays LA from A whatever B1..B3 do
    frames = arm.fk_all(arm.random_q(rng, 20))
    assert np.linalg.norm(frames[:, 2:5, :3, 3], axis=-1) == pytest.approx(np.full((20, 3), LA), abs=1e-12)


def test_single_batched_and_frame_by_frame_fk_agree(arm: armctl.Arm) -> None:
    rng = np.random.default_rng(4)
    Q = arm.random_q(rng, 64)
    batched = arm.fk(Q)
    assert batched.shape == (64, 4, 4) and batched.dtype == np.float64
    frames = arm.fk_all(Q)
    assert frames.shape == (64, arm.n + 2, 4, 4)
    for q, T, F in zip(Q, batched, frames):
        assert arm.fk(q) == pytest.approx(T, abs=1e-13)
        assert F[-1] == pytest.approx(T, abs=1e-13)
        assert F[0] == pytest.approx(arm.base, abs=1e-15)
        assert arm.fk_all(q) == pytest.approx(F, abs=1e-13)
        R = T[:3, :3]
        assert pytest.approx(np.eye(3), abs=1e-12) == R @ R.T and np.linalg.det(R) == pytest.approx(1.0)


def _numeric_jacobian(arm: armctl.Arm, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    J = np.zeros((6, arm.n))
    R0 = arm.fk(q)[:3, :3]
    for i in range(arm.n):
        dq = np.zeros(arm.n)
        dq[i] = h
        Tp, Tm = arm.fk(q + dq), arm.fk(q - dq)
        J[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        W = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ R0.T  # dR/dq · Rᵀ = [ω]×
        J[3:, i] = [W[2, 1], W[0, 2], W[1, 0]]
    return J


def test_jacobian_matches_central_finite_differences(arm: armctl.Arm) -> None:
    rng = np.random.default_rng(5)
    Q = arm.random_q(rng, 25)
    J_batch = arm.jacobian(Q)
    for q, Jb in zip(Q, J_batch):
        J = arm.jacobian(q)
        assert J.shape == (6, arm.n)
        assert pytest.approx(Jb, abs=1e-13) == J
        assert pytest.approx(_numeric_jacobian(arm, q), abs=1e-8) == J


def test_jacobian_columns_are_joint_axes_cross_lever_arms() -> None:
    """z_i × (E − P_i) with the DH frames of fk_all: standard DH turns joint i about frame i-1's z axis."""
    arm = load("wx250s")
    q = arm.random_q(np.random.default_rng(6))
    F = arm.fk_all(q)
    E = F[-1][:3, 3]
    J = arm.jacobian(q)
    for i in range(arm.n):
        z, P = F[i][:3, 2], F[i][:3, 3]
        assert J[:3, i] == pytest.approx(np.cross(z, E - P), abs=1e-14)
        assert J[3:, i] == pytest.approx(z, abs=1e-14)


def test_bad_joint_vector_shape_is_refused() -> None:
    arm = load("wx250s")
    with pytest.raises(ValueError, match="shape"):
        arm.fk(np.zeros(5))


def test_import_armctl_needs_only_numpy() -> None:
    code = "import sys, armctl; heavy = [m for m in ('mujoco', 'serial', 'dynamixel_sdk') if m in sys.modules]; print(heavy)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
