"""Following a sequence of tool poses by IK, sample by sample, without changing branch: :func:`track_poses`.

Shared by Cartesian line moves (:func:`armctl.motion.planning.line_move`) and path edits
(:func:`armctl.edit.path_edit.edit_trajectory`). Each sample is seeded by the previous solution (plus, when given,
the step of a reference trajectory); a solution that jumps from that prediction has changed branch or passed a
singularity. Every sample that cannot be followed is reported as a :class:`TrackFailure`. Units: rad, m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.kinematics.ik import IKStatus, default_mask, limit_gradient, null_space_step
from armctl.text import fmt_joint

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = ["track_poses", "TrackFailure", "BRANCH_JUMP"]

# A sample whose IK solution jumps this far (rad) from its prediction has changed branch: no timing fixes that.
BRANCH_JUMP = math.radians(20.0)
_MAX_SECONDARY_STEP = math.radians(0.5)  # rad per sample: the most the limit-avoiding secondary task moves a joint


def _bounded(step: NDArray[np.float64], largest: float, per_radian: NDArray[np.float64]) -> NDArray[np.float64]:
    """``step`` scaled down so no joint moves more than ``largest`` rad (``largest · per_radian`` m for a
    prismatic joint: :attr:`Arm.per_radian`)."""
    peak = float(np.max(np.abs(step) / per_radian)) if step.size else 0.0
    return step if peak <= largest else step * (largest / peak)


@dataclass(frozen=True)
class TrackFailure:
    """One sample :func:`track_poses` could not follow.

    ``status`` is the IK status when the sample was not reached (``pos_err`` m and ``rot_err`` rad: how far the
    best pose found stays from the target, over the masked components); None when IK converged but the solution
    jumped: then ``joint`` (index) moved ``jump`` rad (m if prismatic) from the prediction, more than the
    branch-jump threshold (default :data:`BRANCH_JUMP`; as many mm on a prismatic joint as it is degrees).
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
            f"{arm.joint_names[self.joint]} would jump {fmt_joint(self.jump, arm.prismatic[self.joint], '.0f')} "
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
    branch_jump: float = BRANCH_JUMP,
    pos_tol: float = 1e-6,
    rot_tol: float = 1e-6,
    avoid_limits: float = 0.0,
) -> tuple[NDArray[np.float64], list[TrackFailure]]:
    """Follow tool poses ``targets`` (N, 4, 4) by IK, sample by sample, from joints ``q_start`` (n,) rad.

    Sample k is solved with one search seeded by its prediction: the solution of sample k − 1 (``q_start`` for
    the first), plus — when ``reference`` (N, n) rad, the joints the targets were made from, is given — the
    reference's own step ``reference[k] − reference[k−1]``. A solution more than ``branch_jump`` rad (as many mm
    on a prismatic joint as it is degrees) from the prediction in any joint has jumped branch (or passed a
    singularity) and is refused; the first sample is checked against ``q_start`` only with ``check_first``
    (``q_start`` is then the sample before the targets, not merely a seed). ``retries`` > 0 lets a sample that
    fails its one search try that many random restarts too; a restart's solution is accepted only if it stays within ``branch_jump`` of the prediction, so
    continuity holds either way.

    Returns the joints (N, n) rad and every failing sample (:class:`TrackFailure`, in order). After a failure the
    tracking continues from the best solution found, so one pass reports every failing sample (the sample after
    an unreachable one is not checked for a jump: the path is already broken there); with ``stop_at_first`` it
    stops at the first (the rows from there on are then unset). ``mask`` as in
    :func:`armctl.kinematics.ik.solve` (default: the full pose with 6+ joints, position only below); ``pos_tol`` m and
    ``rot_tol`` rad the IK success thresholds. ``avoid_limits`` > 0 (a gain, at most 1) adds a secondary task to a
    redundant one: each prediction steps that fraction of :func:`~armctl.kinematics.ik.limit_gradient` within the
    null space of the masked task (:func:`~armctl.kinematics.ik.null_space_step`), so the arm drifts away from
    its limits instead of onto them while the tool follows the targets.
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
    limit = branch_jump * arm.per_radian  # (n,): a prismatic joint's as many mm as branch_jump is degrees
    Q = np.empty((len(T), arm.n))
    failures: list[TrackFailure] = []
    continuous = check_first  # whether the previous sample was reached, so a jump from it means something
    for k in range(len(T)):
        predicted = prev if ref is None or k == 0 else prev + (ref[k] - ref[k - 1])
        if avoid_limits > 0.0:
            step = null_space_step(arm.jacobian(prev), w, limit_gradient(arm, prev))
            bounded = _bounded(step, _MAX_SECONDARY_STEP, arm.per_radian)
            predicted = np.clip(predicted + avoid_limits * bounded, arm.lower, arm.upper)
        r = arm.ik(T[k], q0=predicted, mask=w, max_searches=1, pos_tol=pos_tol, rot_tol=rot_tol)
        if not r.success and retries > 0:
            again = arm.ik(
                T[k], q0=predicted, mask=w, max_searches=1 + retries, seed=k, pos_tol=pos_tol, rot_tol=rot_tol
            )
            if again.success and np.all(np.abs(again.q - predicted) <= limit):
                r = again
        jump = np.abs(r.q - predicted)
        if not r.success:
            failures.append(TrackFailure(k, T[k].copy(), r.q, r.status, r.pos_err, r.rot_err))
        elif continuous and np.any(jump > limit):
            j = int(np.argmax(jump / arm.per_radian))
            failures.append(TrackFailure(k, T[k].copy(), r.q, None, joint=j, jump=float(jump[j])))
        continuous = r.success
        if failures and stop_at_first:
            break
        Q[k] = prev = r.q
    return Q, failures
