"""The arm's nominal bodies and masses: one body per DH frame, link polylines, masses, load bounds, axis inertias.

Pure numpy. Body i sits at ``M_{i-1} · Rz(θoffset_i)`` in its parent (``M`` from
:func:`armctl.kinematics.chain.chain_constants`) and turns about its own z axis, so the twin's ``qpos`` is ``q``. Links
are weighed (and the twin draws them, :mod:`armctl.twin.geometry`) as tubes along each DH row's polyline — standard:
``Tz(d)`` then ``Tx(a)``; modified: ``Tx(a)`` then the twisted ``Tz(d)`` — with a servo at every joint (its e-Manual
mass, :attr:`armctl.model.servos.ServoModel.mass`). Lengths m, masses kg, angles rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.kinematics.chain import dh_transform
from armctl.model.servos import DEFAULT_SERVO

if TYPE_CHECKING:
    from armctl.model.arm import Arm, Joint

__all__ = [
    "Body",
    "bodies",
    "body_poses",
    "servo_mass",
    "gripper_mass",
    "load_bounds",
    "axis_inertia",
    "LINK_DENSITY",
    "FINGER_MASS",
    "GRAVITY",
]

LINK_DENSITY = 0.35  # kg per m of link tube (aluminium-profile class; the OM-X links come out at ~0.13 kg)
FINGER_MASS = 0.01  # kg each
GRAVITY = 9.81  # m/s²


@dataclass(frozen=True)
class Body:
    """One moving body of the twin, in its parent body's frame (m, 4x4): where it sits and what it draws.

    ``offset`` = M_{i-1}·Rz(θoffset_i); ``path`` (k, 3) the link's polyline from the joint origin to the next
    joint (or tool point) in body coordinates; ``frame`` the DH frame i in body coordinates.
    """

    joint: str
    offset: NDArray[np.float64]
    path: NDArray[np.float64]
    frame: NDArray[np.float64]


def bodies(arm: Arm) -> tuple[NDArray[np.float64], tuple[Body, ...]]:
    """The world polyline (k, 3) from the base frame to body 1, and the n :class:`Body` of the chain."""
    M, n = arm.chain_constants, arm.n
    modified = arm.convention.value == "modified"
    rows = [dh_transform(j.a, j.alpha, j.d, 0.0, arm.convention) for j in arm.joints]
    out = []
    for i, joint in enumerate(arm.joints):
        offset = M[i] @ _rz(joint.theta_offset)
        if modified:
            frame = np.eye(4)
            path = [np.zeros(3)] if i + 1 == n else _modified_path(arm.joints[i + 1])
        else:
            frame = rows[i]
            path = [np.zeros(3), np.array([0.0, 0.0, joint.d]), rows[i][:3, 3]]
        if i + 1 == n:
            path.append(M[n][:3, 3])
        out.append(Body(joint.name, offset, _dedupe(path), frame))
    base_path = [arm.base[:3, 3]]
    if modified:
        base_path += [(arm.base @ np.append(p, 1.0))[:3] for p in _modified_path(arm.joints[0])[1:]]
    return _dedupe(base_path), tuple(out)


def _modified_path(next_joint: Joint) -> list[NDArray[np.float64]]:
    """Rx(α)·Tx(a)·Tz(d) of the next row drawn as origin → (a, 0, 0) → end."""
    end = dh_transform(next_joint.a, next_joint.alpha, next_joint.d, 0.0, "modified")[:3, 3]
    return [np.zeros(3), np.array([next_joint.a, 0.0, 0.0]), end]


def _dedupe(points: list[NDArray[np.float64]]) -> NDArray[np.float64]:
    kept = [np.asarray(points[0], dtype=float)]
    for p in points[1:]:
        if np.linalg.norm(p - kept[-1]) > 1e-9:
            kept.append(np.asarray(p, dtype=float))
    return np.array(kept)


def _rz(angle: float) -> NDArray[np.float64]:
    c, s = math.cos(angle), math.sin(angle)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def body_poses(arm: Arm, q: ArrayLike) -> list[NDArray[np.float64]]:
    """Pose (4x4, m) of each of the n bodies at joints ``q`` (n,) rad (m for a prismatic joint, whose body slides
    along its z axis), in the frame :func:`bodies` starts from."""
    _, chain = bodies(arm)
    poses, T = [], np.eye(4)
    for body, joint, qi in zip(chain, arm.joints, np.asarray(q, dtype=float)):
        if joint.prismatic:
            motion = np.eye(4)
            motion[2, 3] = qi
        else:
            motion = _rz(qi)
        T = T @ body.offset @ motion
        poses.append(T)
    return poses


def servo_mass(arm: Arm, i: int) -> float:
    """Mass (kg) of the servo(s) at joint i (:data:`~armctl.model.servos.DEFAULT_SERVO` where the config has none)."""
    servo = arm.joints[i].servo
    return DEFAULT_SERVO.mass if servo is None else len(servo.ids) * servo.model.mass


def gripper_mass(arm: Arm) -> float:
    """Mass (kg) of the gripper, lumped at the tool point: its servo and two fingers (0 without a gripper)."""
    g = arm.gripper
    if g is None:
        return 0.0
    return (DEFAULT_SERVO if g.servo is None else g.servo.model).mass + 2 * FINGER_MASS


def _masses(arm: Arm) -> list[list[tuple[float, NDArray[np.float64]]]]:
    """Per body: (mass kg, point m in body coordinates) of each geom, lumped at its far end (conservative)."""
    _, chain = bodies(arm)
    out = []
    for i, body in enumerate(chain):
        items = [(servo_mass(arm, i), np.zeros(3))]
        for a, b in zip(body.path[:-1], body.path[1:]):
            far = b if np.linalg.norm(b) >= np.linalg.norm(a) else a
            items.append((LINK_DENSITY * float(np.linalg.norm(b - a)), far))
        out.append(items)
    if arm.gripper is not None:
        out[-1].append((gripper_mass(arm), arm.chain_constants[arm.n][:3, 3]))
    return out


def load_bounds(arm: Arm) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Upper bounds over all configurations on each joint's gravity torque (n,) N·m and on the inertia of
    everything it carries about its axis (n,) kg·m², from the twin's masses and the triangle inequality.

    A joint whose axis and every proximal axis are vertical at q = 0 stays vertical: zero gravity torque.
    """
    _, chain = bodies(arm)
    masses = _masses(arm)
    spans = [float(np.linalg.norm(chain[i + 1].offset[:3, 3])) if i + 1 < arm.n else 0.0 for i in range(arm.n)]
    tau, inertia = np.zeros(arm.n), np.zeros(arm.n)
    T, vertical = np.eye(4), True
    for i in range(arm.n):
        T = T @ chain[i].offset
        vertical = vertical and abs(abs(T[2, 2]) - 1.0) < 1e-12
        for j in range(i, arm.n):
            lever = sum(spans[i:j])
            for m, p in masses[j]:
                d = lever + float(np.linalg.norm(p))
                tau[i] += 0.0 if vertical else GRAVITY * m * d
                inertia[i] += m * d * d
    return tau, inertia


