"""Rig FK against a hand product of elementary transforms on each frame's path; Jacobians against central
finite differences; an identity-mounted arm equals the arm's own FK."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from armctl.model.arm import Arm, DHConvention
from armctl.rig.kinematics import fk_end_effectors, fk_frames, jacobians, traverse
from armctl.rig.rig_file import load_rig
from armctl.rig.tree import Rig
from tests.rig.sample_rigs import EXAMPLE_RIGS, write_nested


def rot_x(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def rot_y(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def rot_z(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def trans(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def mount(xyz: list[float], rpy_deg: list[float]) -> np.ndarray:
    """Fixed-axis roll, pitch, yaw: Rz(yaw) · Ry(pitch) · Rx(roll), after the translation."""
    r, p, y = (math.radians(v) for v in rpy_deg)
    return trans(*xyz) @ rot_z(y) @ rot_y(p) @ rot_x(r)


def link(arm: Arm, i: int, q: float) -> np.ndarray:
    j = arm.joints[i]
    theta = q + j.theta_offset
    if arm.convention is DHConvention.MODIFIED:
        return rot_x(j.alpha) @ trans(j.a, 0, 0) @ rot_z(theta) @ trans(0, 0, j.d)
    return rot_z(theta) @ trans(0, 0, j.d) @ trans(j.a, 0, 0) @ rot_x(j.alpha)


def arm_frame(arm: Arm, q: np.ndarray, k: int) -> np.ndarray:
    """Frame k of the arm in its own world (0 base, 1..n links, n + 1 tool), multiplied out by hand."""
    T = arm.base.copy()
    for i in range(min(k, arm.n)):
        T = T @ link(arm, i, q[i])
    return T @ arm.tool if k == arm.n + 1 else T


@pytest.fixture
def nested(tmp_path: Path) -> Rig:
    return load_rig(write_nested(tmp_path))


def test_every_frame_is_the_product_of_the_transforms_on_its_path(nested: Rig) -> None:
    rng = np.random.default_rng(7)
    big, small, viper = (nested.arm(n).arm for n in ("big", "small", "viper"))
    for _ in range(5):
        q = rng.uniform(nested.lower, nested.upper)
        qb, qs, qv = (nested.split(q)[n] for n in ("big", "small", "viper"))
        table = mount([0.1, 0.2, 0.7], [0, 0, 30])
        big0 = table @ mount([0.3, -0.1, 0.05], [10, -20, 45])
        on_b = big0 @ arm_frame(big, qb, 2)  # big's link frame B: joints A and B
        small0 = on_b @ mount([0, 0, 0.1], [0, 90, 0])
        cam = small0 @ arm_frame(small, qs, small.n + 1) @ mount([0, 0.05, 0.02], [90, 0, -15])
        viper0 = table @ mount([-0.4, 0.1, 0.0], [5, -10, 120])
        expected = {"world": np.eye(4), "table": table, "camera": cam, "mount": viper0}
        for name, arm, T0, qa in (("big", big, big0, qb), ("small", small, small0, qs), ("viper", viper, viper0, qv)):
            names = ["base", *arm.joint_names, "tool"]
            expected.update({f"{name}/{f}": T0 @ arm_frame(arm, qa, k) for k, f in enumerate(names)})
        frames = fk_frames(nested, q)
        assert set(frames) == set(expected)
        for name, T in expected.items():
            np.testing.assert_allclose(frames[name], T, atol=1e-12, err_msg=name)
        tools = fk_end_effectors(nested, q)
        np.testing.assert_allclose(tools["small"], frames["small/tool"], atol=0)


def test_joint_paths_follow_the_tree(nested: Rig) -> None:
    paths = traverse(nested, nested.home).paths
    names = nested.joint_names
    assert [names[j] for j in paths["small/tool"]] == ["big/A", "big/B", "small/shoulder", "small/elbow"]
    assert [names[j] for j in paths["camera"]] == [names[j] for j in paths["small/tool"]]
    assert paths["viper/base"] == () and len(paths["viper/tool"]) == 6
    assert [names[j] for j in paths["big/tool"]] == ["big/A", "big/B", "big/C"]


def _finite_difference_jacobian(rig: Rig, q: np.ndarray, arm: str, h: float = 1e-6) -> np.ndarray:
    J = np.zeros((6, rig.n))
    for j in range(rig.n):
        dq = np.zeros(rig.n)
        dq[j] = h
        Tp, Tm = fk_end_effectors(rig, q + dq)[arm], fk_end_effectors(rig, q - dq)[arm]
        J[:3, j] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        W = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ fk_end_effectors(rig, q)[arm][:3, :3].T  # skew(ω)
        J[3:, j] = (W[2, 1], W[0, 2], W[1, 0])
    return J


@pytest.mark.parametrize("which", ["nested", *[p.stem for p in EXAMPLE_RIGS]])
def test_jacobians_match_central_differences(which: str, nested: Rig) -> None:
    rig = nested if which == "nested" else load_rig(next(p for p in EXAMPLE_RIGS if p.stem == which))
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = rng.uniform(rig.lower, rig.upper)
        for arm, J in jacobians(rig, q).items():
            assert J.shape == (6, rig.n)
            np.testing.assert_allclose(J, _finite_difference_jacobian(rig, q, arm), atol=1e-7, err_msg=arm)
            off_path = np.ones(rig.n, dtype=bool)
            off_path[list(traverse(rig, q).paths[f"{arm}/tool"])] = False
            assert not np.any(J[:, off_path]), f"{arm}: non-zero columns for joints off its path"


@pytest.mark.parametrize("path", EXAMPLE_RIGS, ids=[p.stem for p in EXAMPLE_RIGS])
def test_each_arm_is_its_own_fk_moved_by_its_mount(path: Path) -> None:
    rig = load_rig(path)
    rng = np.random.default_rng(5)
    q = rng.uniform(rig.lower, rig.upper)
    frames = fk_frames(rig, q)
    parts = rig.split(q)
    for rig_arm in rig.arms:
        parent = frames[rig_arm.parent]
        expected = parent @ rig_arm.mount @ rig_arm.arm.fk(parts[rig_arm.name])
        np.testing.assert_allclose(frames[f"{rig_arm.name}/tool"], expected, atol=1e-12)
        R = rig_arm.mount[:3, :3] if rig_arm.parent == "world" else (parent @ rig_arm.mount)[:3, :3]
        J_own = jacobians(rig, q)[rig_arm.name][:, rig.slices[rig_arm.name]]
        J_arm = rig_arm.arm.jacobian(parts[rig_arm.name])
        np.testing.assert_allclose(J_own, np.vstack([R @ J_arm[:3], R @ J_arm[3:]]), atol=1e-12)


def test_q_of_the_wrong_shape_is_refused(nested: Rig) -> None:
    with pytest.raises(ValueError, match=f"shape \\({nested.n},\\)"):
        fk_frames(nested, np.zeros(nested.n + 1))
