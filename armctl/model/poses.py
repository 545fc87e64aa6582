"""Named joint poses of an arm: the ``[poses]`` table of an arm description.

In the file each pose is a list of joint angles in degrees, one per joint in chain order::

    [poses]
    sleep = [0.0, -103.1, 88.8, 0.0, 45.8, 0.0]   # deg
    ready = [0.0, -30.0, 30.0, 0.0, 0.0, 0.0]

A prismatic joint's entry is in mm (its own unit, as its limits). Any name that is a plain word (letters, digits, ``_`` and ``-``, starting with a letter) is allowed; every pose
must lie within the joint limits (a :class:`~armctl.errors.ConfigError` names the joint: ``poses.sleep[2]``).
``home`` is not written here: it is the joints' own ``home`` (``joints[i].home``), and :func:`named_pose`
answers it for every arm. In the API poses are (n,) float64 arrays in rad.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from armctl.errors import UsageError

if TYPE_CHECKING:
    from armctl.model.arm import Arm, Joint
    from armctl.model.toml_table import TomlTable

__all__ = ["HOME", "POSE_NAME", "parse_poses", "pose_names", "named_pose"]

HOME = "home"
# a pose name: a word a person types on a command line (never a flag, never a number)
POSE_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_-]*\Z")


def parse_poses(table: TomlTable | None, joints: Sequence[Joint]) -> dict[str, NDArray[np.float64]]:
    """The ``[poses]`` table (None: absent) checked against ``joints``: name → (n,) rad (m for a prismatic joint),
    read-only arrays.

    Raises :class:`ConfigError` naming the key (``poses.sleep`` for a bad name or length, ``poses.sleep[2]`` for a
    joint outside its limits)."""
    if table is None:
        return {}
    poses: dict[str, NDArray[np.float64]] = {}
    for name in table.data:
        if name == HOME:
            raise table.error(name, "the home pose is the joints' own home (set joints[i].home instead)")
        if not POSE_NAME.match(name):
            raise table.error(name, "a pose name is a word: letters, digits, '_' or '-', starting with a letter")
        values = table.get(name)
        if not isinstance(values, list) or len(values) != len(joints):
            got = f"{len(values)} values" if isinstance(values, list) else f"a {type(values).__name__}"
            raise table.error(
                name, f"must list {len(joints)} joint angles in degrees (mm if prismatic), one per joint, got {got}"
            )
        q_file = np.array([table.finite(v, f"{name}[{i}]") for i, v in enumerate(values)])
        for i, (angle, joint) in enumerate(zip(q_file, joints, strict=True)):
            lower, upper = _in_file_unit(joint.lower, joint), _in_file_unit(joint.upper, joint)
            # the file's numbers are compared in its units: a limit written as the same number is inside
            if not lower - 1e-9 <= angle <= upper + 1e-9:
                raise table.error(
                    f"{name}[{i}]",
                    f"{joint.name} at {angle:g} {joint.unit} is outside its limits [{lower:g}, {upper:g}] {joint.unit}",
                )
        si = np.where([j.prismatic for j in joints], q_file / 1000.0, np.radians(q_file))
        q = np.clip(si, [j.lower for j in joints], [j.upper for j in joints])
        q.setflags(write=False)
        poses[name] = q
    table.finish()
    return poses


def _in_file_unit(value: float, joint: Joint) -> float:
    """A joint value in SI (rad or m) in the file's unit for that joint (deg or mm)."""
    return value * 1000.0 if joint.prismatic else math.degrees(value)


def pose_names(arm: Arm) -> tuple[str, ...]:
    """Every pose the arm knows by name: ``home`` first, then the ``[poses]`` table in file order."""
    return (HOME, *arm.poses)


def named_pose(arm: Arm, name: str) -> NDArray[np.float64]:
    """The joints (n,) rad of the pose called ``name``; :class:`UsageError` listing the known names otherwise."""
    if name == HOME:
        return arm.home.copy()
    poses: Mapping[str, NDArray[np.float64]] = arm.poses
    if name not in poses:
        where = f" ([poses] in {arm.path})" if arm.path is not None else ""
        raise UsageError(f"{arm.name} has no pose {name!r}{where}; its poses: {', '.join(pose_names(arm))}")
    return poses[name].copy()
