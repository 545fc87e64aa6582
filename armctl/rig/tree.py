"""The rig as frozen data: fixed frames and arms, each with a parent frame and a pose in it (SI: m, rad).

A parent is ``"world"``, a fixed frame's name, or one frame of an arm: ``"ARM/base"`` (its DH frame 0),
``"ARM/JOINT"`` (the link frame that joint moves) or ``"ARM/tool"`` (its tool point). The world pose of every
frame is the product of the mount poses and link transforms on its path from the world. The rig's joint vector
``q`` (N_total,) is the arms' joint vectors concatenated in file order; joint names read ``ARM/JOINT``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.model.arm import Arm

__all__ = ["WORLD", "Frame", "RigArm", "JointRule", "Pair", "Rig", "arm_frame_names"]

WORLD = "world"
SEPARATOR = "/"


def _frozen(T: ArrayLike) -> NDArray[np.float64]:
    array = np.array(T, dtype=float)
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class Frame:
    """A fixed frame (table, mount, camera): ``mount`` (4, 4) is its pose in the ``parent`` frame. ``box`` (3,) m,
    if given, is a solid box (a table) under the frame: its top face centred on the frame's origin, its edges
    along the frame's axes, sizes x, y, z (the twin draws it and the arms collide with it)."""

    name: str
    parent: str
    mount: NDArray[np.float64]
    box: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "mount", _frozen(self.mount))
        if self.box is not None:
            object.__setattr__(self, "box", _frozen(self.box))


@dataclass(frozen=True, eq=False)
class RigArm:
    """An arm of the rig: its description, and ``mount`` (4, 4), the pose of the arm's world in ``parent``
    (so with an identity mount on the world the rig's FK of the arm equals ``arm.fk``)."""

    name: str
    arm: Arm
    parent: str
    mount: NDArray[np.float64]
    file: Path | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "mount", _frozen(self.mount))


@dataclass(frozen=True)
class JointRule:
    """How one follower joint takes a leader joint's angle: ``q_f = sign · scale · q_l + offset`` (rad)."""

    follower: str
    leader: str
    sign: float = 1.0
    scale: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Pair:
    """A leader → follower pairing of two of the rig's arms (by name): ``name`` (default the follower's),
    per-joint ``rules`` (joints not named map by name, one to one) and the gripper ranges, each
    ``(closed, open)`` servo angles in rad (None: that arm's own ``[gripper]`` range)."""

    leader: str
    follower: str
    name: str = ""
    rules: tuple[JointRule, ...] = ()
    leader_gripper: tuple[float, float] | None = None
    follower_gripper: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if not self.name:
            object.__setattr__(self, "name", self.follower)


def arm_frame_names(name: str, arm: Arm) -> tuple[str, ...]:
    """The names of an arm's n + 2 frames in the rig, in :func:`armctl.kinematics.chain.fk_all` order:
    ``NAME/base``, ``NAME/JOINT`` for each joint, ``NAME/tool``."""
    return (f"{name}{SEPARATOR}base", *(f"{name}{SEPARATOR}{j}" for j in arm.joint_names), f"{name}{SEPARATOR}tool")


@dataclass(frozen=True, eq=False)
class Rig:
    """A tree of frames in one world. Build it with :func:`armctl.rig.rig_file.load_rig` (which validates names,
    parents and cycles); the constructor checks only what the kinematics rely on."""

    name: str
    frames: tuple[Frame, ...]
    arms: tuple[RigArm, ...]
    pairs: tuple[Pair, ...] = ()
    description: str = ""
    path: Path | None = None
    # Derived in __post_init__: the slice of q each arm owns, and the concatenated limits and home (N_total,).
    slices: dict[str, slice] = field(init=False, repr=False)
    lower: NDArray[np.float64] = field(init=False, repr=False)
    upper: NDArray[np.float64] = field(init=False, repr=False)
    home: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        slices, start = {}, 0
        for rig_arm in self.arms:
            slices[rig_arm.name] = slice(start, start + rig_arm.arm.n)
            start += rig_arm.arm.n
        object.__setattr__(self, "slices", slices)
        for name in ("lower", "upper", "home"):
            values = [getattr(a.arm, name) for a in self.arms]
            object.__setattr__(self, name, _frozen(np.concatenate(values) if values else np.zeros(0)))

    @property
    def n(self) -> int:
        """Joints in all: the length of the rig's ``q``."""
        return sum(a.arm.n for a in self.arms)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """``ARM/JOINT`` for every joint, in ``q`` order."""
        return tuple(f"{a.name}{SEPARATOR}{j}" for a in self.arms for j in a.arm.joint_names)

    @property
    def arm_names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.arms)

    def arm(self, name: str) -> RigArm:
        """The arm called ``name``; KeyError naming the arms if there is none."""
        for rig_arm in self.arms:
            if rig_arm.name == name:
                return rig_arm
        raise KeyError(f"rig {self.name!r} has no arm {name!r} (arms: {', '.join(self.arm_names)})")

    def split(self, q: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """The rig's ``q`` (N_total,) as each arm's joint vector, by arm name."""
        q = self.as_q(q)
        return {name: q[s] for name, s in self.slices.items()}

    def join(self, parts: dict[str, ArrayLike]) -> NDArray[np.float64]:
        """The rig's ``q`` from per-arm joint vectors; an arm not named keeps its home pose."""
        q = np.array(self.home)
        for name, value in parts.items():
            s = self.slices[self.arm(name).name]
            q[s] = np.asarray(value, dtype=float).reshape(s.stop - s.start)
        return q

    def as_q(self, q: ArrayLike) -> NDArray[np.float64]:
        """``q`` as a float array of shape (N_total,), else ValueError."""
        array = np.asarray(q, dtype=float)
        if array.shape != (self.n,):
            raise ValueError(f"rig {self.name!r}: expected joint angles of shape ({self.n},), got {array.shape}")
        return array

    def within_limits(self, q: ArrayLike, tol: float = 1e-12) -> bool:
        q = self.as_q(q)
        return bool(np.all((q >= self.lower - tol) & (q <= self.upper + tol)))

    def children(self) -> dict[str, list[Frame | RigArm]]:
        """Each parent's children in file order (frames first, then arms), keyed by the parent's name."""
        kids: dict[str, list[Frame | RigArm]] = {}
        nodes: list[Frame | RigArm] = [*self.frames, *self.arms]
        for node in nodes:
            kids.setdefault(node.parent, []).append(node)
        return kids
