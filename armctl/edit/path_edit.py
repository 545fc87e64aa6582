"""Edit a joint trajectory by deforming its tool path: FK → deform → IK sample by sample → validate.

The pipeline of :func:`edit_trajectory`:

1. the tool path of the trajectory, :func:`tool_poses` (batched FK, (N, 4, 4));
2. an *edit* maps those poses (and the sample times) to new target poses — see the adapters below;
3. :func:`armctl.motion.tracking.track_poses` re-solves IK sample by sample, each seeded by the previous solution
   plus the original trajectory's own joint step, refusing branch jumps (more than
   :data:`~armctl.motion.tracking.BRANCH_JUMP`, 20 deg) between consecutive samples (the first sample is seeded
   by the original's first, not checked against it); every sample that cannot be followed is collected, and any
   failure raises :class:`~armctl.errors.UnreachableError` (a :class:`~armctl.errors.PlanningError`) listing
   them — nothing is returned, so nothing gets written;
4. the replay validation: :func:`~armctl.motion.trajectory.check_limits` (speeds and accelerations) and a
   dry run of the :class:`~armctl.motion.gate.SafetyGate` (:func:`gate_dry_run`): streamed as
   :meth:`armctl.motion.controller.Controller.follow` would stream it, the gate must pass every command unchanged,
   or the replayed path would not be the edited one. A result that fails either is re-timed locally
   (:func:`armctl.motion.retiming.retime_measured`: smoothed within the measurement's noise, slowed only where
   too fast) — without being asked when that makes it at most
   :data:`~armctl.motion.conditioning.AUTO_RETIME` times longer, with ``retime=True`` by whatever it needs;
   otherwise it is refused, the error naming the factor ``retime=True`` applies (the same computation).
   A *measured* input (one the gate would not pass unchanged: a recording) is judged as replay will judge it,
   by :func:`~armctl.motion.conditioning.condition`: the result keeps its timing when replay would play it no
   longer than the input (the edit made nothing faster; replay re-times what the recording itself needs), and
   it is refused only for what the edit adds: more than :data:`~armctl.motion.conditioning.AUTO_RETIME` times
   as long as replay plays the input.

An *edit* is any callable ``edit(poses (N, 4, 4), times (N,) s, orientation) -> poses (N, 4, 4)``:

* :func:`deformation_edit` — a deformation of space (:class:`~armctl.deform.Lattice`, ``HierarchicalFFD``,
  ``Taper``, ``compose(...)``, ...) through :func:`~armctl.deform.deform_poses`;
* :func:`moving_edit` — a time-varying one (:class:`~armctl.deform.MovingLattice`), sample n deformed by the
  deformation in force at ``times[n] − times[0]`` (time from the trajectory's first sample, as recorded; a
  later re-timing does not move the deformation);
* :func:`warp_edit` — the index-based :func:`~armctl.deform.attenuated_warp` (orientations are kept whatever
  ``orientation`` says: an index-based warp defines no rotation);
* :func:`taper_edit`, :func:`twist_edit` — Barr's taper and twist about a vertical axis through the path;
* :func:`sequence` — edits one after the other. :func:`as_edit` turns a deformation object into an edit, and
  the deformation files of :mod:`armctl.edit.deformation_file` are edits already.

``orientation="rotate"`` turns each tool pose with the rotation of the deformation's Jacobian at the tool point
(the tool turns the way the space around it turned); ``"keep"`` leaves every tool orientation as recorded.
**Arms with fewer than 6 joints** are solved position-only by default (:func:`armctl.kinematics.ik.default_mask`): their
tool orientation cannot be imposed, so ``orientation`` has no effect there — the orientation that results is
whatever the arm reaches nearest the original joints. Pass ``mask`` to choose otherwise.

SI units: m, rad, s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.deform import Taper, Twist, attenuated_warp_poses, deform_poses
from armctl.deform.base import Deformation, TimeVaryingDeformation, as_float, as_int
from armctl.errors import DeformError, PlanningError, TrajectoryError, UnreachableError
from armctl.kinematics.ik import default_mask
from armctl.motion.conditioning import AUTO_RETIME, condition
from armctl.motion.gate import SafetyGate
from armctl.motion.retiming import retime_measured
from armctl.motion.tracking import TrackFailure, track_poses
from armctl.motion.trajectory import RETIME_HINT, Trajectory, check_limits
from armctl.text import fmt_joint, fmt_xyz_mm
from armctl.transforms import rotvec_from_matrix

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = [
    "Edit",
    "EditResult",
    "tool_poses",
    "edit_trajectory",
    "gate_dry_run",
    "control_period",
    "deformation_edit",
    "moving_edit",
    "warp_edit",
    "taper_edit",
    "twist_edit",
    "sequence",
    "as_edit",
]

Edit = Callable[[NDArray[np.float64], NDArray[np.float64], str], NDArray[np.float64]]

# IK success thresholds for re-solved samples (m, rad): well below anything a servo resolves.
_POS_TOL, _ROT_TOL = 1e-8, 1e-8
# A sample that fails its one warm-started IK search may try this many random restarts (kept only if continuous).
_RETRIES = 4
# The gate may change a command by this much (rad) and still count as passing it unchanged (rounding).
_GATE_TOLERANCE = 1e-9
# A locally re-timed trajectory the gate would still limit (it should not: the timing is checked as the gate sees
# a stream) is slowed uniformly by this factor, at most this many times.
_GATE_SLOWDOWN, _GATE_PASSES = 1.02, 25
# An edit of a measured file keeps its timing while replay would play it no longer than the file, within this
# fraction of its duration (or one control period): rounding of the re-timing, not a change anyone measures.
_SAME_TIMING = 1e-3
# Failing samples listed by name in an UnreachableError message.
_LISTED = 5


@dataclass(frozen=True)
class EditResult:
    """The outcome of :func:`edit_trajectory`.

    ``trajectory``: the new joint trajectory (the original times, or re-timed: ``retime_factor`` × longer, where
    ``retime_summary`` says, e.g. ``"2.0 % slower (3.06 s → 3.12 s): 1.30× at 1.20–1.40 s"``); ``path``: the
    edited joints at the original times (before any re-timing).
    ``original_poses``, ``target_poses``, ``achieved_poses`` (N, 4, 4): the tool before, as asked, and as the
    solution reaches it (FK). ``max_change_m``: the largest tool displacement, achieved vs original, at sample
    ``max_change_index``, time ``max_change_time`` s (of ``trajectory``). ``max_residual_m``: the largest
    position error achieved vs target; ``max_rotation_residual_rad`` the largest orientation error, or None when
    the IK mask leaves the orientation free.
    """

    trajectory: Trajectory
    original_poses: NDArray[np.float64]
    target_poses: NDArray[np.float64]
    achieved_poses: NDArray[np.float64]
    max_change_m: float
    max_change_index: int
    max_change_time: float
    max_residual_m: float
    max_rotation_residual_rad: float | None
    retime_factor: float = 1.0
    retime_summary: str = ""
    path: Trajectory | None = None

    @property
    def changes_m(self) -> NDArray[np.float64]:
        """Tool displacement per sample (N,) m, achieved vs original."""
        return np.linalg.norm(self.achieved_poses[:, :3, 3] - self.original_poses[:, :3, 3], axis=1)


# ------------------------------------------------------------------------------------------------ edits


def tool_poses(arm: Arm, trajectory: Trajectory) -> NDArray[np.float64]:
    """The tool pose at every sample, (N, 4, 4) (batched FK)."""
    return arm.fk(np.asarray(trajectory.q, dtype=float).reshape(len(trajectory), arm.n))


def deformation_edit(deformation: Deformation) -> Edit:
    """An edit applying a deformation of space (``apply`` and ``jacobian``) to the tool poses."""

    def edit(poses: NDArray[np.float64], times: NDArray[np.float64], orientation: str) -> NDArray[np.float64]:
        return deform_poses(poses, deformation, orientation)

    return edit


def moving_edit(moving: TimeVaryingDeformation) -> Edit:
    """An edit applying a time-varying deformation (``at(t)``): sample n sees it at ``times[n] − times[0]`` s."""

    def edit(poses: NDArray[np.float64], times: NDArray[np.float64], orientation: str) -> NDArray[np.float64]:
        t = np.asarray(times, dtype=float)
        return deform_poses(poses, moving, orientation, times=t - t[0])

    return edit


def warp_edit(index: int, delta: ArrayLike, neighbours: int = 10, falloff: float = 0.0) -> Edit:
    """An edit dragging sample ``index`` by ``delta`` (3,) m, the ``neighbours`` samples on each side following
    with :func:`~armctl.deform.attenuation` of shape ``falloff``. Orientations are kept (either ``orientation``)."""
    i, n, k = as_int(index, "index", 0), as_int(neighbours, "neighbours", 0), as_float(falloff, "falloff")
    d = np.array(delta, dtype=float)

    def edit(poses: NDArray[np.float64], times: NDArray[np.float64], orientation: str) -> NDArray[np.float64]:
        return attenuated_warp_poses(poses, i, d, n, k)

    return edit


def _path_axis(poses: NDArray[np.float64]) -> tuple[NDArray[np.float64], float, float]:
    """A frame (4, 4) at (centroid x, centroid y, lowest z) of the tool path, base axes; lowest and highest z."""
    p = np.asarray(poses, dtype=float)[:, :3, 3]
    frame = np.eye(4)
    frame[:3, 3] = (*p[:, :2].mean(axis=0), p[:, 2].min())
    return frame, float(p[:, 2].min()), float(p[:, 2].max())


def taper_edit(factor: float) -> Edit:
    """Taper about the vertical axis through the path's centroid: x, y about the axis scaled from 1 at the
    path's lowest point to ``factor`` at its highest, linearly in z (the path needs some height)."""
    f = as_float(factor, "factor")

    def edit(poses: NDArray[np.float64], times: NDArray[np.float64], orientation: str) -> NDArray[np.float64]:
        frame, z0, z1 = _path_axis(poses)
        if not z1 - z0 > 1e-6:
            raise DeformError("a taper needs a path with some height (it runs from the lowest point to the highest)")
        return deform_poses(poses, Taper(0.0, z1 - z0, f, frame=frame), orientation)

    return edit


