"""The joint path of a straight tool line, singular stretches included: :func:`follow_line`.

The line ``p(s) = p0 + s·(p1 − p0)``, ``R(s) = R0·exp(s·log(R0ᵀR1))``, s ∈ [0, 1], is sampled finely (every
:data:`GRID_STEP` m and :data:`GRID_TURN` rad) and followed by IK sample by sample
(:func:`~armctl.motion.tracking.track_poses`). Where that breaks — at a singularity the IK solution of the next
sample jumps, or the warm-started solve stalls — the path *unfolds*: it moves in joint space straight to an exact
solution of the next sample (the nearest that works), provided the tool stays within :data:`DEVIATION_LIMIT` m and
:data:`ROTATION_LIMIT` rad of the line all the way (checked by FK at every degree of joint motion). That is how a
stretched arm starts to retract, or a wrist at its singularity starts to turn. What cannot be followed that way is
a :class:`LineBreak` with the true reason: a joint limit, the edge of the reachable workspace, or a singularity.
Timing is :mod:`armctl.motion.planning`'s. Units: rad, m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from armctl.kinematics.ik import IKStatus, pose_error
from armctl.motion.tracking import TrackFailure, track_poses
from armctl.text import fmt_joint
from armctl.transforms import matrix_from_rotvec, rotvec_from_matrix, rpy_to_matrix

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = [
    "Line",
    "LinePath",
    "LineBreak",
    "Unfold",
    "follow_line",
    "line_deviation",
    "pitch_of",
    "DEVIATION_LIMIT",
    "ROTATION_LIMIT",
    "GRID_STEP",
    "GRID_TURN",
]

DEVIATION_LIMIT = 1e-3  # m: the farthest the tool may leave the line (a singular stretch, an unfold)
ROTATION_LIMIT = math.radians(1.0)  # rad: likewise for the tool's orientation (where the task controls it)
GRID_STEP = 1e-3  # m of tool travel between path samples
GRID_TURN = math.radians(0.5)  # rad of tool rotation between path samples
_MAX_GRID = 4000  # samples: a line finer than this is sampled this many times
_UNFOLD_STEP = math.radians(1.0)  # rad: an unfold is checked by FK at least this often in every joint
_CANDIDATE_SEEDS = 48  # IK seeds an unfold tries around the last sample
_LOOKAHEAD = 8  # samples an unfold's solution must then track on


@dataclass(frozen=True)
class Line:
    """A straight tool line from ``start`` to ``goal`` (4, 4), orientation by slerp, the task weighted by
    ``mask`` (6,) (orientation interpolated only where the mask weighs it)."""

    start: NDArray[np.float64]
    goal: NDArray[np.float64]
    mask: NDArray[np.float64]
    wrist_axis: NDArray[np.float64] | None = None

    @property
    def rotation(self) -> NDArray[np.float64]:
        """The rotation vector (3,) rad of the whole line, in the start's tool frame (zero if the task has none)."""
        if not np.any(self.mask[3:] > 0):
            return np.zeros(3)
        if self.wrist_axis is not None:  # a planar wrist: the pitch turns, the yaw follows the position
            return np.array([0.0, self._pitches()[1] - self._pitches()[0], 0.0])
        return rotvec_from_matrix(self.start[:3, :3].T @ self.goal[:3, :3])

    def _yaw(self, p: NDArray[np.float64]) -> float:
        assert self.wrist_axis is not None
        return math.atan2(p[1] - self.wrist_axis[1], p[0] - self.wrist_axis[0])

    def _pitches(self) -> tuple[float, float]:
        return (
            pitch_of(self.start, self._yaw(self.start[:3, 3])),
            pitch_of(self.goal, self._yaw(self.goal[:3, 3])),
        )

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.goal[:3, 3] - self.start[:3, 3]))

    def poses(self, s: NDArray[np.float64]) -> NDArray[np.float64]:
        """The line's poses (N, 4, 4) at path parameters ``s`` (N,)."""
        out = np.broadcast_to(np.eye(4), (len(s), 4, 4)).copy()
        p0, p1, R0, rot = self.start[:3, 3], self.goal[:3, 3], self.start[:3, :3], self.rotation
        pitch0, pitch1 = self._pitches() if self.wrist_axis is not None else (0.0, 0.0)
        for k, sk in enumerate(s):
            out[k, :3, 3] = p0 + sk * (p1 - p0)
            if self.wrist_axis is not None:
                out[k, :3, :3] = rpy_to_matrix([0.0, pitch0 + sk * (pitch1 - pitch0), self._yaw(out[k, :3, 3])])
            else:
                out[k, :3, :3] = R0 @ matrix_from_rotvec(sk * rot)
        return out

    def grid(self) -> NDArray[np.float64]:
        """Path parameters (N,) from 0 to 1, no farther apart than GRID_STEP / GRID_TURN of tool motion."""
        steps = max(self.length / GRID_STEP, float(np.linalg.norm(self.rotation)) / GRID_TURN, 10.0)
        return np.linspace(0.0, 1.0, int(min(math.ceil(steps), _MAX_GRID)) + 1)


