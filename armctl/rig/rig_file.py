"""The rig file (TOML): fixed frames, arms (each an arm description by path) and leader → follower pairs.

    name = "aloha"
    [[frame]]                     # a fixed frame: table, mount, camera
    name = "table"
    parent = "world"              # default "world"; else a frame, or ARM/base, ARM/JOINT, ARM/tool
    xyz = [0.0, 0.0, 0.75]        # m, pose in the parent (default 0)
    rpy = [0.0, 0.0, 0.0]         # deg, roll-pitch-yaw (default 0)
    box = [1.2, 0.8, 0.75]        # optional, m: a solid box under the frame (top face centred on its origin)
    [[arm]]
    name = "left"
    file = "../wx250s.toml"       # relative to the rig file
    parent = "table"
    xyz = [...]                   # the arm's mount pose in its parent
    rpy = [...]
    [[pair]]                      # optional: leader → follower
    leader = "left_leader"
    follower = "left"
    name = "left"                 # default the follower's name
    [pair.map.shoulder]           # optional, per follower joint (the others map by name, one to one)
    leader = "shoulder"           # the leader joint (default the same name)
    sign = -1                     # ±1 (default 1)
    scale = 1.0                   # > 0 (default 1)
    offset = 5.0                  # deg (default 0): q_follower = sign · scale · q_leader + offset
    [pair.gripper]                # optional: the ranges mapped onto each other, [closed, open] servo deg
    leader = [0.0, 60.0]          # default each arm's [gripper] closed/open
    follower = [-20.0, 70.0]

Every error is a :class:`~armctl.errors.ConfigError` naming the rig file and the key (``arm[1].parent``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from armctl.errors import ConfigError
from armctl.files import quoted
from armctl.model.arm import Arm
from armctl.model.arm_file import check_name, load_arm
from armctl.model.toml_table import TomlTable, read_toml, type_name
from armctl.rig.tree import SEPARATOR, WORLD, Frame, JointRule, Pair, Rig, RigArm
from armctl.transforms import pose

__all__ = [
    "load_rig",
    "parse_rig",
    "is_rig_file",
    "pair_mapping",
    "MAX_NODES",
    "MAX_MOUNT_DISTANCE",
    "MAX_BOX_SIZE",
    "MAX_SCALE",
]

MAX_NODES = 64  # frames and arms in one rig
MAX_MOUNT_DISTANCE = 100.0  # m: |xyz| of any mount pose; a rig is a room, not a map
MAX_BOX_SIZE = 10.0  # m: each side of a frame's box (a table, a rail), at least 1 mm
MAX_SCALE = 10.0  # a pair's joint scale is in (0, MAX_SCALE]


class _Table(TomlTable):
    def string(self, name: str, default: str | None = None) -> str:
        value = self.get(name, required=default is None)
        if value is None:
            assert default is not None  # absent and not required: there is a default
            return default
        if not isinstance(value, str):
            raise self.error(name, f"must be a string, got {type_name(value)}")
        return value

    def identifier(self, name: str) -> str:
        value = self.string(name)
        why = check_name(value)
        if why is not None:
            raise self.error(name, f"{quoted(value)} {why}")
        if value == WORLD:
            raise self.error(name, f"{quoted(WORLD)} is the rig's root; choose another name")
        return value

    def mount(self) -> Any:
        """The pose (4, 4) given by ``xyz`` (m) and ``rpy`` (deg), each 3 finite numbers, default 0."""
        xyz = self.get("xyz", required=False)
        rpy = self.get("rpy", required=False)
        xyz = [0.0, 0.0, 0.0] if xyz is None else self.numbers(xyz, "xyz", (3,))
        rpy = [0.0, 0.0, 0.0] if rpy is None else self.numbers(rpy, "rpy", (3,))
        if sum(v * v for v in xyz) > MAX_MOUNT_DISTANCE**2:
            raise self.error("xyz", f"is farther than {MAX_MOUNT_DISTANCE:g} m from its parent")
        if any(abs(v) > 360.0 for v in rpy):
            raise self.error("rpy", "must be in [-360, 360] deg (roll, pitch, yaw in degrees)")
        return pose(xyz, [math.radians(v) for v in rpy])

    def box(self) -> Any:
        """The optional ``box`` (3,) m: three sizes, each from 1 mm to :data:`MAX_BOX_SIZE`; None if absent."""
        value = self.get("box", required=False)
        if value is None:
            return None
        size = self.numbers(value, "box", (3,))
        if any(not 0.001 <= v <= MAX_BOX_SIZE for v in size):
            raise self.error("box", f"sizes must be from 0.001 to {MAX_BOX_SIZE:g} m (x, y, z in metres), got {value}")
        return size


def load_rig(path: str | Path) -> Rig:
    """Read and validate the rig file at ``path`` and the arm descriptions it names."""
    return parse_rig(read_toml(path), path)


def is_rig_file(path: str | Path) -> bool:
    """Whether the TOML file at ``path`` is a rig (it has ``[[arm]]`` tables and no ``[[joints]]``), not an arm
    description; :class:`ConfigError` if it cannot be read as TOML at all."""
    data = read_toml(path)
    return "arm" in data and "joints" not in data


def parse_rig(data: dict[str, Any], path: str | Path = "<rig>") -> Rig:
    """Validate parsed TOML ``data`` (from the file at ``path``: messages name it, arm files are relative to it)."""
    path = Path(path)
    top = _Table(data, path, "")
    name = top.identifier("name")
    description = top.string("description", "")
    frame_tables, arm_tables, pair_tables = top.tables("frame"), top.tables("arm"), top.tables("pair")
    top.finish()
    if not arm_tables:
        raise top.error("arm", "a rig needs at least one [[arm]]")
    if len(frame_tables) + len(arm_tables) > MAX_NODES:
        raise top.error(None, f"more than {MAX_NODES} frames and arms")
    seen: dict[str, str] = {}  # name → the key that defined it

    def named(table: _Table) -> str:
        node = table.identifier("name")
        if node in seen:
            raise table.error("name", f"{quoted(node)} is already the name of {seen[node]}")
        seen[node] = table.key
        return node

    frames, arms, keys = [], [], {}
    for t in frame_tables:
        frame = Frame(named(t), t.string("parent", WORLD), t.mount(), t.box())
        t.finish()
        frames.append(frame)
        keys[frame.name] = t
    for t in arm_tables:
        arm_name, file = named(t), t.string("file")
        arm_path = path.parent / file
        if not arm_path.is_file():
            raise t.error("file", f"no arm description at {quoted(str(arm_path))}")
        try:
            arm = load_arm(arm_path)
        except ConfigError as exc:
            raise t.error("file", f"invalid arm description: {exc}") from None
        rig_arm = RigArm(arm_name, arm, t.string("parent", WORLD), t.mount(), arm_path)
        t.finish()
        arms.append(rig_arm)
        keys[arm_name] = t
    _check_parents(frames, arms, keys)
    pairs = _pairs(pair_tables, {a.name: a.arm for a in arms})
    return Rig(name, tuple(frames), tuple(arms), pairs, description, path)


def _parent_node(parent: str, t: _Table, frames: set[str], arms: dict[str, RigArm]) -> str | None:
    """The node (frame or arm) whose frame ``parent`` names; None for the world. Errors name ``t``'s parent key."""
    if parent == WORLD:
        return None
    if SEPARATOR in parent:
        arm_name, link = parent.split(SEPARATOR, 1)
        if arm_name not in arms:
            raise t.error("parent", f"{quoted(parent)}: no arm named {quoted(arm_name)}")
        links = ("base", *arms[arm_name].arm.joint_names, "tool")
        if link not in links:
            raise t.error(
                "parent",
                f"{quoted(parent)}: arm {quoted(arm_name)} has no frame {quoted(link)} "
                f"(its frames: {', '.join(links)})",
            )
        return arm_name
    if parent in arms:
        raise t.error(
            "parent",
            f"{quoted(parent)} is an arm: name one of its frames, {parent}/base, {parent}/tool or {parent}/JOINT",
        )
    if parent not in frames:
        known = ", ".join([WORLD, *sorted(frames)])
        raise t.error("parent", f"unknown parent {quoted(parent)} (frames: {known})")
    return parent