def twist_edit(rate: float) -> Edit:
    """Twist about the vertical axis through the path's centroid: a point ``h`` m above the path's lowest point
    turns by ``rate·h`` rad about the axis (``rate`` in rad/m)."""
    k = as_float(rate, "rate")

    def edit(poses: NDArray[np.float64], times: NDArray[np.float64], orientation: str) -> NDArray[np.float64]:
        frame, _, _ = _path_axis(poses)
        return deform_poses(poses, Twist(k, frame=frame), orientation)

    return edit


def sequence(*edits: object) -> Edit:
    """The edits applied one after the other, the first one first (each sees the poses the previous made)."""
    steps = [as_edit(e) for e in edits]

    def edit(poses: NDArray[np.float64], times: NDArray[np.float64], orientation: str) -> NDArray[np.float64]:
        for step in steps:
            poses = _checked(step(poses, times, orientation), len(poses))
        return poses

    return edit


def as_edit(edit: object) -> Edit:
    """An edit from a time-varying deformation (``at``), a deformation (``apply`` + ``jacobian``) or an edit."""
    if callable(getattr(edit, "at", None)):
        return moving_edit(cast(TimeVaryingDeformation, edit))
    if callable(getattr(edit, "apply", None)) and callable(getattr(edit, "jacobian", None)):
        return deformation_edit(cast(Deformation, edit))
    if callable(edit):
        return edit
    raise TypeError(f"not an edit, a deformation or a time-varying deformation: {edit!r}")