@dataclass(frozen=True)
class Unfold:
    """A joint-space stretch of the path at line parameter ``s`` (the tool held near the line): the joints that
    turned most, and by how much (rad; m for those ``prismatic`` says), and the tool's largest deviation on the
    way (m, rad)."""

    s: float
    joints: tuple[str, ...]
    turns: tuple[float, ...]
    deviation: float
    rotation: float
    prismatic: tuple[bool, ...] = ()  # per joint of ``joints`` (default: all revolute)

    def describe(self) -> str:
        slides = self.prismatic or (False,) * len(self.joints)
        moved = ", ".join(f"{name} {fmt_joint(a, p, '+.0f')}" for name, a, p in zip(self.joints, self.turns, slides))
        return f"unfolded at {self.s:.0%} of the way ({moved}), the tool within {self.deviation * 1000:.2f} mm"


@dataclass
class LinePath:
    """The joints ``q`` (N, n) rad along a line at parameters ``s`` (N,), non-decreasing, the unfolds on the way
    and where each is in the samples: ``spans[i] = (a, b)``, unfold i running from sample a to sample b."""

    s: NDArray[np.float64]
    q: NDArray[np.float64]
    unfolds: list[Unfold] = field(default_factory=list)
    spans: list[tuple[int, int]] = field(default_factory=list)


@dataclass(frozen=True)
class LineBreak(Exception):
    """A line that cannot be followed: ``reason`` (``"joint_limit"``, ``"workspace_edge"``, ``"singularity"``) at
    line parameter ``s``, target ``position`` (3,) m; ``detail`` in words."""

    reason: str
    s: float
    position: NDArray[np.float64]
    detail: str


def pitch_of(T: NDArray[np.float64], yaw: float) -> float:
    """The tilt (rad) of the tool x axis of ``T`` (4, 4) in the vertical plane at ``yaw`` rad: rpy's pitch."""
    x = T[:3, 0]
    forward = math.cos(yaw) * x[0] + math.sin(yaw) * x[1]
    return math.atan2(-x[2], forward)


def line_deviation(arm: Arm, line: Line, s: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.float64]:
    """The tool's distance (N, 2) from the line's pose at ``s`` (N,) with joints ``q`` (N, n): position (m) and,
    where the task controls orientation, rotation (rad) over the masked components."""
    e = pose_error(line.poses(s), arm.fk(q)) * (line.mask > 0)
    return np.stack([np.linalg.norm(e[:, :3], axis=1), np.linalg.norm(e[:, 3:], axis=1)], axis=1)


def follow_line(arm: Arm, line: Line, q_start: NDArray[np.float64]) -> LinePath:
    """The joint path along ``line`` from joints ``q_start`` (n,) rad (whose tool pose is the line's start).

    Raises :class:`LineBreak` where the line cannot be followed within the deviation limits."""
    s = line.grid()
    targets = line.poses(s)
    path_s, path_q = [0.0], [np.array(q_start, dtype=float)]
    unfolds: list[Unfold] = []
    spans: list[tuple[int, int]] = []
    # a redundant task (more joints than it uses) keeps away from the joint limits in its null space
    avoid = 1.0 if int(np.count_nonzero(line.mask)) < arm.n else 0.0
    k = 1
    while k < len(s):
        solved, failures = track_poses(arm, targets[k:], path_q[-1], line.mask, stop_at_first=True, avoid_limits=avoid)
        done = len(s) - k if not failures else failures[0].index
        path_s.extend(s[k : k + done])
        path_q.extend(solved[:done])
        k += done
        if not failures:
            break
        unfold = _unfold(arm, line, s, targets, k, path_q[-1])
        if unfold is None:
            raise _why(arm, line, s[k], targets[k], path_q[-1], failures[0])
        steps, info = unfold
        spans.append((len(path_q) - 1, len(path_q) - 2 + len(steps)))
        path_s.extend(s[k - 1] + (s[k] - s[k - 1]) * np.linspace(0.0, 1.0, len(steps))[1:])
        path_q.extend(steps[1:])
        unfolds.append(info)
        k += 1
    return LinePath(np.array(path_s), np.array(path_q), unfolds, spans)


