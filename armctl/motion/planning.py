"""Motion planning: joint-space and Cartesian straight-line moves, time-parametrised within the joint limits.

Every plan is computed in full and checked before anything moves; a goal that cannot be reached within the
limits raises :class:`~armctl.errors.PlanningError` saying why. Plans are sampled at the control period ``dt``.
Units: rad, m, s.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.errors import PlanningError
from armctl.kinematics.ik import IKResult, default_mask
from armctl.motion.timing import arm_limits, joint_line, time_optimal
from armctl.motion.tracking import track_poses
from armctl.motion.trajectory import Trajectory, retime_factor
from armctl.text import fmt_xyz_mm
from armctl.transforms import matrix_from_rotvec, pose, rotvec_from_matrix

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = [
    "quintic",
    "joint_move",
    "line_move",
    "goal_joints",
    "relative_goal",
    "start_within_limits",
    "jerk_bounded",
    "MIN_DURATION",
    "JERK_WINDOW",
    "START_TOLERANCE",
    "JOINT_PATH_HINT",
]

MIN_DURATION = 0.1  # s: no move is planned shorter than this
# Time-optimal plans switch acceleration at once (infinite jerk); servos answer a step in acceleration with an
# overshoot, and a replay of the recording of such a move overshoots again (sim-bus: 1.4 deg after a teleop step).
# Plans are therefore averaged over this window (s) (jerk_bounded): jerk ≤ 2·a_max/JERK_WINDOW, 30 ms longer.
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
    :data:`MIN_DURATION`; a given ``duration`` must respect them too (it stretches the profile uniformly).
    """
    q_start, q_goal = start_within_limits(arm, q_start), np.asarray(q_goal, dtype=float)
    if not np.all(arm.within_limits(q_goal)):
        raise PlanningError("joint move: the goal is outside the joint limits")
    # ---- timing (armctl.motion.timing): the time-optimal synchronised move along the straight joint line ----
    v_max, a_max = arm_limits(arm, speed)
    plan = joint_line(q_start, q_goal, v_max, a_max, dt=dt, duration=duration, min_duration=MIN_DURATION)
    return plan if duration is not None else jerk_bounded(plan, dt)
    # ---- end of timing ----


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

    The tool follows ``p(s) = p0 + s·(p1 − p0)``, ``R(s) = R0·exp(s·log(R0ᵀR1))``, sampled at the quintic ``s(τ)``;
    :func:`~armctl.motion.tracking.track_poses` solves every sample seeded by the previous one (so the arm never
    flips branch); a sample that fails, or whose joints jump from the previous one, stops the plan (the workspace
    edge, or a singularity: a :class:`PlanningError` with :data:`JOINT_PATH_HINT`). The samples are then timed
    time-optimally within the joint limits (× ``speed``) by :func:`armctl.motion.timing.time_optimal` (TOPP-RA
    along the spline through them), at least :data:`MIN_DURATION`, or stretched to a given ``duration``. ``mask`` as in
    :func:`armctl.kinematics.ik.solve` (default: full pose with 6+ joints, position only below).
    """
    q_start = start_within_limits(arm, q_start)
    goal = np.asarray(goal, dtype=float)
    w = default_mask(arm) if mask is None else np.asarray(mask, dtype=float)
    start_pose = arm.fk(q_start)
    goal_q = goal_joints(arm, goal, q_start, w).q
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
                    f"{fmt_xyz_mm(f.target[:3, 3])} ({f.status.value})",
                    hint=JOINT_PATH_HINT,
                )
            assert f.joint is not None
            raise PlanningError(
                f"the straight line passes a singularity at {s[k]:.0%} of the way: "
                f"{arm.joint_names[f.joint]} would jump {math.degrees(f.jump):.0f} deg",
                hint=JOINT_PATH_HINT,
            )
        plan = Trajectory(t, np.vstack([q_start[None], solved]))
        factor = retime_factor(arm, plan.scaled(1.0 / speed))
        if factor > _SINGULAR_SLOWDOWN:
            raise PlanningError(
                f"the straight line passes too close to a singularity: the joints would need "
                f"{factor:.0f}× their speed limits",
                hint=JOINT_PATH_HINT,
            )
        if factor <= 1.0 or duration is not None:
            break  # sampled at least as densely in time as the limits will let it play
        T *= factor * 1.05
    # ---- timing (armctl.motion.timing): the sampled line timed time-optimally along its own samples ----
    v_max, a_max = arm_limits(arm, speed)
    try:
        timed = time_optimal(
            plan.q,
            v_max,
            a_max,
            dt=dt,
            s=s,
            bounds=(arm.lower, arm.upper),
            duration=duration,
            min_duration=MIN_DURATION,
        )
        return timed if duration is not None else jerk_bounded(timed, dt)
    except PlanningError as exc:
        if factor <= 1.0 and "too fast" not in str(exc):
            return plan  # TOPP-RA found no profile for these samples: the quintic, within the limits, still is one
        raise PlanningError(f"line move: {exc}", hint=exc.hint) from None
    # ---- end of timing ----