def _check_parents(frames: list[Frame], arms: list[RigArm], keys: dict[str, _Table]) -> None:
    """Every parent exists, and following parents from any node reaches the world (no cycle)."""
    frame_names, by_name = {f.name for f in frames}, {a.name: a for a in arms}
    nodes: list[Frame | RigArm] = [*frames, *arms]
    up: dict[str, str | None] = {
        node.name: _parent_node(node.parent, keys[node.name], frame_names, by_name) for node in nodes
    }
    for start in up:
        trail: list[str] = []
        node: str | None = start
        while node is not None:
            if node in trail:
                cycle = " → ".join([*trail[trail.index(node) :], node])
                raise keys[node].error("parent", f"the parents form a cycle: {cycle}")
            trail.append(node)
            node = up[node]


def _pairs(tables: list[_Table], arms: dict[str, Arm]) -> tuple[Pair, ...]:
    pairs, followers, names = [], set(), set()
    for t in tables:
        leader, follower = t.string("leader"), t.string("follower")
        for key, value in (("leader", leader), ("follower", follower)):
            if value not in arms:
                raise t.error(key, f"{quoted(value)} is not an arm of the rig (arms: {', '.join(sorted(arms))})")
        if leader == follower:
            raise t.error("follower", "an arm cannot follow itself")
        if follower in followers:
            raise t.error("follower", f"{quoted(follower)} already follows another leader")
        name = t.identifier("name") if t.has("name") else follower
        if name in names:
            raise t.error("name", f"{quoted(name)} already names another pair")
        rules, leader_gripper, follower_gripper = pair_mapping(t, arms[leader], arms[follower])
        t.finish()
        followers.add(follower)
        names.add(name)
        pairs.append(Pair(leader, follower, name, rules, leader_gripper, follower_gripper))
    return tuple(pairs)


