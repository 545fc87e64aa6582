"""Forward kinematics of every frame of a rig and the Jacobian of each end effector, by one depth-first
traversal of the tree with a matrix stack.

The stack holds (node, world pose of its parent frame, the rig joints on the path to that frame). A fixed frame's
world pose is ``T_parent · mount``; an arm's frames are ``T_parent · mount · F_k`` with ``F`` the arm's own
frames from :func:`armctl.kinematics.chain.fk_all` (base, links, tool). The Jacobian of an end effector at its
tool point E, rows [v; ω] in the world frame, is (6, N_total): column j of a revolute joint on the path is
``[z_j × (E − p_j); z_j]`` (z_j its axis, p_j a point on it, in the world), of a prismatic joint ``[z_j; 0]``,
and zero for a joint off the path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.kinematics.chain import fk_all
from armctl.model.arm import DHConvention
from armctl.rig.tree import WORLD, Frame, Rig, RigArm, arm_frame_names

__all__ = ["RigPoses", "traverse", "fk_frames", "fk_end_effectors", "jacobians"]


@dataclass(frozen=True)
class RigPoses:
    """One traversal's result: ``frames`` every frame's world pose (4, 4) by name (``"world"``, fixed frames,
    ``ARM/base``, ``ARM/JOINT``, ``ARM/tool``); ``axes`` and ``points`` (N_total, 3) every joint's axis and a
    point on it in the world; ``paths`` each frame's rig joint indices on its path from the world; ``slides``
    (N_total,) which joints are prismatic (default: none)."""

    frames: dict[str, NDArray[np.float64]]
    axes: NDArray[np.float64]
    points: NDArray[np.float64]
    paths: dict[str, tuple[int, ...]]
    slides: NDArray[np.bool_] | None = None

    def jacobian(self, frame: str, n: int) -> NDArray[np.float64]:
        """Geometric Jacobian (6, n) of the origin of ``frame``: zero columns for joints off its path."""
        J = np.zeros((6, n))
        path = list(self.paths[frame])
        if path:
            z = self.axes[path]
            r = self.frames[frame][:3, 3] - self.points[path]
            J[:3, path] = np.cross(z, r).T
            J[3:, path] = z.T
            if self.slides is not None:
                slide = np.asarray(path)[self.slides[path]]
                J[:3, slide], J[3:, slide] = self.axes[slide].T, 0.0
        return J


def traverse(rig: Rig, q: ArrayLike) -> RigPoses:
    """Every frame's world pose, every joint's axis, every frame's path: one depth-first pass over the rig."""
    q = rig.as_q(q)
    kids = rig.children()
    frames: dict[str, NDArray[np.float64]] = {WORLD: np.eye(4)}
    paths: dict[str, tuple[int, ...]] = {WORLD: ()}
    axes, points = np.zeros((rig.n, 3)), np.zeros((rig.n, 3))
    stack: list[tuple[Frame | RigArm, NDArray[np.float64], tuple[int, ...]]] = [
        (child, frames[WORLD], ()) for child in reversed(kids.get(WORLD, []))
    ]
    while stack:
        node, T_parent, path = stack.pop()
        if isinstance(node, Frame):
            names: tuple[str, ...] = (node.name,)
            frames[node.name], paths[node.name] = T_parent @ node.mount, path
        else:
            names = _arm_frames(rig, node, q, T_parent, path, frames, paths, axes, points)
        for name in reversed(names):
            for child in reversed(kids.get(name, [])):
                stack.append((child, frames[name], paths[name]))
    slides = np.zeros(rig.n, dtype=bool)
    for node in rig.arms:
        slides[rig.slices[node.name]] = node.arm.prismatic
    return RigPoses(frames, axes, points, paths, slides)


def _arm_frames(
    rig: Rig,
    node: RigArm,
    q: NDArray[np.float64],
    T_parent: NDArray[np.float64],
    path: tuple[int, ...],
    frames: dict[str, NDArray[np.float64]],
    paths: dict[str, tuple[int, ...]],
    axes: NDArray[np.float64],
    points: NDArray[np.float64],
) -> tuple[str, ...]:
    """Write one arm's frames, their paths and its joints' axes; return the frames' names."""
    arm, s = node.arm, rig.slices[node.name]
    world = (T_parent @ node.mount) @ fk_all(arm, q[s])  # (n + 2, 4, 4): base, links, tool
    # Joint i turns about z of the frame before its link (standard DH) or of its own link frame (modified).
    shift = 1 if arm.convention is DHConvention.MODIFIED else 0
    axes[s] = world[shift : shift + arm.n, :3, 2]
    points[s] = world[shift : shift + arm.n, :3, 3]
    names = arm_frame_names(node.name, arm)
    own = tuple(range(s.start, s.stop))
    for k, name in enumerate(names):
        frames[name] = world[k]
        paths[name] = path + own[: min(k, arm.n)]
    return names


def fk_frames(rig: Rig, q: ArrayLike) -> dict[str, NDArray[np.float64]]:
    """Every frame's world pose (4, 4) by name, for the rig's joints ``q`` (N_total,) rad."""
    return traverse(rig, q).frames


def fk_end_effectors(rig: Rig, q: ArrayLike) -> dict[str, NDArray[np.float64]]:
    """Each arm's tool pose (4, 4) in the world, by arm name."""
    frames = traverse(rig, q).frames
    return {a.name: frames[arm_frame_names(a.name, a.arm)[-1]] for a in rig.arms}


def jacobians(rig: Rig, q: ArrayLike) -> dict[str, NDArray[np.float64]]:
    """Each arm's tool-point Jacobian (6, N_total), world frame, rows [v; ω], by arm name."""
    poses = traverse(rig, q)
    return {a.name: poses.jacobian(arm_frame_names(a.name, a.arm)[-1], rig.n) for a in rig.arms}
