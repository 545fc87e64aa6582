"""The twin's geometry and mass model: one body per DH frame, link polylines, masses, load bounds, floor.

Pure numpy. Body i of the twin sits at ``M_{i-1} · Rz(θoffset_i)`` in its parent (``M`` from
:func:`armctl.kinematics.chain.chain_constants`) and turns about its own z axis, so MuJoCo's ``qpos`` is ``q``. Links are
drawn (and weighed) as capsules along each DH row's polyline — standard: ``Tz(d)`` then ``Tx(a)``; modified:
``Tx(a)`` then the twisted ``Tz(d)`` — with a servo housing at every joint. Lengths m, masses kg, angles rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.dynamics.drives import (
    GRAVITY,
    SERVO_MASSES,
    Drive,
    derive_drives,
    derive_gripper_drive,
    link_radius,
    servo_mass,
)
from armctl.kinematics.chain import dh_transform

if TYPE_CHECKING:
    from armctl.model.arm import Arm, Joint

__all__ = [
    "Body",
    "bodies",
    "drives",
    "gripper_drive",
    "load_bounds",
    "axis_inertia",
    "floor_height",
    "finger_opening",
    "LINK_DENSITY",
    "FINGER_MASS",
    "FINGER_CLOSED",
    "FINGER_OPEN",
    "HOUSING_RADIUS",
    "HOUSING_HALF_LENGTH",
]

LINK_DENSITY = 0.35  # kg per m of link tube (aluminium-profile class; the OM-X links come out at ~0.13 kg)
FINGER_MASS = 0.01  # kg each
FINGER_CLOSED, FINGER_OPEN = 0.004, 0.03  # m, finger distance from the tool point's xz plane (schematic)
HOUSING_RADIUS, HOUSING_HALF_LENGTH = 1.4, 1.2  # servo housing cylinder, in link radii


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


def drives(arm: Arm) -> tuple[Drive, ...]:
    """How each joint is driven (see :mod:`armctl.dynamics.drives`), from this geometry's load bounds."""
    tau, inertia = load_bounds(arm)
    return derive_drives(arm, list(tau), list(inertia), list(axis_inertia(arm, arm.home)))


def gripper_drive(arm: Arm) -> Drive:
    """The gripper servo's drive (arms with a gripper)."""
    return derive_gripper_drive(arm)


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
        m = SERVO_MASSES.get(_gripper_servo(arm), 0.082)
        out[-1].append((m + 2 * FINGER_MASS, arm.chain_constants[arm.n][:3, 3]))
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
    poses, T = [], np.eye(4)
    for body, qi in zip(chain, np.asarray(q, dtype=float)):
        T = T @ body.offset @ _rz(qi)
        poses.append(T)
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
        items.append((SERVO_MASSES.get(_gripper_servo(arm), 0.082) + 2 * FINGER_MASS, tip, tip))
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


def _gripper_servo(arm: Arm) -> str:
    servo = arm.gripper.servo if arm.gripper is not None else None
    return servo.model.name if servo is not None else "XM430-W350"


def floor_height(arm: Arm) -> float:
    """Floor z (m): 0, or lower when the arm at ``home`` reaches below z = 0 (the planar arms lie in z = 0); a
    pedestal then carries the base. Counts the link capsules and the servo housings on the hinge axes."""
    _, chain = bodies(arm)
    r = link_radius(arm)
    lowest = math.inf
    T = np.eye(4)
    for body, q in zip(chain, arm.home):
        T = T @ body.offset @ _rz(q)
        z = (T[:3, :3] @ body.path.T).T[:, 2] + T[2, 3]
        axis_z = abs(T[2, 2])
        housing = T[2, 3] - HOUSING_HALF_LENGTH * r * axis_z - HOUSING_RADIUS * r * math.sqrt(max(0.0, 1 - axis_z**2))
        lowest = min(lowest, float(z.min()) - r, housing)
    return 0.0 if lowest >= -1e-9 else _round_down(lowest)


def _round_down(z: float) -> float:
    return math.floor(z * 20.0 - 1.0) / 20.0  # 5 cm steps, at least one step of clearance


def finger_opening(arm: Arm, servo_angle: float) -> float:
    """Finger distance (m) from the tool's xz plane at a gripper servo angle (rad): linear closed → open."""
    g = arm.gripper
    if g is None:
        raise ValueError(f"{arm.name} has no gripper")
    s = (servo_angle - g.closed) / (g.open - g.closed)
    return FINGER_CLOSED + s * (FINGER_OPEN - FINGER_CLOSED)
