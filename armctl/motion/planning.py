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
from armctl.kinematics.ik import IKResult, IKStatus, default_mask
from armctl.motion.trajectory import Trajectory, retime_factor
from armctl.text import fmt_xyz_mm
from armctl.transforms import matrix_from_rotvec, pose, rotvec_from_matrix

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = [
    "quintic",
    "joint_move",
    "line_move",
    "solve_goal",
    "relative_goal",
    "start_within_limits",
    "track_poses",
    "TrackFailure",
    "MIN_DURATION",
]

MIN_DURATION = 0.1  # s: no move is planned shorter than this
# A joint measured this far (rad) beyond a limit starts a plan at the limit: a servo braked to a stop at a limit
# overshoots it a little (the twin: 0.3 deg after a stream clamped there). Farther out, something is wrong.
START_TOLERANCE = math.radians(1.0)
# A line sample whose IK solution jumps this far (rad) from the previous one has changed branch: no timing fixes that.
_BRANCH_JUMP = math.radians(20.0)
# A line whose joints need this many times their speed limits is hugging a singularity: refuse rather than crawl.
_SINGULAR_SLOWDOWN = 50.0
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


def _ticks(duration: float, dt: float) -> NDArray[np.float64]:
    steps = max(1, int(math.ceil(duration / dt - 1e-9)))
    return np.arange(steps + 1) * dt


def joint_move(
    arm: Arm, q_start: ArrayLike, q_goal: ArrayLike, *, dt: float, speed: float = 1.0, duration: float | None = None
) -> Trajectory:
    """A synchronised quintic move from ``q_start`` to ``q_goal`` (n,) rad, sampled every ``dt`` s.

    The duration defaults to the shortest that keeps every joint within its speed and acceleration limits
    scaled by ``speed`` (0 < speed ≤ 1 slows it down); a given ``duration`` must respect them too.
    """
    q_start, q_goal = start_within_limits(arm, q_start), np.asarray(q_goal, dtype=float)
    if not np.all(arm.within_limits(q_goal)):
        raise PlanningError("joint move: the goal is outside the joint limits")
    shortest = _quintic_duration(arm, q_goal - q_start, speed)
    if duration is not None and duration < shortest - 1e-9:
        raise PlanningError(
            f"joint move: {duration:.3f} s is too fast for the joint limits (shortest {shortest:.3f} s)"
        )
    T = shortest if duration is None else duration
    t = _ticks(T, dt)
    s = quintic(t / t[-1])
    return Trajectory(t, q_start + s[:, None] * (q_goal - q_start))


