"""Conditioning a trajectory read from a file before it is replayed or edited: what armctl itself wrote always
comes back; what is truly unsafe is still refused.

Measured samples differ from commands in ways that are not the user's fault, and the reader
(:mod:`armctl.motion.trajectory_file`) lets them through within :data:`~armctl.motion.trajectory_file.
LIMIT_TOLERANCE` of the joint limits. :func:`condition` then

1. **clamps** every joint and the gripper into its limits (counting the samples it moved and how far);
2. **judges speeds** as the replay check does (:func:`~armctl.motion.trajectory.limit_usage`); a file within
   the limits is left exactly as it is (an edit of a measured file keeps its timing while replay plays it
   no longer than the file: :mod:`armctl.edit.path_edit`);
3. otherwise **re-times it locally** (:func:`armctl.motion.retiming.retime_measured`): the samples are smoothed
   within the measurement's own noise (one encoder tick plus 2 ms of the joint's speed) before accelerations are
   judged, and only the stretches still too fast are slowed, time-optimally. When that lengthens it at most
   :data:`AUTO_RETIME` times (what measured files need, below) the result is used
   with default settings; beyond it the file is refused as too fast, and the error names the factor that asking
   for re-timing (``retime=True``) then applies — the same computation, so the same factor.

Before timing is judged, a file whose arm **comes to rest against the workspace** (the table, the base
keep-out: :mod:`armctl.motion.collision`) — clear of it at first, inside it near its end, as a limp arm (record,
torque off) falls onto the table, bounces and lies there, its link capsules read a millimetre or more into it
(the twin's contact, a real arm's capsules drawn round it) — is **cut** before the first sample that touches
(earlier if its smoothed path grazes it): replay follows the fall up to the table and stops there, never
commanding the arm into it. A file that passes through the keep-out and ends clear of it (by more than
:data:`CONTACT_END`) is no resting arm: replay refuses it, naming the sample.

A jump between samples (more than :data:`~armctl.motion.joint_path.MAX_STEP`, as many mm on a prismatic joint)
is refused with the file's line and column. :meth:`Conditioned.summary` says in one line what was done. SI units:
rad (m for a prismatic joint), s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from armctl.errors import TrajectoryError
from armctl.motion.joint_path import MAX_STEP
from armctl.motion.retiming import Retiming, retime_measured
from armctl.motion.trajectory import RETIME_HINT, USAGE_TOLERANCE, Trajectory, limit_usage
from armctl.text import fmt_joint

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = [
    "Conditioned",
    "clamp_into_limits",
    "condition",
    "cut_at_rest_contact",
    "sample_lines",
    "AUTO_RETIME",
    "MEASURED_USAGE",
]

# A file whose local re-timing makes it at most this much longer is re-timed without being asked. Measured
# files exceed the limits where the arm was not driven by a plan: a position loop overshoots a plan at its
# limits by 3-8 % in acceleration (issue 11: 847 deg/s² for 720); a limp arm (record, torque off) falls onto its
# stops: wx250s 1.91× too fast for 0.13 s, 7 % longer for a 3 s recording, ~25 % for a 1.5 s one (measured on the
# twin). A file that needs more than 1.5× was not played on this arm within its limits (another arm's limits, a
# hand-made file): it is refused, naming the factor re-timing would apply.
AUTO_RETIME = 1.5
# A file inside the workspace's keep-outs this close (s) to its end has come to rest against them (a limp arm on
# the table bounces clear for a few samples: the OM-X through sim-bus for 0.06 s) and is cut at its first touch;
# one that passes through them and ends farther clear is refused.
CONTACT_END = 0.5
# Times a cut file is cut again, earlier, when its re-timed (smoothed) path grazes what the samples touched.
_CUT_PASSES = 5
# An edit of a measured file keeps its timing while its limit usage (armctl.motion.trajectory.limit_usage) is at
# most this: a position loop tracking a plan at its limits overshoots the plan's acceleration by 3-8 % (issue 11:
# 847 deg/s² for 720 on sim-bus), i.e. √1.08 = 1.04 in time; the edit adds nothing to re-time, and replay's own
# conditioning re-times what that overshoot needs (armctl.edit.path_edit).
MEASURED_USAGE = math.sqrt(1.08)


@dataclass(frozen=True)
class Conditioned:
    """A trajectory ready to replay (``trajectory``) and what was done to the file's samples: ``clamped``
    samples moved into the limits, by at most ``clamped_max`` rad (revolute joints and the gripper) and
    ``clamped_max_m`` m (prismatic joints); ``retiming``: the local re-timing applied
    (None: the timing is the file's own); ``cut``: where (file time, s) and why a file coming to rest against
    the workspace was cut (None: not cut)."""

    trajectory: Trajectory
    clamped: int = 0
    clamped_max: float = 0.0
    retiming: Retiming | None = None
    cut: tuple[float, str] | None = None
    clamped_max_m: float = 0.0

    @property
    def changed(self) -> bool:
        return self.clamped > 0 or self.retiming is not None or self.cut is not None

    def summary(self) -> str:
        """One line: ``"3 samples clamped ≤ 0.47 deg into the limits; 2.0 % slower (...): 1.30× at 1.20–1.40 s"``
        (``≤ 1.50 mm`` for prismatic joints; "" when nothing was changed)."""
        parts = []
        if self.clamped:
            by = (
                [f"≤ {math.degrees(self.clamped_max):.2f} deg"]
                if self.clamped_max > 0 or not self.clamped_max_m
                else []
            )
            if self.clamped_max_m > 0:
                by.append(f"≤ {self.clamped_max_m * 1000.0:.2f} mm")
            parts.append(
                f"{self.clamped} sample{'s' if self.clamped != 1 else ''} clamped {' and '.join(by)} into the limits"
            )
        if self.cut is not None:
            parts.append(
                f"cut at {self.cut[0]:.2f} s, where the arm comes to rest against the workspace ({self.cut[1]})"
            )
        if self.retiming is not None:
            parts.append(self.retiming.summary())
        return "; ".join(parts)


def condition(
    arm: Arm,
    trajectory: Trajectory,
    *,
    speed: float = 1.0,
    retime: bool = False,
    dt: float | None = None,
    source: str = "trajectory",
) -> Conditioned:
    """``trajectory`` (as read, within the reader's tolerance of the limits) made safe to play ``speed`` times as
    fast on ``arm`` (see the module docstring); ``dt``: the control period (s) it will be streamed at (default
    its median sample spacing). ``retime``: re-time a too-fast file by whatever factor it needs instead of
    refusing it. ``source``: the file it came from (its line numbers are read from it for a jump).

    Raises :class:`TrajectoryError`: a jump between samples (``file:line:column``); too fast by more than
    :data:`AUTO_RETIME` without ``retime`` (naming the factor ``retime=True`` applies)."""
    from armctl.motion.collision import first_violation

    clamped = clamp_into_limits(arm, trajectory, source=source)
    result, cut = cut_at_rest_contact(arm, clamped.trajectory)
    count, largest, largest_m = clamped.clamped, clamped.clamped_max, clamped.clamped_max_m
    # (a cut file ends in motion: re-timed, it comes to rest within the limits)
    if len(result) < 3 or (cut is None and limit_usage(arm, result.scaled(1.0 / speed)) <= 1.0 + USAGE_TOLERANCE):
        return Conditioned(result, count, largest, cut=cut, clamped_max_m=largest_m)
    period = None if dt is None else dt * speed
    retiming = retime_measured(arm, result, speed=speed, dt=period, source=source)
    for _ in range(_CUT_PASSES if cut is not None else 0):
        # smoothed within the measurement's noise, the path near the cut may still graze what it touched:
        # cut before the sample (file time) where the re-timed path first does, and time it again
        found = first_violation(arm, retiming.trajectory)
        if found is None or retiming.timing is None:
            break
        touched = float(retiming.timing.at(retiming.trajectory.t[found[0]] - retiming.trajectory.t[0]))
        k = int(np.searchsorted(result.t, touched)) - 1
        if k < 2:
            break
        g = None if result.gripper is None else result.gripper[:k]
        result = Trajectory(result.t[:k], result.q[:k], g)
        retiming = retime_measured(arm, result, speed=speed, dt=period, source=source)
    if retiming.factor > AUTO_RETIME and not retime:
        worst = max(retiming.slowed, key=lambda r: r.factor, default=None)
        where = "" if worst is None else f" ({worst.factor:.2f}× at {worst.start:.2f}–{worst.end:.2f} s)"
        raise TrajectoryError(
            f"{source}: too fast for the joint limits: re-timing would slow it {retiming.factor:.2f}×{where}",
            hint=RETIME_HINT,
        )
    return Conditioned(retiming.trajectory, count, largest, retiming, cut, largest_m)


def cut_at_rest_contact(arm: Arm, trajectory: Trajectory) -> tuple[Trajectory, tuple[float, str] | None]:
    """``trajectory`` up to the sample before it first touches the workspace's keep-outs when it is inside them
    within :data:`CONTACT_END` of its end, having been clear at first (an arm come to rest against the table,
    bounced or not, see the module docstring), with
    where (the time of that first touch from the start, s) and why; else ``trajectory`` itself and None. One
    that ends clear is returned unchanged (replay's workspace check refuses it if it passes through them)."""
    from armctl.motion.collision import first_violation, outside

    if len(trajectory) < 3:
        return trajectory, None
    inside = np.flatnonzero(outside(arm, trajectory.q))
    if not len(inside) or trajectory.t[-1] - trajectory.t[inside[-1]] > CONTACT_END:
        return trajectory, None
    found = first_violation(arm, trajectory)
    if found is None or found[0] < 2:
        return trajectory, None
    k, why = found
    g = None if trajectory.gripper is None else trajectory.gripper[:k]
    return Trajectory(trajectory.t[:k], trajectory.q[:k], g), (float(trajectory.t[k] - trajectory.t[0]), why)


def clamp_into_limits(arm: Arm, trajectory: Trajectory, *, source: str = "trajectory") -> Conditioned:
    """Step 1 of :func:`condition` alone (e.g. for a file about to be edited, whose result is timed later):
    every joint and the gripper clamped into its limits, and a jump between samples refused (``file:line:
    column`` when ``source`` is the file)."""
    q, q_moved = _clamp(trajectory.q, arm.lower, arm.upper)
    gripper, g_moved = trajectory.gripper, np.zeros((len(trajectory), 1))
    if gripper is not None and arm.gripper is not None:
        g, g_moved = _clamp(gripper[:, None], np.array([arm.gripper.lower]), np.array([arm.gripper.upper]))
        gripper = g[:, 0]
    turned = np.hstack([q_moved[:, ~arm.prismatic], g_moved]).max(axis=1)  # (N,) rad
    slid = q_moved[:, arm.prismatic].max(axis=1, initial=0.0)  # (N,) m
    _check_jumps(arm, q, source)
    return Conditioned(
        Trajectory(trajectory.t, q, gripper),
        int(np.count_nonzero((turned > 0) | (slid > 0))),
        float(turned.max(initial=0.0)),
        clamped_max_m=float(slid.max(initial=0.0)),
    )


def sample_lines(path: str | Path) -> list[int]:
    """The 1-based line number of every sample row of a trajectory file (after the column header)."""
    lines: list[int] = []
    header_seen = False
    with open(path, encoding="utf-8", errors="replace") as f:
        for number, line in enumerate(f, 1):
            stripped = line.strip()
            if not stripped or stripped.startswith("#"):
                continue
            if header_seen:
                lines.append(number)
            header_seen = True
    return lines


def _clamp(
    q: NDArray[np.float64], lower: NDArray[np.float64], upper: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``q`` (N, n) clamped into ``lower``/``upper`` (n,), and how far (N, n) each joint of each sample moved
    (rad, or m)."""
    clamped = np.clip(q, lower, upper)
    return clamped, np.abs(clamped - q)


def _check_jumps(arm: Arm, q: NDArray[np.float64], source: str) -> None:
    """Refuse a step over MAX_STEP between consecutive samples, naming the file's line and column when
    ``source`` is a readable file."""
    limit = MAX_STEP * arm.per_radian  # 20 deg; 20 mm on a prismatic joint
    step = np.abs(np.diff(q, axis=0))
    if not np.any(step > limit):
        return
    i, j = map(int, np.argwhere(step > limit)[0])
    slides = arm.prismatic[j]
    message = (
        f"{arm.joint_names[j]} jumps {fmt_joint(step[i, j], slides, '.1f')} from the previous sample (more than "
        f"{fmt_joint(limit[j], slides, '.0f')}): not a continuous path"
    )
    try:
        lines = sample_lines(source)
    except OSError:
        lines = []
    if len(lines) == len(q):
        raise TrajectoryError(f"{source}:{lines[i + 1]}:{j + 2}: {message}")
    raise TrajectoryError(f"{source}: sample {i + 1}: {message}")
