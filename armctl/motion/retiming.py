"""Local re-timing: a timed path (a recording, an edited or planned file) slowed only where it is too fast.

Uniform re-timing slows a whole trajectory by its worst sample; :func:`retime_local` keeps the original timing
wherever it is within the limits and slows only the stretches that are not — time-optimally (TOPP-RA, through
:func:`armctl.motion.timing.timed_samples`), never faster than the original anywhere — and says what it did
(:meth:`Retiming.summary`: ``"2.0 % slower (3.06 s → 3.12 s): 1.30× at 1.20–1.40 s"``).

Measured samples are judged after smoothing (:class:`~armctl.motion.joint_path.JointPath`): a servo reports its
angle rounded to an encoder tick, at an instant that can differ from the sample's time stamp by a millisecond
or two; second differences of such samples over one control tick read that noise as accelerations of 1.6–2.4×
the limits (tests/motion/test_timing.py), and the safety gate would smooth them on replay anyway. The tolerance
of the smoothing: :func:`measurement_tolerance` (one tick) plus :data:`MEASUREMENT_TIME_UNCERTAINTY` times the
joint's speed. :func:`retime_measured` applies both with an arm's limits. SI units: rad, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.errors import PlanningError, TrajectoryError
from armctl.motion.joint_path import JointPath, check_samples
from armctl.motion.timing import GATE_EXACT, PathTiming, arm_limits, as_limits, streamed, tick_usage, timed_samples
from armctl.motion.trajectory import Trajectory

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = [
    "Retiming",
    "SlowedInterval",
    "measurement_tolerance",
    "retime_local",
    "retime_measured",
    "MEASUREMENT_TICKS",
    "MEASUREMENT_TIME_UNCERTAINTY",
]

# Measured joint positions are judged after smoothing within this many encoder ticks (measurement_tolerance) ...
MEASUREMENT_TICKS = 1.0
# ... plus the distance a joint covers in this many seconds at its speed: a sample is stamped when its Sync Read
# goes out, and the servos answer one after another (~0.15 ms each at 1 Mbps) with an angle up to one of their
# own update periods old; the emulated servos (sim-bus) answer from a twin stepped in 2 ms steps. Measured on a
# sim-bus recording of two line jogs (OpenMANIPULATOR-X, armctl bench --timing): smoothed within 1 tick alone,
# its accelerations still read up to 5.5× the limit (a 5 % local slowdown); with 1 ms, 0.3 %; with 2 ms, none:
# the timing is kept and the path moves ≤ 0.36° — the distance covered in 2 ms at the top speed.
MEASUREMENT_TIME_UNCERTAINTY = 0.002
_DEFAULT_TICKS_PER_REV = 4096  # a joint without a servo model: the X-series resolution
# A stretch of a re-timed path counts as slowed where its timing stretched by more than this fraction.
_SLOWED = 1e-3


def measurement_tolerance(arm: Arm, ticks: float = MEASUREMENT_TICKS) -> NDArray[np.float64]:
    """How far (n,) rad a smoothed measured path may lie from the measured samples: ``ticks`` encoder ticks of
    each joint's servo (0.088° on a 4096-tick X-series servo; a prismatic joint's in m: its servo's lead per
    tick, 0.0098 mm on the 40 mm-per-turn rail, or, without a lead, as many mm as a revolute tick is degrees).

    Why one tick: a reading is the true angle rounded to a tick, so the truth lies within ±½ tick of every
    sample. Measured on plans near their limits read back through 4096-tick encoders (tests/motion/
    test_retiming.py): raw, tick noise alone reads over one control tick as 1.6–2.4× the acceleration limit;
    smoothed within ½ tick it still reads 1.09–1.17× (the truth sits at the band's edge, so the fit must
    follow the noise); within 1 tick, the plan's own usage comes back within 0.5–4 %; within 2 ticks short
    moves read worse again (1.06×: the band lets the fit cut the corners of the start and the stop).
    """
    per_rev = np.array(
        [j.servo.model.ticks_per_rev if j.servo is not None else _DEFAULT_TICKS_PER_REV for j in arm.joints],
        dtype=float,
    )
    # what one servo revolution is worth in q: 2π rad, a prismatic joint's lead (m), else 2π · MM_PER_DEG m
    per_turn = np.array(
        [
            j.servo.lead if j.prismatic and j.servo is not None and j.servo.lead is not None else 2.0 * np.pi * k
            for j, k in zip(arm.joints, arm.per_radian)
        ]
    )
    return ticks * per_turn / per_rev


# ------------------------------------------------------------------------------------------- local re-timing


@dataclass(frozen=True)
class SlowedInterval:
    """A stretch ``start``–``end`` s of the original timing played ``factor`` times slower, ``added`` s longer."""

    start: float
    end: float
    factor: float
    added: float


@dataclass(frozen=True)
class Retiming:
    """What :func:`retime_local` did: the re-timed ``trajectory``; the durations (s) before and after; the
    stretches slowed (original times); ``max_deviation`` (rad; m on a prismatic joint): how far the smoothed path
    passes from the original samples (0 when the trajectory was returned unchanged), ``max_deviation_m`` the
    same over the prismatic joints alone (m; ``max_deviation`` is then the revolute joints', 0 without any);
    ``timing``: the new timing (path parameter: the original time of the trajectory; times from its first
    sample), None when unchanged."""

    trajectory: Trajectory
    original_duration: float
    duration: float
    slowed: tuple[SlowedInterval, ...]
    max_deviation: float = 0.0
    timing: PathTiming | None = None
    max_deviation_m: float = 0.0

    @property
    def factor(self) -> float:
        """Duration after ÷ before (≥ 1)."""
        return self.duration / self.original_duration if self.original_duration > 0 else 1.0

    @property
    def changed(self) -> bool:
        return self.max_deviation > 0.0 or self.max_deviation_m > 0.0 or bool(self.slowed)

    def summary(self, listed: int = 3) -> str:
        """One line: ``"2.0 % slower (3.06 s → 3.12 s): 1.30× at 1.20–1.40 s"`` (original times), the
        ``listed`` largest stretches first."""
        if not self.slowed:
            within = []
            if self.max_deviation > 0.0:
                within.append(f"{math.degrees(self.max_deviation):.3f} deg")
            if self.max_deviation_m > 0.0:
                within.append(f"{self.max_deviation_m * 1000.0:.3f} mm")
            if within:
                return f"timing unchanged (smoothed within {' and '.join(within)})"
            return "timing unchanged"
        head = f"{(self.factor - 1.0) * 100:.1f} % slower ({self.original_duration:.2f} s → {self.duration:.2f} s)"
        top = sorted(self.slowed, key=lambda r: r.added, reverse=True)[:listed]
        parts = [f"{r.factor:.2f}× at {r.start:.2f}–{r.end:.2f} s" for r in sorted(top, key=lambda r: r.start)]
        more = len(self.slowed) - len(top)
        return f"{head}: {', '.join(parts)}" + (f" and {more} shorter stretches" if more > 0 else "")


def retime_local(
    trajectory: Trajectory,
    v_max: ArrayLike,
    a_max: ArrayLike,
    *,
    tolerance: float | ArrayLike = 0.0,
    time_uncertainty: float = 0.0,
    bounds: tuple[ArrayLike, ArrayLike] | None = None,
    dt: float | None = None,
    source: str = "trajectory",
    prismatic: ArrayLike | None = None,
) -> Retiming:
    """``trajectory`` slowed only where it is too fast for ``v_max``, ``a_max`` (n,), never faster anywhere.

    A trajectory within the limits as the safety gate will see it, streamed every ``dt`` from rest to rest
    (:func:`tick_usage` of :func:`streamed`), comes back unchanged. Otherwise — too fast somewhere, or starting
    or ending in motion, or (measured samples) with encoder-tick noise that the gate would smooth — its path
    is fitted through (or, with ``tolerance`` rad > 0 — a scalar, (n,) or (N, n) — within that of, plus
    ``time_uncertainty`` s times each joint's speed) its samples, and TOPP-RA times it with
    its own timing as a speed limit: with the original time as the path parameter, ``ds/dt ≤ 1``, so every
    stretch within the limits keeps its timing and only the rest slows, ramping down just before and back up
    just after. The result starts and ends at rest and is sampled every ``dt`` s (default: the median sample
    spacing), kept within ``bounds`` (lower (n,), upper (n,)) rad if given; the gripper, if any, follows the
    path parameter.

    ``prismatic`` (n,) bool (default none): the joints whose q is m (their jumps and deviations said in mm).

    Raises :class:`TrajectoryError` (naming ``source``) for a path that cannot be timed (a non-finite sample,
    a jump between samples).
    """
    v, a = as_limits(v_max, a_max, trajectory.q.shape[1])
    t_orig = trajectory.t
    period = float(np.median(np.diff(t_orig))) if dt is None and len(t_orig) > 1 else float(dt or 0.01)
    slides = np.zeros(trajectory.q.shape[1], dtype=bool) if prismatic is None else np.asarray(prismatic, dtype=bool)
    check_samples(trajectory.q, source, TrajectoryError, prismatic=slides)
    if len(trajectory) < 3 or tick_usage(streamed(trajectory, period), period, v, a) <= GATE_EXACT:
        return Retiming(trajectory, trajectory.duration, trajectory.duration, ())
    tol = np.broadcast_to(np.asarray(tolerance, dtype=float), trajectory.q.shape)
    if time_uncertainty > 0.0 and np.any(tol > 0):
        # a sample taken up to time_uncertainty s off its stamp is off by up to that times the joint's speed
        first = JointPath.from_samples(
            trajectory.q, t_orig, tolerance=tol, error=TrajectoryError, source=source, prismatic=slides
        )
        tol = tol + time_uncertainty * np.abs(first(t_orig, 1))
    path = JointPath.from_samples(
        trajectory.q, t_orig, tolerance=tol, bounds=bounds, error=TrajectoryError, source=source, prismatic=slides
    )
    # a path at rest at an end (as a recording starts and ends) keeps its own timing there
    ends = [1.0 if _at_rest(path, a, period, end) else 0.0 for end in path.interval]
    try:
        try:
            timing, t, s, q = timed_samples(path, v, a, period, float(t_orig[0]), bounds, 1.0, *ends)
        except PlanningError:
            if not any(ends):
                raise
            timing, t, s, q = timed_samples(path, v, a, period, float(t_orig[0]), bounds, 1.0, 0.0, 0.0)
    except PlanningError as exc:
        raise TrajectoryError(f"{source}: {exc}") from None
    gripper = None if trajectory.gripper is None else np.interp(s, t_orig, trajectory.gripper)
    result = Trajectory(t, q, gripper)
    off = np.abs(path(t_orig) - trajectory.q).max(axis=0)  # (n,) rad, m on a prismatic joint
    deviation, deviation_m = float(off[~slides].max(initial=0.0)), float(off[slides].max(initial=0.0))
    slowed = _slowed_intervals(timing, period)
    return Retiming(result, trajectory.duration, result.duration, slowed, deviation, timing, deviation_m)


def retime_measured(
    arm: Arm, trajectory: Trajectory, *, speed: float = 1.0, dt: float | None = None, source: str = "trajectory"
) -> Retiming:
    """:func:`retime_local` of a measured (or measured-then-edited) ``trajectory`` for ``arm``, to be played
    ``speed`` times as fast: the arm's limits ÷ ``speed`` (accelerations ÷ ``speed``²), its joint limits as
    bounds, smoothed within :func:`measurement_tolerance` plus :data:`MEASUREMENT_TIME_UNCERTAINTY` × speed.
    ``dt``: the control period it will be streamed at, in the trajectory's own time (the replay period ×
    ``speed``; default the median sample spacing)."""
    v, a = arm_limits(arm, 1.0 / speed)
    return retime_local(
        trajectory,
        v,
        a,
        tolerance=measurement_tolerance(arm),
        time_uncertainty=MEASUREMENT_TIME_UNCERTAINTY,
        bounds=(arm.lower, arm.upper),
        dt=dt,
        source=source,
        prismatic=arm.prismatic,
    )


def _at_rest(path: JointPath, a_max: NDArray[np.float64], dt: float, s: float) -> bool:
    """Whether the path, played at its own timing (ds/dt = 1), moves at ``s`` (an end) slower than a joint
    starting from (or stopping to) rest changes speed in half a tick at ``a_max``: then it may start (end)
    at that timing, within the safety gate's acceleration limit."""
    return bool(np.all(np.abs(path(np.array([s]), 1)[0]) <= 0.5 * a_max * dt))


def _slowed_intervals(timing: PathTiming, dt: float) -> tuple[SlowedInterval, ...]:
    """The stretches of the original time (the path parameter) where ``timing`` runs slower than 1 s per s,
    each at least half a control period ``dt`` longer than it was."""
    ds, dtn = np.diff(timing.s), np.diff(timing.t)
    slow = dtn > ds * (1.0 + _SLOWED)
    out: list[SlowedInterval] = []
    i, m = 0, len(ds)
    while i < m:
        if not slow[i]:
            i += 1
            continue
        j = i
        while j < m and slow[j]:
            j += 1
        old, new = float(timing.s[j] - timing.s[i]), float(timing.t[j] - timing.t[i])
        if new - old >= 0.5 * dt:
            out.append(SlowedInterval(float(timing.s[i]), float(timing.s[j]), new / old, new - old))
        i = j
    return tuple(out)
