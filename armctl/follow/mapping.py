"""Leader joints → follower joints, by name, in radians (never ticks: each arm's calibration has already turned
its servos' ticks into joint angles), and the gripper by normalised open/close ranges.

Each follower joint takes one leader joint's angle, ``q_f = sign · scale · q_l + offset``; a joint without a
rule takes the leader joint of the same name (sign 1, scale 1, offset 0). A follower joint that maps to no leader
joint is refused when the map is built, naming the key that would map it. The gripper: the leader's opening
``s = (g_l − closed_l) / (open_l − closed_l)``, clipped to [0, 1], sets ``g_f = closed_f + s · (open_f − closed_f)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from armctl.errors import ConfigError
from armctl.files import quoted
from armctl.model.arm import Arm
from armctl.model.toml_table import TomlTable, read_toml
from armctl.rig.rig_file import pair_mapping
from armctl.rig.tree import JointRule

__all__ = ["JointMap", "build_map", "load_follow_table"]


@dataclass(frozen=True, eq=False)
class JointMap:
    """The map from one leader's joints (n_l,) rad to one follower's (n_f,) rad: ``index[i]`` is the leader joint
    follower joint ``i`` takes, ``gain[i]`` its ``sign · scale``, ``offset[i]`` rad. ``leader_gripper`` and
    ``follower_gripper`` are ``(closed, open)`` rad, or None when either arm has no gripper."""

    leader: Arm
    follower: Arm
    index: NDArray[np.intp]
    gain: NDArray[np.float64]
    offset: NDArray[np.float64]
    leader_gripper: tuple[float, float] | None
    follower_gripper: tuple[float, float] | None

    def joints(self, q_leader: NDArray[np.float64]) -> NDArray[np.float64]:
        """The follower's joints (n_f,) rad for the leader's ``q_leader`` (n_l,) rad (not clamped)."""
        return self.gain * q_leader[self.index] + self.offset

    def gripper(self, g_leader: float | None) -> float | None:
        """The follower's gripper angle (rad) for the leader's ``g_leader`` (rad); None when either is unknown."""
        if g_leader is None or self.leader_gripper is None or self.follower_gripper is None:
            return None
        lc, lo = self.leader_gripper
        fc, fo = self.follower_gripper
        s = min(max((g_leader - lc) / (lo - lc), 0.0), 1.0)
        return fc + s * (fo - fc)


def build_map(
    leader: Arm,
    follower: Arm,
    rules: tuple[JointRule, ...] = (),
    leader_gripper: tuple[float, float] | None = None,
    follower_gripper: tuple[float, float] | None = None,
    *,
    where: str | Path = "<pair>",
    key: str = "map",
) -> JointMap:
    """The :class:`JointMap` from ``leader`` to ``follower`` with ``rules`` (others by name) and the gripper
    ranges (default each arm's ``[gripper]`` closed/open). A follower joint that maps to nothing is a
    :class:`ConfigError` naming ``where`` and the key ``KEY.JOINT.leader`` that would map it."""
    by_rule = {r.follower: r for r in rules}
    index, gain, offset = [], [], []
    for name in follower.joint_names:
        rule = by_rule.get(name) or JointRule(name, name)
        if rule.leader not in leader.joint_names:
            raise ConfigError(
                Path(where),
                f"{key}.{name}.leader",
                f"the follower {follower.name}'s joint {quoted(name)} has no leader joint of that name in "
                f"{leader.name} (its joints: {', '.join(leader.joint_names)}); name the one it follows",
            )
        index.append(leader.joint_names.index(rule.leader))
        gain.append(rule.sign * rule.scale)
        offset.append(rule.offset)
    lg = fg = None
    if leader.gripper is not None and follower.gripper is not None:
        lg = leader_gripper or (leader.gripper.closed, leader.gripper.open)
        fg = follower_gripper or (follower.gripper.closed, follower.gripper.open)
    return JointMap(leader, follower, np.array(index, dtype=np.intp), np.array(gain), np.array(offset), lg, fg)


def load_follow_table(path: str | Path, leader: Arm, follower: Arm) -> JointMap:
    """The map in the ``[follow]`` table of the TOML file at ``path`` (keys ``map`` and ``gripper``, as in a rig's
    ``[[pair]]``); every error names the file and key."""
    path = Path(path)
    top = TomlTable(read_toml(path), path, "")
    table = top.table("follow")
    top.finish()
    if table is None:
        raise ConfigError(path, "follow", "missing required table [follow]")
    rules, lg, fg = pair_mapping(table, leader, follower)
    table.finish()
    return build_map(leader, follower, rules, lg, fg, where=path, key="follow.map")