def _checked(poses: object, count: int) -> NDArray[np.float64]:
    P = np.asarray(poses, dtype=float)
    if P.shape != (count, 4, 4) or not np.all(np.isfinite(P)):
        raise DeformError(f"an edit must return {count} finite (4, 4) poses, got shape {P.shape}")
    return P


# ------------------------------------------------------------------------------------------- validation


def control_period(trajectory: Trajectory) -> float:
    """The trajectory's control period (s): its median sample spacing (0.01 s for one sample)."""
    return float(np.median(np.diff(trajectory.t))) if len(trajectory) > 1 else 0.01


def gate_dry_run(
    arm: Arm, trajectory: Trajectory, *, dt: float | None = None, source: str = "trajectory", tolerance: float = 0.0
) -> None:
    """Stream ``trajectory`` through a fresh :class:`SafetyGate` at period ``dt`` s (default
    :func:`control_period`) from rest at its first sample, exactly as a replay does (and hold its last sample,
    as the replay's settling does); PlanningError naming the first time and joint where the gate would change
    the command by more than ``tolerance`` rad (default: only rounding) (so the arm would leave the path), with :data:`~armctl.motion.trajectory.RETIME_HINT`."""
    period = control_period(trajectory) if dt is None else float(dt)
    gate = SafetyGate(arm, period)
    gate.reset(trajectory.q[0])
    t0 = float(trajectory.t[0])
    steps = max(1, int(math.ceil(trajectory.duration / period - 1e-9)))
    # every sample as follow() streams it, then one tick of its settle (holding the last sample: passed
    # unchanged, the gate is at rest there and stays so)
    for k in range(1, steps + 2):
        q, _ = trajectory.sample(t0 + k * period)
        sent = gate(q).q
        off = np.abs(sent - q)
        if off.max() > max(_GATE_TOLERANCE, tolerance):
            j = int(np.argmax(off))
            t = t0 + k * period
            i = int(np.argmin(np.abs(trajectory.t - t)))
            raise PlanningError(
                f"{source}: the safety gate would limit {arm.joint_names[j]} at t = {t:.3f} s "
                f"(near sample {i}): commanded {fmt_joint(q[j], arm.prismatic[j], '.3f')}, sent "
                f"{fmt_joint(sent[j], arm.prismatic[j], '.3f')} (too abrupt for its speed and acceleration "
                f"limits)",
                hint=RETIME_HINT,
            )