def relative_goal(
    arm: Arm, current: NDArray[np.float64], translation: ArrayLike, rotation_rpy: ArrayLike, frame: str = "base"
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The goal pose (4, 4) and task mask of a relative move from the tool pose ``current`` (4, 4).

    ``translation`` (3,) m and ``rotation_rpy`` (3,) rad are along/about the base axes (``frame="base"``,
    turning about the tool point) or the tool's own (``frame="tool"``). The mask is the arm's default
    (:func:`armctl.kinematics.ik.default_mask`), or the whole pose when an arm with fewer than 6 joints is asked to turn.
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
    mask = default_mask(arm)
    if np.any(rotation_rpy != 0.0) and arm.n < 6:
        mask = np.ones(6)  # asked to turn: the whole pose, reached where the arm can
    return goal, mask


def start_within_limits(arm: Arm, q_measured: ArrayLike) -> NDArray[np.float64]:
    """The measured joints (n,) rad as a plan's start: a joint a hair beyond a limit (a servo pressing on it,
    up to :data:`START_TOLERANCE`) starts at the limit; one farther out is a PlanningError naming it."""
    q = np.asarray(q_measured, dtype=float)
    beyond = np.maximum(arm.lower - q, q - arm.upper)
    if np.any(beyond > START_TOLERANCE):
        j = int(np.argmax(beyond))
        raise PlanningError(
            f"{arm.joint_names[j]} is {math.degrees(beyond[j]):.1f} deg beyond its limit: "
            f"bring it back within [{math.degrees(arm.lower[j]):.1f}, "
            f"{math.degrees(arm.upper[j]):.1f}] deg first"
        )
    return np.clip(q, arm.lower, arm.upper)


def solve_goal(
    arm: Arm, goal: NDArray[np.float64], q_seed: NDArray[np.float64], mask: ArrayLike | None, seed: int = 0
) -> IKResult:
    """IK for a move's goal from the measured joints; :class:`PlanningError` (with the closest point) if it fails."""
    r = arm.ik(goal, q0=q_seed, mask=mask, seed=seed)
    if not r.success:
        closest = arm.fk(r.q)[:3, 3]
        raise PlanningError(
            f"goal {fmt_xyz_mm(goal[:3, 3])} is not reachable ({r.status.value}): the closest pose found is "
            f"{r.pos_err * 1000:.1f} mm and {math.degrees(r.rot_err):.1f} deg away, at {fmt_xyz_mm(closest)}"
        )
    return r


def line_move(
    arm: Arm,
    q_start: ArrayLike,
    goal: ArrayLike,
    *,
    dt: float,
    speed: float = 1.0,
    mask: ArrayLike | None = None,
    duration: float | None = None,
    max_passes: int = 5,
) -> Trajectory:
    """A straight Cartesian line from the tool pose at ``q_start`` to ``goal`` (4, 4), orientation by slerp.

    The tool follows ``p(s) = p0 + s·(p1 − p0)``, ``R(s) = R0·exp(s·log(R0ᵀR1))`` with the quintic ``s(τ)``;
    IK solves every sample seeded by the previous one (so the arm never flips branch); a sample that fails, or
    whose joints jump from the previous one, stops the plan (the workspace edge, or a singularity). The duration is the shortest that keeps the joints within their limits (× ``speed``), found by
    re-timing the sampled path. ``mask`` as in :func:`armctl.kinematics.ik.solve` (default: full pose with 6+ joints,
    position only below).
    """
    q_start = start_within_limits(arm, q_start)
    goal = np.asarray(goal, dtype=float)
    w = default_mask(arm) if mask is None else np.asarray(mask, dtype=float)
    start_pose = arm.fk(q_start)
    goal_q = solve_goal(arm, goal, q_start, w).q
    p0, p1 = start_pose[:3, 3], goal[:3, 3]
    R0 = start_pose[:3, :3]
    rotation = rotvec_from_matrix(R0.T @ goal[:3, :3]) if np.any(w[3:] > 0) else np.zeros(3)
    T = _quintic_duration(arm, goal_q - q_start, speed) if duration is None else duration
    for _ in range(max_passes):
        t = _ticks(T, dt)
        s = quintic(t / t[-1])
        targets = np.broadcast_to(np.eye(4), (len(t) - 1, 4, 4)).copy()
        for k in range(1, len(t)):
            targets[k - 1, :3, :3] = R0 @ matrix_from_rotvec(s[k] * rotation)
            targets[k - 1, :3, 3] = p0 + s[k] * (p1 - p0)
        solved, failures = track_poses(arm, targets, q_start, w, stop_at_first=True)
        if failures:
            f, k = failures[0], failures[0].index + 1
            if f.status is not None:
                raise PlanningError(
                    f"the straight line leaves the reachable workspace at {s[k]:.0%} of the way, "
                    f"{fmt_xyz_mm(f.target[:3, 3])} ({f.status.value}); try --path joint"
                )
            assert f.joint is not None
            raise PlanningError(
                f"the straight line passes a singularity at {s[k]:.0%} of the way: "
                f"{arm.joint_names[f.joint]} would jump {math.degrees(f.jump):.0f} deg; "
                "try --path joint"
            )
        plan = Trajectory(t, np.vstack([q_start[None], solved]))
        factor = retime_factor(arm, plan.scaled(1.0 / speed))
        if factor <= 1.0:
            return plan
        if duration is not None:
            raise PlanningError(
                f"line move: {duration:.3f} s is too fast for the joint limits (needs about {duration * factor:.2f} s)"
            )
        if factor > _SINGULAR_SLOWDOWN:
            raise PlanningError(
                f"the straight line passes too close to a singularity: the joints would need "
                f"{factor:.0f}× their speed limits; try --path joint"
            )
        T *= factor * 1.05
    raise PlanningError(f"line move: could not time the path within the joint limits in {max_passes} passes")


# ------------------------------------------------------------------------------------- path tracking by IK


@dataclass(frozen=True)
class TrackFailure:
    """One sample :func:`track_poses` could not follow.

    ``status`` is the IK status when the sample was not reached (``pos_err`` m and ``rot_err`` rad: how far the
    best pose found stays from the target, over the masked components); None when IK converged but the solution
    jumped: then ``joint`` (index) moved ``jump`` rad from the prediction, more than the branch-jump threshold.
    ``q`` (n,) rad is the best solution found (tracking continued from it); ``target`` the (4, 4) goal.
    """

    index: int
    target: NDArray[np.float64]
    q: NDArray[np.float64]
    status: IKStatus | None
    pos_err: float = 0.0
    rot_err: float = 0.0
    joint: int | None = None
    jump: float = 0.0

    @property
    def kind(self) -> str:
        """``"unreachable"`` or ``"branch_jump"``."""
        return "unreachable" if self.status is not None else "branch_jump"

    def reason(self, arm: Arm) -> str:
        """Why, in words: degrees and millimetres."""
        if self.status is not None:
            away = f"{self.pos_err * 1000:.1f} mm"
            if self.rot_err > 0.0:
                away += f" and {math.degrees(self.rot_err):.1f} deg"
            return f"not reachable ({self.status.value}), the closest pose found is {away} away"
        assert self.joint is not None
        return (
            f"{arm.joint_names[self.joint]} would jump {math.degrees(self.jump):.0f} deg "
            f"(a branch change or a singularity)"
        )


def track_poses(
    arm: Arm,
    targets: ArrayLike,
    q_start: ArrayLike,
    mask: ArrayLike | None = None,
    *,
    reference: ArrayLike | None = None,
    retries: int = 0,
    stop_at_first: bool = False,
    check_first: bool = True,
    branch_jump: float = _BRANCH_JUMP,
    pos_tol: float = 1e-6,
    rot_tol: float = 1e-6,
) -> tuple[NDArray[np.float64], list[TrackFailure]]:
    """Follow tool poses ``targets`` (N, 4, 4) by IK, sample by sample, from joints ``q_start`` (n,) rad.

    Sample k is solved with one search seeded by its prediction: the solution of sample k − 1 (``q_start`` for
    the first), plus — when ``reference`` (N, n) rad, the joints the targets were made from, is given — the
    reference's own step ``reference[k] − reference[k−1]``. A solution more than ``branch_jump`` rad from the
    prediction in any joint has jumped branch (or passed a singularity) and is refused; the first sample is
    checked against ``q_start`` only with ``check_first`` (``q_start`` is then the sample before the targets,
    not merely a seed). ``retries`` > 0 lets a sample that fails its one search try that many random restarts
    too; a restart's solution is accepted only if it stays within ``branch_jump`` of the prediction, so
    continuity holds either way.

    Returns the joints (N, n) rad and every failing sample (:class:`TrackFailure`, in order). After a failure the
    tracking continues from the best solution found, so one pass reports every failing sample (the sample after
    an unreachable one is not checked for a jump: the path is already broken there); with ``stop_at_first`` it
    stops at the first (the rows from there on are then unset). ``mask`` as in
    :func:`armctl.kinematics.ik.solve` (default: the full pose with 6+ joints, position only below); ``pos_tol`` m and
    ``rot_tol`` rad the IK success thresholds.
    """
    T = np.asarray(targets, dtype=float)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ValueError(f"targets must have shape (N, 4, 4), got {T.shape}")
    prev = np.array(q_start, dtype=float)
    if prev.shape != (arm.n,):
        raise ValueError(f"q_start must have shape ({arm.n},), got {prev.shape}")
    ref = None if reference is None else np.asarray(reference, dtype=float)
    if ref is not None and ref.shape != (len(T), arm.n):
        raise ValueError(f"reference must have shape ({len(T)}, {arm.n}), got {ref.shape}")
    w = default_mask(arm) if mask is None else np.asarray(mask, dtype=float)
    Q = np.empty((len(T), arm.n))
    failures: list[TrackFailure] = []
    continuous = check_first  # whether the previous sample was reached, so a jump from it means something
    for k in range(len(T)):
        predicted = prev if ref is None or k == 0 else prev + (ref[k] - ref[k - 1])
        r = arm.ik(T[k], q0=predicted, mask=w, max_searches=1, pos_tol=pos_tol, rot_tol=rot_tol)
        if not r.success and retries > 0:
            again = arm.ik(
                T[k], q0=predicted, mask=w, max_searches=1 + retries, seed=k, pos_tol=pos_tol, rot_tol=rot_tol
            )
            if again.success and np.max(np.abs(again.q - predicted)) <= branch_jump:
                r = again
        jump = np.abs(r.q - predicted)
        if not r.success:
            failures.append(TrackFailure(k, T[k].copy(), r.q, r.status, r.pos_err, r.rot_err))
        elif continuous and np.any(jump > branch_jump):
            j = int(np.argmax(jump))
            failures.append(TrackFailure(k, T[k].copy(), r.q, None, joint=j, jump=float(jump[j])))
        continuous = r.success
        if failures and stop_at_first:
            break
        Q[k] = prev = r.q
    return Q, failures