def _unfold(
    arm: Arm, line: Line, s: NDArray[np.float64], targets: NDArray[np.float64], k: int, q_prev: NDArray[np.float64]
) -> tuple[NDArray[np.float64], Unfold] | None:
    """A joint-space stretch from ``q_prev`` (at s[k − 1]) to an exact solution of sample k that keeps the tool
    within the deviation limits and from which the next samples track: (joints (m, n), its Unfold), or None."""
    rng = np.random.default_rng(k)
    scales = np.repeat([0.05, 0.3, 1.0, 2.0], _CANDIDATE_SEEDS // 4)
    seeds = np.clip(q_prev + rng.normal(size=(len(scales), arm.n)) * scales[:, None], arm.lower, arm.upper)
    batch = arm.ik_batch(np.broadcast_to(targets[k], (len(seeds), 4, 4)), q0=seeds, mask=line.mask, max_searches=1)
    found = batch.q[batch.success]
    if not len(found):
        return None
    order = np.argsort(np.max(np.abs(found - q_prev), axis=1))
    tried: list[NDArray[np.float64]] = []
    for q_c in found[order]:
        if any(np.max(np.abs(q_c - t)) < 1e-3 for t in tried):
            continue
        tried.append(q_c)
        if len(tried) > 8:
            break
        m = max(2, int(math.ceil(np.max(np.abs(q_c - q_prev) / arm.per_radian) / _UNFOLD_STEP)) + 1)
        u = np.linspace(0.0, 1.0, m)
        steps = q_prev + u[:, None] * (q_c - q_prev)
        dev = line_deviation(arm, line, s[k - 1] + u * (s[k] - s[k - 1]), steps)
        if dev[:, 0].max() > DEVIATION_LIMIT or dev[:, 1].max() > ROTATION_LIMIT:
            continue
        ahead = targets[k + 1 : k + 1 + _LOOKAHEAD]
        if len(ahead) and track_poses(arm, ahead, q_c, line.mask, stop_at_first=True)[1]:
            continue
        turn = q_c - q_prev
        shared = np.abs(turn) / arm.per_radian  # rad; a prismatic joint's mm counted as degrees
        moved = [j for j in np.argsort(-shared) if shared[j] > math.radians(0.5)][:3]
        info = Unfold(
            float(s[k]),
            tuple(arm.joint_names[j] for j in moved),
            tuple(float(turn[j]) for j in moved),
            float(dev[:, 0].max()),
            float(dev[:, 1].max()),
            tuple(bool(arm.prismatic[j]) for j in moved),
        )
        return steps, info
    return None


def _why(
    arm: Arm, line: Line, s: float, target: NDArray[np.float64], q_prev: NDArray[np.float64], failure: TrackFailure
) -> LineBreak:
    """The true reason the line cannot be followed at ``s``: a joint limit, the workspace edge or a singularity."""
    position = target[:3, 3].copy()
    anywhere = arm.ik(target, q0=q_prev, mask=line.mask, seed=0, max_searches=50)
    if not anywhere.success:
        if anywhere.status is IKStatus.JOINT_LIMITS:
            return LineBreak("joint_limit", s, position, _at_limit(arm, anywhere.q) + " (the line needs more)")
        return LineBreak("workspace_edge", s, position, f"no joint angles reach it ({anywhere.status.value})")
    if failure.status is IKStatus.JOINT_LIMITS:
        return LineBreak("joint_limit", s, position, _at_limit(arm, failure.q) + " (the line needs more)")
    jump = np.abs(anywhere.q - q_prev)
    j = int(np.argmax(jump / arm.per_radian))  # the largest, a prismatic joint's mm counted as degrees
    return LineBreak(
        "singularity",
        s,
        position,
        f"{arm.joint_names[j]} would have to jump {fmt_joint(jump[j], arm.prismatic[j], '.0f')}, the tool leaving "
        f"the line by more than {DEVIATION_LIMIT * 1000:.0f} mm",
    )


def _at_limit(arm: Arm, q: NDArray[np.float64]) -> str:
    room = np.minimum(q - arm.lower, arm.upper - q) / arm.per_radian  # a prismatic joint's mm counted as degrees
    j = int(np.argmin(room))
    side = "lower" if q[j] - arm.lower[j] <= arm.upper[j] - q[j] else "upper"
    limit = arm.lower[j] if side == "lower" else arm.upper[j]
    return f"{arm.joint_names[j]} is at its {side} limit ({fmt_joint(limit, arm.prismatic[j], '.1f')})"