def _as_written(trajectory: Trajectory) -> Trajectory:
    """Times rounded to the µs a trajectory file holds, so what is checked is what gets written."""
    t = np.round(trajectory.t, 6)
    return Trajectory(t, trajectory.q, trajectory.gripper) if np.all(np.diff(t) > 0) else trajectory


def _unreachable(arm: Arm, trajectory: Trajectory, failures: list[TrackFailure]) -> UnreachableError:
    listed = "; ".join(
        f"sample {f.index} at t = {trajectory.t[f.index]:.3f} s, {fmt_xyz_mm(f.target[:3, 3])}: {f.reason(arm)}"
        for f in failures[:_LISTED]
    )
    more = f"; and {len(failures) - _LISTED} more" if len(failures) > _LISTED else ""
    return UnreachableError(
        f"the arm cannot follow the edited path at {len(failures)} of {len(trajectory)} samples: {listed}{more}",
        failures,
    )


def edit_trajectory(
    arm: Arm,
    trajectory: Trajectory,
    edit: object,
    *,
    orientation: str = "rotate",
    mask: ArrayLike | None = None,
    retime: bool = False,
    dt: float | None = None,
    source: str = "edited trajectory",
) -> EditResult:
    """Deform the tool path of ``trajectory`` with ``edit`` and re-solve it into a new joint trajectory.

    ``edit``: an edit callable or a deformation object (see the module docstring, :func:`as_edit`).
    ``orientation``: "rotate" or "keep" (no effect where the mask leaves the orientation free: arms with fewer
    than 6 joints by default). ``mask``: IK task weights (default :func:`armctl.kinematics.ik.default_mask`). ``retime``:
    slow a result that is too fast for the joint limits (or that the gate would limit) instead of refusing it.
    ``dt``: the control period the result will be replayed at (default: the trajectory's sample spacing).

    Raises :class:`~armctl.errors.UnreachableError` listing every sample the arm cannot follow, or
    :class:`~armctl.errors.PlanningError` when the result is too fast (without ``retime``: its hint is
    :data:`~armctl.motion.trajectory.RETIME_HINT`) or the safety gate would change it. The gripper column, if
    any, is carried over unchanged.
    """
    if orientation not in ("rotate", "keep"):
        raise ValueError(f"orientation must be 'rotate' or 'keep', got {orientation!r}")
    period = control_period(trajectory) if dt is None else float(dt)
    w = default_mask(arm) if mask is None else np.asarray(mask, dtype=float)
    original = tool_poses(arm, trajectory)
    targets = _checked(as_edit(edit)(original.copy(), trajectory.t.copy(), orientation), len(trajectory))
    Q, failures = track_poses(
        arm,
        targets,
        trajectory.q[0],
        w,
        reference=trajectory.q,
        retries=_RETRIES,
        check_first=False,
        pos_tol=_POS_TOL,
        rot_tol=_ROT_TOL,
    )
    if failures:
        raise _unreachable(arm, trajectory, failures)
    result = edited = Trajectory(trajectory.t, Q, trajectory.gripper)
    summary, new_time = "", (lambda t: t)
    # one rule, replay's: a measured input (one the gate would not pass unchanged: replay conditions it,
    # armctl.motion.conditioning) keeps its timing when replay would play the result no slower than it plays
    # the input — an edit that makes nothing faster leaves replay's re-timing to replay, as for the input itself
    # (and what the edit adds to replay's re-timing is what it is refused for: the input's own is replay's)
    measured = not _replays_unchanged(arm, trajectory, period, source)
    base = _replay_duration(arm, trajectory, period, source) if measured else trajectory.duration
    keep = measured and _replay_duration(arm, result, period, source) <= base + max(
        period, _SAME_TIMING * trajectory.duration
    )
    if not keep and not _replays_unchanged(arm, result, period, source):
        result, summary, new_time = _retimed(arm, result, period, source)
        factor = result.duration / trajectory.duration if trajectory.duration > 0 else 1.0
        own = result.duration / base if 0 < base < math.inf else factor
        if own > AUTO_RETIME and not retime:
            raise PlanningError(
                f"{source}: too fast for the joint limits: re-timing would slow it {factor:.2f}× ({summary})",
                hint=RETIME_HINT,
            )

    achieved = arm.fk(Q)
    change = np.linalg.norm(achieved[:, :3, 3] - original[:, :3, 3], axis=1)
    residual = np.linalg.norm(achieved[:, :3, 3] - targets[:, :3, 3], axis=1)
    rot_residual = None
    if np.any(w[3:] > 0):
        R_err = targets[:, :3, :3] @ np.swapaxes(achieved[:, :3, :3], -1, -2)
        rot_residual = float(np.max(np.linalg.norm(rotvec_from_matrix(R_err), axis=-1)))
    i = int(np.argmax(change))
    factor = result.duration / trajectory.duration if trajectory.duration > 0 else 1.0
    return EditResult(
        result,
        original,
        targets,
        achieved,
        float(change[i]),
        i,
        float(new_time(trajectory.t[i])),
        float(residual.max()),
        rot_residual,
        float(factor),
        summary,
        edited,
    )


