"""How the twin draws the arm (and only that): link capsule radius, servo housings, the gripper's fingers, the floor.

Pure numpy. The bodies and masses these shapes stand for are :mod:`armctl.dynamics.bodies`; lengths m, angles rad.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from armctl.dynamics.bodies import bodies, body_poses

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = [
    "link_radius",
    "floor_height",
    "finger_opening",
    "FINGER_CLOSED",
    "FINGER_OPEN",
    "HOUSING_RADIUS",
    "HOUSING_HALF_LENGTH",
]

FINGER_CLOSED, FINGER_OPEN = 0.004, 0.03  # m, finger distance from the tool point's xz plane (schematic)
HOUSING_RADIUS, HOUSING_HALF_LENGTH = 1.4, 1.2  # servo housing cylinder, in link radii


def link_radius(arm: Arm) -> float:
    """Capsule radius (m) of the twin's links: a tenth of the median link segment, within [1, 4] cm."""
    lengths = [abs(v) for j in arm.joints for v in (j.a, j.d) if abs(v) > 1e-9]
    median = sorted(lengths)[len(lengths) // 2] if lengths else 0.1
    return min(max(0.1 * median, 0.01), 0.04)


def floor_height(arm: Arm) -> float:
    """Floor z (m): 0, or lower when the arm at ``home`` reaches below z = 0 (the planar arms lie in z = 0); a
    pedestal then carries the base. Counts the link capsules and the servo housings on the hinge axes. An arm
    description with a table (``[workspace] table_z``) stands on it: the floor is the table."""
    if arm.workspace.table_z is not None:
        return arm.workspace.table_z
    _, chain = bodies(arm)
    r = link_radius(arm)
    lowest = math.inf
    for body, T in zip(chain, body_poses(arm, arm.home)):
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
