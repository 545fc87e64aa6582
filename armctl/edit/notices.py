"""What an edit did that its user may not expect: the path's ends moved, or a grid's plane was assumed.

Facts only (SI: m, rad); the CLI words them (``armctl warp`` / ``armctl deform`` warning lines).

* :func:`moved_ends` — the first or last sample's tool point moved by more than :data:`END_TOLERANCE` m. A
  recording starts and ends at rest, and a replay first brings the arm to the file's first sample: a moved
  start means an approach move to a place the recording never was, a moved end a different resting place.
* :func:`assumed_planes` — a ``[grid]`` file applied to a path nearly on a line or at a point, whose best-fit
  plane is then not defined by the path (:meth:`armctl.edit.deformation_file.GridFile.plane`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from armctl.deform import PlaneFit
from armctl.edit.deformation_file import GridFile
from armctl.edit.path_edit import EditResult, as_edit

if TYPE_CHECKING:
    from armctl.model.arm import Arm
    from armctl.motion.trajectory import Trajectory

__all__ = ["END_TOLERANCE", "EndMove", "AssumedPlane", "moved_ends", "assumed_planes"]

# m: an end whose tool point moves more than this was moved by the edit. The re-solve reaches its targets to
# 1e-8 m and a trajectory file keeps joints to ~1e-9 rad (~1e-9 m at the tool), so a round trip of an edit that
# keeps an end moves it by far less; one encoder tick moves a tool 0.3-0.8 m out by 0.46-1.2 mm, so an end
# moved by more than 0.1 mm can already be a tick or more on the servos.
END_TOLERANCE = 1e-4


@dataclass(frozen=True)
class EndMove:
    """An end of the path the edit moved: ``end`` "first" or "last", its sample ``index``; ``moved_m`` the tool
    point's displacement (m, as re-solved vs the original); ``joint`` the index of the joint that changes most
    there (1 mm of a prismatic joint counting as 1 deg, :data:`armctl.model.arm.MM_PER_DEG`), ``joint_name``
    its name and ``joint_change`` its change (signed; rad, or m for a prismatic joint)."""

    end: str
    index: int
    moved_m: float
    joint: int
    joint_name: str
    joint_change: float


@dataclass(frozen=True)
class AssumedPlane:
    """A grid step (``step``: its index among the edit's steps) laid on an assumed plane (``fit``: shape "line"
    or "point", the extents, the normal it assumed)."""

    step: int
    fit: PlaneFit


def moved_ends(
    arm: Arm, trajectory: Trajectory, result: EditResult, tolerance: float = END_TOLERANCE
) -> tuple[EndMove, ...]:
    """The ends of ``trajectory`` (the edit's input) whose tool point ``result`` moves by more than
    ``tolerance`` m: the first, the last, both or none (a one-sample path has one end, "first")."""
    edited = result.path if result.path is not None else result.trajectory
    moves = []
    ends = [("first", 0)] + ([("last", len(trajectory) - 1)] if len(trajectory) > 1 else [])
    for end, i in ends:
        moved = float(result.changes_m[i])
        if moved > tolerance:
            dq = np.asarray(edited.q[i], dtype=float) - np.asarray(trajectory.q[i], dtype=float)
            j = int(np.argmax(np.abs(dq) / arm.per_radian))
            moves.append(EndMove(end, i, moved, j, arm.joints[j].name, float(dq[j])))
    return tuple(moves)


def assumed_planes(
    steps: Sequence[object], poses: NDArray[np.float64], times: NDArray[np.float64], orientation: str
) -> tuple[AssumedPlane, ...]:
    """The grid steps among ``steps`` (edits, applied in order to the tool ``poses`` (N, 4, 4) at ``times``
    (N,) s) whose plane was assumed because the path they see is nearly a line or a point."""
    found = []
    P = np.array(poses, dtype=float)
    for k, step in enumerate(steps):
        if isinstance(step, GridFile):
            fit = step.plane(P[:, :3, 3])
            if fit.degenerate:
                found.append(AssumedPlane(k, fit))
        if k < len(steps) - 1:
            P = np.asarray(as_edit(step)(P, times, orientation), dtype=float)
    return tuple(found)