def axis_inertia(arm: Arm, q: ArrayLike) -> NDArray[np.float64]:
    """Inertia (n,) kg·m² about each joint's axis of everything it carries, distal joints locked, at joints
    ``q`` (rad): the diagonal of the joint-space mass matrix without armature. Links count as thin rods, servo
    housings and the gripper as point masses."""
    _, chain = bodies(arm)
    poses = body_poses(arm, q)
    items: list[tuple[float, NDArray[np.float64], NDArray[np.float64]]] = []  # per body j: mass, ends (world)
    owners: list[int] = []
    for j, (body, Tj) in enumerate(zip(chain, poses)):
        world = (Tj[:3, :3] @ body.path.T).T + Tj[:3, 3]
        items.append((servo_mass(arm, j), world[0], world[0]))
        owners.append(j)
        for a, b in zip(world[:-1], world[1:]):
            items.append((LINK_DENSITY * float(np.linalg.norm(b - a)), a, b))
            owners.append(j)
    if arm.gripper is not None:
        tip = (poses[-1] @ arm.chain_constants[arm.n])[:3, 3]
        items.append((gripper_mass(arm), tip, tip))
        owners.append(arm.n - 1)
    out = np.zeros(arm.n)
    for i, Ti in enumerate(poses):
        z, o = Ti[:3, 2], Ti[:3, 3]
        for (m, a, b), j in zip(items, owners):
            if j < i:
                continue
            pa, pb = a - o - np.dot(a - o, z) * z, b - o - np.dot(b - o, z) * z
            out[i] += m * (pa @ pa + pa @ (pb - pa) + (pb - pa) @ (pb - pa) / 3.0)
    return out
