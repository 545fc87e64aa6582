"""Motion planning: joint-space and Cartesian straight-line moves, time-parametrised within the joint limits.

Every plan is computed in full and checked before anything moves; a goal that cannot be reached within the
limits raises :class:`~armctl.errors.PlanningError` saying why. Plans are sampled at the control period ``dt``.
Units: rad, m, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.errors import PlanningError
from armctl.kinematics.ik import IKResult, arm_task, default_mask
from armctl.motion.collision import first_violation
from armctl.motion.joint_path import JointPath
from armctl.motion.line_path import Line, LineBreak, LinePath, Unfold, follow_line, line_deviation, pitch_of
from armctl.motion.timing import arm_limits, joint_line, sample_timing, timed_samples
from armctl.motion.trajectory import Trajectory, retime_factor
from armctl.text import fmt_joint, fmt_joint_range, fmt_xyz_mm
from armctl.transforms import pose

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = [
    "quintic",
    "joint_move",
    "line_move",
    "LinePlan",
    "check_workspace",
    "goal_joints",
    "relative_goal",
    "task_goal",
    "start_within_limits",
    "MIN_DURATION",
    "JERK_WINDOW",
    "jerk_bounded",
    "START_TOLERANCE",
    "JOINT_PATH_HINT",
]

MIN_DURATION = 0.1  # s: no move is planned shorter than this
# Time-optimal plans switch acceleration at once (infinite jerk). Plans are averaged over this window (s)
# (jerk_bounded): jerk ≤ 2·a_max/JERK_WINDOW, an acceleration change spread over three control ticks at 100 Hz, and
# the move one window less a tick (20 ms) longer. Record → replay round trips of full-speed joint jogs, measured
# 2026-12-18 at windows from none to 60 ms: on the twin 0.09-0.12 deg whatever the window; through sim-bus (load
# 1.5-3.6) mostly 0.1-0.9 deg with outliers of 1-5 deg at every window, 60 ms included: the emulator's physics
# starved by the host, not the plan's jerk. The 60 ms used before (chosen when sim-bus carried a goal's rate past
# the goal, which made late goals overshoot) cost OM-X joint moves 5.5 % over their time-optimal median; 30 ms
# costs 2.5 % (armctl bench --timing).
JERK_WINDOW = 0.03
# A joint measured this far (rad) beyond a limit starts a plan at the limit: a servo braked to a stop at a limit
# overshoots it a little (the twin: 0.3 deg after a stream clamped there). Farther out, something is wrong.
START_TOLERANCE = math.radians(1.0)
# A line whose joints need this many times their speed limits is hugging a singularity: refuse rather than crawl.
_SINGULAR_SLOWDOWN = 50.0
# The advice a straight line that cannot be followed carries (ArmctlError.hint): a joint-space move may still get there.
JOINT_PATH_HINT = "plan in joint space"
# Peak speed and acceleration of the quintic s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ over a move of duration T and length 1.
_QUINTIC_PEAK_SPEED = 15.0 / 8.0
_QUINTIC_PEAK_ACCEL = 10.0 / math.sqrt(3.0)


def quintic(tau: NDArray[np.float64]) -> NDArray[np.float64]:
    """Minimum-jerk time scaling s(τ) on τ ∈ [0, 1]: zero speed and acceleration at both ends."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)


def _quintic_duration(arm: Arm, delta: NDArray[np.float64], speed: float) -> float:
    """The shortest quintic duration (s) covering joint displacements ``delta`` (n,) within the limits."""
    v = arm.max_velocity * speed
    a = arm.max_acceleration * speed * speed
    d = np.abs(delta)
    return float(max(MIN_DURATION, np.max(_QUINTIC_PEAK_SPEED * d / v), np.max(np.sqrt(_QUINTIC_PEAK_ACCEL * d / a))))