def pair_mapping(
    t: TomlTable, leader: Arm, follower: Arm
) -> tuple[tuple[JointRule, ...], tuple[float, float] | None, tuple[float, float] | None]:
    """The ``map`` and ``gripper`` keys of a pair (or of a ``[follow]`` table) in ``t``: the joint rules (rad) and
    the leader's and follower's gripper ranges ``(closed, open)`` rad (None: the arm's own). Every error names its
    key; a joint named that the arm does not have is one."""
    rules = []
    table = t.table("map")
    if table is not None:
        for joint in table.data:
            r = _Table(table.get(joint), t.path, table.sub(joint))
            if joint not in follower.joint_names:
                raise table.error(
                    joint,
                    f"the follower {follower.name} has no joint {quoted(joint)} "
                    f"(its joints: {', '.join(follower.joint_names)})",
                )
            source = r.string("leader", joint)
            if source not in leader.joint_names:
                raise r.error(
                    "leader",
                    f"the leader {leader.name} has no joint {quoted(source)} "
                    f"(its joints: {', '.join(leader.joint_names)})",
                )
            sign = r.number("sign", 1.0)
            if sign not in (1.0, -1.0):
                raise r.error("sign", f"must be 1 or -1, got {sign:g}")
            scale = r.number("scale", 1.0)
            if not 0.0 < scale <= MAX_SCALE:
                raise r.error("scale", f"must be in (0, {MAX_SCALE:g}], got {scale:g}")
            offset = r.number("offset", 0.0)
            if abs(offset) > 360.0:
                raise r.error("offset", f"must be within ±360 deg, got {offset:g}")
            r.finish()
            rules.append(JointRule(joint, source, sign, scale, math.radians(offset)))
        table.finish()
    ranges: list[tuple[float, float] | None] = [None, None]
    grip = t.table("gripper")
    if grip is not None:
        for k, (key, arm) in enumerate((("leader", leader), ("follower", follower))):
            value = grip.get(key, required=False)
            if value is None:
                continue
            if arm.gripper is None:
                raise grip.error(key, f"the {key} {arm.name} has no gripper")
            closed, opened = grip.numbers(value, key, (2,))
            if abs(opened - closed) < 0.1 or max(abs(closed), abs(opened)) > 360.0:
                raise grip.error(key, f"[closed, open] must be within ±360 deg and 0.1 deg apart, got {value}")
            ranges[k] = (math.radians(closed), math.radians(opened))
        grip.finish()
    return tuple(rules), ranges[0], ranges[1]