def _replay_duration(arm: Arm, trajectory: Trajectory, dt: float, source: str) -> float:
    """How long (s) replay plays ``trajectory`` at period ``dt`` s: its duration as
    :func:`~armctl.motion.conditioning.condition` times it (re-timed by whatever it needs; infinite when replay
    would refuse it)."""
    try:
        return condition(arm, trajectory, retime=True, dt=dt, source=source).trajectory.duration
    except TrajectoryError:
        return math.inf


def _replays_unchanged(arm: Arm, trajectory: Trajectory, dt: float, source: str) -> bool:
    """Whether ``trajectory`` is within the speed and acceleration limits and the gate passes it unchanged."""
    try:
        check_limits(arm, trajectory, source=source)
        gate_dry_run(arm, trajectory, dt=dt, source=source)
    except (TrajectoryError, PlanningError):
        return False
    return True


def _retimed(
    arm: Arm, trajectory: Trajectory, dt: float, source: str
) -> tuple[Trajectory, str, Callable[[float], float]]:
    """``trajectory`` re-timed locally for replay at period ``dt`` s, a one-line summary of what changed, and
    the map from an original time (s) to the re-timed one; deterministic, so that the factor a refusal names is
    the factor re-timing on request applies."""
    try:
        retiming = retime_measured(arm, trajectory, dt=dt, source=source)
    except TrajectoryError as exc:
        raise PlanningError(str(exc)) from None
    result = _as_written(retiming.trajectory)
    for passes in range(_GATE_PASSES + 1):
        try:
            gate_dry_run(arm, result, dt=dt, source=source)
            check_limits(arm, result, source=source)
        except (TrajectoryError, PlanningError) as exc:
            if passes == _GATE_PASSES:
                raise PlanningError(
                    f"{exc}, even re-timed {result.duration / trajectory.duration:.2f}× slower"
                ) from None
            result = _as_written(result.scaled(_GATE_SLOWDOWN))
            continue
        break
    summary = retiming.summary()
    if passes:
        summary += f", then {_GATE_SLOWDOWN**passes:.3f}× uniformly for the safety gate"
    t0, timing, k = float(trajectory.t[0]), retiming.timing, _GATE_SLOWDOWN**passes

    def new_time(t: float) -> float:
        return t0 + k * (float(np.interp(t, timing.s, timing.t)) if timing is not None else t - t0)

    return result, summary, new_time


# --------------------------------------------------------------------------------------------- writing