def jerk_bounded(plan: Trajectory, dt: float, window: float | None = None) -> Trajectory:
    """``plan`` (sampled every ``dt`` s, at rest at both ends) averaged over a moving ``window`` s (default
    :data:`JERK_WINDOW`): every joint's speed and acceleration are averages of the plan's, so within the same
    limits, its position stays within the joint limits (an average of positions within them), its jerk is at most
    2·a_max/window, and it ends ``window`` (less a tick) later. The path moves off the plan's by at most
    ``|q''|·(v·window)²/24`` (rad) where it curves."""
    k = max(1, int(round((JERK_WINDOW if window is None else window) / dt)))
    if k == 1 or len(plan) < 2:
        return plan
    q = plan.q
    padded = np.vstack([np.repeat(q[:1], k - 1, axis=0), q, np.repeat(q[-1:], k - 1, axis=0)])
    total = np.vstack([np.zeros((1, q.shape[1])), np.cumsum(padded, axis=0)])
    averaged = (total[k:] - total[:-k]) / k
    averaged[0], averaged[-1] = q[0], q[-1]  # exactly the ends (the sums round)
    return Trajectory(plan.t[0] + np.arange(len(averaged)) * dt, averaged)


def _ticks(duration: float, dt: float) -> NDArray[np.float64]:
    steps = max(1, int(math.ceil(duration / dt - 1e-9)))
    return np.arange(steps + 1, dtype=np.float64) * dt


def joint_move(
    arm: Arm, q_start: ArrayLike, q_goal: ArrayLike, *, dt: float, speed: float = 1.0, duration: float | None = None
) -> Trajectory:
    """A synchronised straight joint move from ``q_start`` to ``q_goal`` (n,) rad, sampled every ``dt`` s.

    Timed time-optimally (:func:`armctl.motion.timing.joint_line`: the synchronised trapezoid) within every
    joint's speed and acceleration limits scaled by ``speed`` (0 < speed ≤ 1 slows it down), at least
    :data:`MIN_DURATION`, and averaged over :data:`JERK_WINDOW`; a given ``duration`` must respect the limits too
    (it stretches the profile uniformly). Checked against the workspace before it is returned.
    """
    q_start, q_goal = start_within_limits(arm, q_start), np.asarray(q_goal, dtype=float)
    if not np.all(arm.within_limits(q_goal)):
        raise PlanningError("joint move: the goal is outside the joint limits")
    v_max, a_max = arm_limits(arm, speed)
    plan = joint_line(q_start, q_goal, v_max, a_max, dt=dt, duration=duration, min_duration=MIN_DURATION)
    return check_workspace(arm, plan if duration is not None else jerk_bounded(plan, dt))


def check_workspace(arm: Arm, plan: Trajectory) -> Trajectory:
    """``plan`` itself if every sample keeps the arm in its workspace (:mod:`armctl.motion.collision`: the table,
    the base keep-out, boxes, self-collision); else a :class:`PlanningError` naming the reason and the first
    offending sample. Checked before anything moves."""
    found = first_violation(arm, plan)
    if found is None:
        return plan
    k, why = found
    raise PlanningError(
        f"the move leaves the workspace at sample {k} of {len(plan)} (t = {plan.t[k] - plan.t[0]:.2f} s): {why}"
    )


def relative_goal(
    arm: Arm,
    current: NDArray[np.float64],
    translation: ArrayLike,
    rotation_rpy: ArrayLike,
    frame: str = "base",
    q: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The goal pose (4, 4) and task mask of a relative move from the tool pose ``current`` (4, 4).

    ``translation`` (3,) m and ``rotation_rpy`` (3,) rad are along/about the base axes (``frame="base"``,
    turning about the tool point) or the tool's own (``frame="tool"``). The mask is the arm's default
    (:func:`armctl.kinematics.ik.default_mask`), or the whole pose when an arm with fewer than 6 joints is asked to turn.
    A planar wrist (OM-X, base frame) keeps its pitch, turned by ``rotation_rpy``'s pitch, the yaw following the
    position (:func:`task_goal`); asked to roll or yaw it is a PlanningError.
    """
    rotation_rpy = np.asarray(rotation_rpy, dtype=float)
    delta = pose(translation, rotation_rpy)
    if frame == "tool":
        goal = current @ delta
    elif frame == "base":
        goal = current.copy()
        goal[:3, :3] = delta[:3, :3] @ current[:3, :3]
        goal[:3, 3] = current[:3, 3] + delta[:3, 3]
    else:
        raise ValueError(f"frame must be 'base' or 'tool', got {frame!r}")
    axis = _wrist_axis(arm)
    if axis is not None and frame == "base":  # a planar wrist: keep (or turn) the pitch, the yaw follows
        if abs(rotation_rpy[0]) > 0.0 or abs(rotation_rpy[2]) > 0.0:
            raise PlanningError(
                f"{arm.name} controls {arm_task(arm).describe()}: it cannot roll or yaw the tool on its own "
                "(the yaw follows the position)"
            )
        yaw = math.atan2(current[1, 3] - axis[1], current[0, 3] - axis[0])
        goal_pose, mask, _ = task_goal(
            arm, goal[:3, 3], pitch=pitch_of(current, yaw) + float(rotation_rpy[1]), current=current, q=q
        )
        return goal_pose, mask
    mask = default_mask(arm)
    if np.any(rotation_rpy != 0.0) and arm.n < 6:
        mask = np.ones(6)  # asked to turn: the whole pose, reached where the arm can
    return goal, mask


def task_goal(
    arm: Arm,
    xyz: ArrayLike,
    rpy: ArrayLike | None = None,
    *,
    pitch: float | None = None,
    current: NDArray[np.float64] | None = None,
    q: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], list[str]]:
    """An absolute goal in the arm's own task (:func:`armctl.kinematics.ik.arm_task`): the pose (4, 4), its mask
    and notes on what of the request the arm cannot follow (in words, degrees).

    ``xyz`` (3,) m; ``rpy`` (3,) rad or ``pitch`` rad (the tool's tilt, as rpy's pitch). An arm with the whole
    pose takes them as given (``pitch`` alone: roll and yaw 0). A planar wrist on a vertical first joint (OM-X:
    position + pitch) gets the yaw that points its vertical plane at ``xyz`` and roll 0, so the pose is exactly
    reachable; without either, it keeps the pitch of the ``current`` tool pose (4, 4) if given (where that pitch
    can be had at ``xyz``, solving from joints ``q`` (n,) as the plan will; else the orientation is free, and a
    note says so). Arms with other
    partial tasks keep the orientation components they control (world axes) and drop the rest; what a goal asks
    that the arm cannot control is named in the notes, never failed on.
    """
    xyz = np.asarray(xyz, dtype=float)
    asked = None if rpy is None else np.asarray(rpy, dtype=float)
    if asked is None and pitch is not None:
        asked = np.array([0.0, pitch, 0.0])
    task = arm_task(arm)
    if task.full:
        return (pose(xyz, asked), np.ones(6), []) if asked is not None else (pose(xyz), _POSITION, [])
    notes: list[str] = []
    if "pitch" in task.components and "yaw" not in task.components:  # a planar wrist on a vertical waist
        axis = _wrist_axis(arm)
        assert axis is not None
        yaw = math.atan2(xyz[1] - axis[1], xyz[0] - axis[0])
        if asked is None:
            if current is None:
                return pose(xyz), _POSITION, []
            tilt = pitch_of(current, yaw)
            same_pitch = pose(xyz, [0.0, tilt, yaw])
            if arm.ik(same_pitch, q0=q, mask=np.ones(6), seed=0).success:  # as the plan will solve it
                return same_pitch, np.ones(6), [f"pitch kept at {math.degrees(tilt):.1f} deg"]
            return pose(xyz), _POSITION, [f"the pitch of {math.degrees(tilt):.1f} deg cannot be kept there: pitch free"]
        if abs(asked[0]) > 1e-9:
            notes.append(f"roll is not this arm's to choose: {math.degrees(asked[0]):.1f} deg ignored")
        if rpy is not None and abs(_wrapped(asked[2] - yaw)) > 1e-9:
            notes.append(
                f"yaw follows the position: {math.degrees(yaw):.1f} deg (asked {math.degrees(asked[2]):.1f} deg)"
            )
        return pose(xyz, [0.0, asked[1], yaw]), np.ones(6), notes
    if asked is None:
        return pose(xyz), _POSITION, []
    axes = {"roll": 3, "pitch": 4, "yaw": 5}
    kept = [c for c in ("roll", "pitch", "yaw") if c in task.components]
    mask = _POSITION.copy()
    for c in kept:
        mask[axes[c]] = 1.0
    rpy_kept = np.array([asked[i] if c in kept else 0.0 for i, c in enumerate(("roll", "pitch", "yaw"))])
    dropped = [c for i, c in enumerate(("roll", "pitch", "yaw")) if c not in kept and abs(asked[i]) > 1e-9]
    if dropped:
        notes.append(f"{' and '.join(dropped)} not this arm's to choose: ignored (it controls {task.describe()})")
    return pose(xyz, rpy_kept), mask, notes


_POSITION = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])


def _wrist_axis(arm: Arm) -> NDArray[np.float64] | None:
    """Where (x, y, m) the vertical first joint of a planar-wrist arm (task: position + pitch) stands; None for
    other arms."""
    task = arm_task(arm)
    if task.full or "pitch" not in task.components or "yaw" in task.components:
        return None
    return np.array(arm.chain_constants[0][:2, 3])


def _wrapped(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def start_within_limits(arm: Arm, q_measured: ArrayLike) -> NDArray[np.float64]:
    """The measured joints (n,) rad as a plan's start: a joint a hair beyond a limit (a servo pressing on it,
    up to :data:`START_TOLERANCE`, 1 deg; 1 mm on a prismatic joint) starts at the limit; one farther out is a
    PlanningError naming it."""
    q = np.asarray(q_measured, dtype=float)
    beyond = np.maximum(arm.lower - q, q - arm.upper)
    allowed = START_TOLERANCE * arm.per_radian  # (n,): 1 deg, 1 mm on a prismatic joint
    if np.any(beyond > allowed):
        j = int(np.argmax(beyond / arm.per_radian))
        raise PlanningError(
            f"{arm.joint_names[j]} is {fmt_joint(beyond[j], arm.prismatic[j], '.1f')} beyond its limit: "
            f"bring it back within {fmt_joint_range(arm.lower[j], arm.upper[j], arm.prismatic[j], '.1f')} first"
        )
    return np.clip(q, arm.lower, arm.upper)


def goal_joints(
    arm: Arm, goal: NDArray[np.float64], q_seed: NDArray[np.float64], mask: ArrayLike | None, seed: int = 0
) -> IKResult:
    """The joints (an :class:`IKResult`) that put the tool at ``goal`` (4, 4), solved from ``q_seed`` (n,) rad,
    e.g. the measured joints; :class:`PlanningError` naming the closest pose found if IK fails."""
    r = arm.ik(goal, q0=q_seed, mask=mask, seed=seed)
    if not r.success:
        closest = arm.fk(r.q)[:3, 3]
        raise PlanningError(
            f"goal {fmt_xyz_mm(goal[:3, 3])} is not reachable ({r.status.value}): the closest pose found is "
            f"{r.pos_err * 1000:.1f} mm and {math.degrees(r.rot_err):.1f} deg away, at {fmt_xyz_mm(closest)}"
        )
    return r


@dataclass(frozen=True)
class LinePlan(Trajectory):
    """A timed straight line: the :class:`Trajectory`, plus the tool's largest deviation from the line over every
    sample (``deviation`` m, ``rotation_deviation`` rad, by FK) and the unfolds on the way (joint-space stretches
    at a singularity, the tool held on the line; :meth:`~armctl.motion.line_path.Unfold.describe` says each)."""

    deviation: float = 0.0
    rotation_deviation: float = 0.0
    unfolds: tuple[Unfold, ...] = ()

    def notes(self) -> list[str]:
        """What a person should know about the plan, in words (empty for a plain line)."""
        return [u.describe() for u in self.unfolds]


def line_move(
    arm: Arm,
    q_start: ArrayLike,
    goal: ArrayLike,
    *,
    dt: float,
    speed: float = 1.0,
    mask: ArrayLike | None = None,
    duration: float | None = None,
    max_passes: int = 6,
) -> LinePlan:
    """A straight Cartesian line from the tool pose at ``q_start`` to ``goal`` (4, 4), orientation by slerp.

    The joint path is :func:`~armctl.motion.line_path.follow_line`'s: the line sampled finely and followed by IK
    sample by sample (so the arm never flips branch), with a short joint-space *unfold* where a singularity
    breaks that, the tool held within :data:`~armctl.motion.line_path.DEVIATION_LIMIT` of the line. Each stretch
    of line between unfolds is timed by the quintic ``s(τ)`` and each unfold by a joint quintic, at rest where
    they meet; every sample's deviation from the line is measured by FK and reported in the :class:`LinePlan`.
    The duration is the shortest that keeps the joints within their limits (× ``speed``), found by re-timing
    the sampled path; a given ``duration`` stretches all pieces alike. A line that cannot be followed is a
    :class:`PlanningError` with the true reason (a joint limit, the workspace edge, a singularity) and
    :data:`JOINT_PATH_HINT`. ``mask`` as in :func:`armctl.kinematics.ik.solve` (default: full pose with 6+
    joints, position only below).
    """
    q_start = start_within_limits(arm, q_start)
    goal = np.asarray(goal, dtype=float)
    w = default_mask(arm) if mask is None else np.asarray(mask, dtype=float)
    goal_joints(arm, goal, q_start, w)  # a goal out of reach says so, with the closest pose
    line = Line(arm.fk(q_start), goal, w, _wrist_axis(arm) if np.all(w > 0) else None)
    try:
        path = follow_line(arm, line, q_start)
    except LineBreak as stop:
        what = {"joint_limit": "runs into a joint limit", "workspace_edge": "leaves the reachable workspace"}
        raise PlanningError(
            f"the straight line {what.get(stop.reason, 'passes a singularity')} at {stop.s:.0%} of the way, "
            f"{fmt_xyz_mm(stop.position)}: {stop.detail}",
            hint=JOINT_PATH_HINT,
        ) from None
    pieces = _pieces(path)
    shortest = [_time_piece(arm, s, q, dt, speed, None, max_passes) for s, q in pieces]
    total = sum(p.duration for p in shortest)
    if duration is not None:
        if duration < total - 1e-9:
            raise PlanningError(
                f"line move: {duration:.3f} s is too fast for the joint limits (needs about {total:.2f} s)"
            )
        shortest = [
            _time_piece(arm, s, q, dt, speed, p.duration * duration / total, max_passes)
            for (s, q), p in zip(pieces, shortest)
        ]
    t, s_all, q_all = [0.0], [0.0], [q_start]
    for timed in shortest:
        t.extend(t[-1] + timed.t[1:])
        q_all.extend(timed.q[1:])
        s_all.extend(timed.s[1:])
    # (not averaged over JERK_WINDOW as joint moves are: that would take the tool off the line)
    q_arr, s_arr, t_arr = np.array(q_all), np.array(s_all), np.array(t)
    dev = line_deviation(arm, line, s_arr, q_arr)
    plan = LinePlan(
        t_arr,
        q_arr,
        deviation=float(dev[:, 0].max()),
        rotation_deviation=float(dev[:, 1].max()),
        unfolds=tuple(path.unfolds),
    )
    check_workspace(arm, plan)
    return plan


@dataclass(frozen=True)
class _Timed:
    t: NDArray[np.float64]
    q: NDArray[np.float64]
    s: NDArray[np.float64]

    @property
    def duration(self) -> float:
        return float(self.t[-1])


def _pieces(path: LinePath) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """The path split at its unfolds into line stretches and unfolds: (s (m,), q (m, n)) each, consecutive
    pieces sharing their end sample."""
    cuts = sorted({0, len(path.s) - 1, *(i for span in path.spans for i in span)})
    return [(path.s[a : b + 1], path.q[a : b + 1]) for a, b in zip(cuts[:-1], cuts[1:])]


def _time_piece(
    arm: Arm,
    s: NDArray[np.float64],
    q: NDArray[np.float64],
    dt: float,
    speed: float,
    duration: float | None,
    max_passes: int,
) -> _Timed:
    """One piece timed by the quintic from rest to rest over its samples (``s`` (m,) its line parameters, ``q``
    (m, n) its joints: interpolated by arc position along the piece), re-timed until within the limits."""
    # the piece's own parameter: its cumulative joint travel, so an unfold (s held) is timed like a line
    u = np.concatenate([[0.0], np.cumsum(np.max(np.abs(np.diff(q, axis=0)), axis=1))])
    if u[-1] <= 0.0:
        return _Timed(np.array([0.0, MIN_DURATION]), q[[0, -1]], s[[0, -1]])
    u /= u[-1]
    try:
        return _time_piece_optimal(arm, s, q, u, dt, speed, duration)
    except PlanningError as exc:
        if duration is not None and "too fast" in str(exc):
            raise
    # TOPP-RA found no profile for these samples: the quintic over them, re-timed within the limits, still is one
    T = _quintic_duration(arm, q[-1] - q[0], speed) if duration is None else duration
    for _ in range(max_passes):
        t = _ticks(T, dt)
        x = quintic(t / t[-1])
        qt = np.stack([np.interp(x, u, q[:, j]) for j in range(q.shape[1])], axis=1)
        qt[-1] = q[-1]
        timed = _Timed(t, qt, np.interp(x, u, s))
        factor = retime_factor(arm, Trajectory(t, qt).scaled(1.0 / speed))
        if factor <= 1.0:
            return timed
        if duration is not None:
            raise PlanningError(
                f"line move: {duration:.3f} s is too fast for the joint limits (needs about {duration * factor:.2f} s)"
            )
        if factor > _SINGULAR_SLOWDOWN:
            raise PlanningError(
                f"the straight line passes too close to a singularity: the joints would need "
                f"{factor:.0f}× their speed limits",
                hint=JOINT_PATH_HINT,
            )
        T *= factor * 1.05
    raise PlanningError(f"line move: could not time the path within the joint limits in {max_passes} passes")


def _time_piece_optimal(
    arm: Arm,
    s: NDArray[np.float64],
    q: NDArray[np.float64],
    u: NDArray[np.float64],
    dt: float,
    speed: float,
    duration: float | None,
) -> _Timed:
    """One piece timed time-optimally (TOPP-RA, :func:`armctl.motion.timing.timed_samples`) along the spline
    through its samples ``q`` (m, n) at their joint-travel parameters ``u`` (m,) in [0, 1], from rest to rest
    within the joint limits × ``speed``; a ``duration`` stretches that timing uniformly (shorter than it: a
    PlanningError). ``s`` (m,) maps back to the line parameter of every timed sample."""
    keep = np.concatenate([[True], np.diff(u) > 1e-12])
    keep[-1] = True
    if np.count_nonzero(keep) < 2:
        raise PlanningError("the piece is too short to time")
    bounds = (arm.lower, arm.upper)
    path = JointPath.from_samples(q[keep], u[keep], bounds=bounds, error=PlanningError)
    v_max, a_max = arm_limits(arm, speed)
    timing, t, uu, qt = timed_samples(path, v_max, a_max, dt, 0.0, bounds)
    if duration is not None:
        if duration < timing.duration - 1e-9:
            raise PlanningError(
                f"line move: {duration:.3f} s is too fast for the joint limits (needs about {timing.duration:.2f} s)"
            )
        t, uu, qt = sample_timing(path, timing.stretched(duration / timing.duration), dt)
        qt = np.clip(qt, arm.lower, arm.upper)
    qt = np.array(qt, dtype=float)
    qt[-1] = q[-1]
    return _Timed(np.asarray(t, dtype=float), qt, np.interp(uu, u, s))
