"""Time-optimal timing of joint paths under per-joint speed and acceleration limits (TOPP-RA).

A *path* is geometry only: joints ``q(s)`` (n,) rad along a parameter ``s``. Timing it chooses ``s(t)``: the
joint speeds are ``q'(s)·ṡ`` and the accelerations ``q'(s)·s̈ + q''(s)·ṡ²``. The fastest ``s(t)`` within
``|q̇| ≤ v_max`` and ``|q̈| ≤ a_max`` is found by TOPP-RA (Pham & Pham, "A new approach to time-optimal path
parameterization based on reachability analysis", IEEE T-RO 2018; the ``toppra`` package): it keeps the path
and slows only where the path needs it, unlike a uniform re-timing, which slows the whole path by its worst
sample. Every timing here starts and ends at rest.

* :func:`joint_line` — a straight joint-space move, timed exactly (the synchronised trapezoid or triangle);
* :func:`time_optimal` — any path given as samples (IK samples of a Cartesian line, an edited path);
* :mod:`armctl.motion.retiming` — an already timed path (a recording, an edited file) slowed only where it is
  too fast, built on :func:`timed_samples`.

Paths given as samples are fitted with a cubic spline (:class:`~armctl.motion.joint_path.JointPath`), exact
through the samples or, for measured samples, smoothed within a stated tolerance.

Results are sampled at a control period ``dt`` and checked as the safety gate sees a stream (:func:`tick_usage`:
the speed over every tick and its change between ticks, from rest to rest) to be within the limits, so the gate
passes them unchanged when they are streamed at that period; the checks of a trajectory file (speeds between
samples, accelerations over :data:`~armctl.motion.trajectory.ACCEL_WINDOW`) are averages of those, so they pass
too. SI units: rad, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.errors import PlanningError
from armctl.motion.joint_path import JointPath
from armctl.motion.trajectory import Trajectory

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = [
    "PathTiming",
    "arm_limits",
    "as_limits",
    "joint_line",
    "joint_line_duration",
    "parameterize",
    "sample_timing",
    "streamed",
    "tick_usage",
    "time_optimal",
    "timed_samples",
    "GATE_EXACT",
    "PLAN_FRACTION",
]

# TOPP-RA plans against this fraction of the limits: it holds them at its gridpoints only, and the samples between
# gridpoints (and their differences over a tick) may use a little more; the result is then checked against the
# full limits (tick_usage ≤ 1), with the grid refined where it is not.
PLAN_FRACTION = 0.995
# TOPP-RA gridpoints: at least this many along a path, at most this many (a long recording is subsampled);
# refined at most this many times: to this many per control tick of the result, doubled where the samples
# between gridpoints exceed the limits.
_MIN_GRIDPOINTS, _MAX_GRIDPOINTS, _REFINEMENTS, _GRIDPOINTS_PER_TICK = 400, 8000, 5, 4
# The safety gate passes a stream unchanged up to 1e-9 rad per tick, i.e. ~1e-6 of the acceleration limit at 100 Hz.
GATE_EXACT = 1.0 + 1e-6


def arm_limits(arm: Arm, speed: float = 1.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The joint speed (n,) rad/s and acceleration (n,) rad/s² limits of ``arm`` scaled by ``speed`` > 0:
    ``max_velocity·speed`` and ``max_acceleration·speed²``, as :mod:`armctl.motion.planning` scales its moves
    (speed < 1: a slower motion). A trajectory to be played k times as fast keeps within ``arm_limits(arm, 1/k)``."""
    if not speed > 0:
        raise ValueError(f"speed must be positive, got {speed}")
    return arm.max_velocity * speed, arm.max_acceleration * speed * speed


# ------------------------------------------------------------------------------------------- straight lines


def joint_line_duration(delta: ArrayLike, v_max: ArrayLike, a_max: ArrayLike) -> float:
    """The shortest rest-to-rest time (s) of a synchronised straight joint move by ``delta`` (n,) rad.

    Along the line ``q0 + s·delta`` every joint's limit bounds the path speed and acceleration alike:
    ``ṡ ≤ min v_j/|δ_j|``, ``s̈ ≤ min a_j/|δ_j|``. The fastest profile is bang-coast-bang in s: a triangle
    (``2·√(1/A)``) when the path is too short to reach the speed bound V, else a trapezoid (``1/V + V/A``).
    """
    d = np.abs(np.asarray(delta, dtype=float))
    moving = d > 0
    if not np.any(moving):
        return 0.0
    V = float(np.min(np.asarray(v_max, dtype=float)[moving] / d[moving]))
    A = float(np.min(np.asarray(a_max, dtype=float)[moving] / d[moving]))
    return 2.0 * math.sqrt(1.0 / A) if V * V >= A else 1.0 / V + V / A


def joint_line(
    q_start: ArrayLike,
    q_goal: ArrayLike,
    v_max: ArrayLike,
    a_max: ArrayLike,
    *,
    dt: float,
    duration: float | None = None,
    min_duration: float = 0.0,
) -> Trajectory:
    """The time-optimal straight joint move from ``q_start`` to ``q_goal`` (n,) rad, sampled every ``dt`` s.

    Every joint follows the same bang-coast-bang profile in the path parameter, so they start and stop together
    and the path is the straight joint-space line (:func:`joint_line_duration`). A ``duration`` (s), or a
    ``min_duration`` longer than the shortest, stretches the profile uniformly (speeds ÷ k, accelerations ÷ k²);
    a ``duration`` shorter than the shortest raises :class:`PlanningError`. The last sample is the goal, held
    from the first tick at or after the end of the motion.
    """
    q0, q1 = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
    delta = q1 - q0
    v, a = as_limits(v_max, a_max, len(q0))
    shortest = joint_line_duration(delta, v, a)
    if duration is not None and duration < shortest - 1e-9:
        raise PlanningError(
            f"joint move: {duration:.3f} s is too fast for the joint limits (shortest {shortest:.3f} s)"
        )
    T = max(shortest, min_duration) if duration is None else duration
    steps = max(1, math.ceil(T / dt - 1e-9))
    t = np.arange(steps + 1, dtype=float) * dt
    moving = np.abs(delta) > 0
    if not np.any(moving):
        return Trajectory(t, np.broadcast_to(q1, (len(t), len(q1))).copy())
    V = float(np.min(v[moving] / np.abs(delta[moving])))
    A = float(np.min(a[moving] / np.abs(delta[moving])))
    k = T / shortest  # uniform stretch of the fastest profile
    V, A = V / k, A / (k * k)
    ramp = min(V / A, T / 2.0)  # time to reach the cruise speed (a triangle when it is half the move)
    peak = A * ramp
    tau = np.minimum(t, T)
    s = np.where(
        tau < ramp,
        0.5 * A * tau**2,
        np.where(tau <= T - ramp, 0.5 * A * ramp**2 + peak * (tau - ramp), 1.0 - 0.5 * A * (T - tau) ** 2),
    )
    s = np.clip(s, 0.0, 1.0)
    s[-1] = 1.0
    return Trajectory(t, np.asarray(q0 + s[:, None] * delta, dtype=float))


# ------------------------------------------------------------------------------------------- TOPP-RA


@dataclass(frozen=True)
class PathTiming:
    """A timing ``s(t)`` of a path: path speed ``sd`` = ds/dt (M,) at the gridpoints ``s`` (M,), reached at times
    ``t`` (M,) s from the start (``t[0] = 0``); between gridpoints the path acceleration is constant."""

    s: NDArray[np.float64]
    sd: NDArray[np.float64]
    t: NDArray[np.float64]

    @classmethod
    def from_speeds(cls, s: NDArray[np.float64], sd: NDArray[np.float64]) -> PathTiming:
        """The timing whose path speed is ``sd`` (M,) at gridpoints ``s`` (M,), constant acceleration between."""
        mean = 0.5 * (sd[:-1] + sd[1:])
        if np.any(mean <= 0):
            i = int(np.flatnonzero(mean <= 0)[0])
            raise PlanningError(f"the path cannot be timed: it comes to a stop at s = {s[i]:.4g} and cannot go on")
        return cls(s, sd, np.concatenate([[0.0], np.cumsum(np.diff(s) / mean)]))

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def stretched(self, factor: float) -> PathTiming:
        """The same profile played ``factor`` (≥ 1) times slower: path speeds ÷ factor, accelerations ÷ factor²."""
        return PathTiming(self.s, self.sd / factor, self.t * factor)

    def at(self, times: ArrayLike) -> NDArray[np.float64]:
        """The path parameter at ``times`` (K,) s (held at the ends)."""
        tq = np.clip(np.asarray(times, dtype=float), 0.0, self.t[-1])
        i = np.clip(np.searchsorted(self.t, tq, side="right") - 1, 0, len(self.t) - 2)
        ds = self.s[i + 1] - self.s[i]
        sdd = (self.sd[i + 1] ** 2 - self.sd[i] ** 2) / (2.0 * ds)
        tau = tq - self.t[i]
        return np.clip(self.s[i] + self.sd[i] * tau + 0.5 * sdd * tau * tau, self.s[i], self.s[i + 1])


def parameterize(
    path: JointPath,
    v_max: ArrayLike,
    a_max: ArrayLike,
    *,
    gridpoints: ArrayLike | None = None,
    max_path_speed: float | None = None,
    start_speed: float = 0.0,
    end_speed: float = 0.0,
) -> PathTiming:
    """The time-optimal timing of ``path`` within joint speeds ``v_max`` (n,) rad/s and accelerations ``a_max``
    (n,) rad/s² (TOPP-RA), from path speed ds/dt = ``start_speed`` to ``end_speed`` (0: from rest to rest);
    ``max_path_speed`` bounds ds/dt too.

    ``gridpoints`` (M,) on the path's interval (default: evenly spaced, as many as the path has samples, within
    400–8000). Raises
    :class:`PlanningError` when no timing exists (the limits cannot stop the path in time) or the solver fails.
    """
    import logging

    import toppra
    import toppra.algorithm
    import toppra.constraint

    logging.getLogger("toppra").setLevel(logging.ERROR)  # it logs numerical retries as warnings on stderr
    v, a = as_limits(v_max, a_max, path.n)
    grid = _gridpoints(path) if gridpoints is None else np.asarray(gridpoints, dtype=float)
    # TOPP-RA runs on u = (s − s0) / (s1 − s0) ∈ [0, 1]: its LP steps lose accuracy on long parameter ranges
    s0, s1 = path.interval
    span = s1 - s0
    constraints = [toppra.constraint.JointVelocityConstraint(v), toppra.constraint.JointAccelerationConstraint(a)]
    if max_path_speed is not None:
        constraints.append(_path_speed_limit(path.n, max_path_speed / span))
    u = np.clip((grid - s0) / span, 0.0, 1.0)
    u[0], u[-1] = 0.0, 1.0
    try:
        solver = toppra.algorithm.TOPPRA(constraints, _toppra_path(path), gridpoints=u, solver_wrapper="seidel")
        _, ud, _ = solver.compute_parameterization(start_speed / span, end_speed / span)
    except (ValueError, ArithmeticError) as exc:
        raise PlanningError(f"the path cannot be timed within the limits ({exc})") from None
    if ud is None or not np.all(np.isfinite(ud)):
        raise PlanningError("the path cannot be timed within the limits: no speed profile can stop it in time")
    return PathTiming.from_speeds(s0 + span * u, span * np.maximum(np.asarray(ud, dtype=float), 0.0))


def sample_timing(
    path: JointPath, timing: PathTiming, dt: float, *, t0: float = 0.0
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``path`` played with ``timing``, sampled every ``dt`` s from ``t0``: times (K,) s, path parameters (K,)
    and joints (K, n) rad; the last sample is the path's end, at the first tick at or after the timing's end."""
    if not dt > 0:
        raise ValueError(f"dt must be positive, got {dt}")
    steps = max(1, math.ceil(timing.duration / dt - 1e-9))
    tau = np.arange(steps + 1) * dt
    s = timing.at(tau)
    s[-1] = path.interval[1]
    return np.asarray(t0 + tau, dtype=float), s, path(s)


def time_optimal(
    path_q: ArrayLike,
    v_max: ArrayLike,
    a_max: ArrayLike,
    *,
    dt: float,
    s: ArrayLike | None = None,
    tolerance: float | ArrayLike = 0.0,
    bounds: tuple[ArrayLike, ArrayLike] | None = None,
    duration: float | None = None,
    min_duration: float = 0.0,
    t0: float = 0.0,
) -> Trajectory:
    """The fastest rest-to-rest timing of the path through ``path_q`` (N, n) rad within ``v_max``, ``a_max``
    (n,), sampled every ``dt`` s from ``t0``; with a ``duration`` (s), or a ``min_duration`` longer than the
    fastest, that timing stretched uniformly to it (a ``duration`` shorter than the fastest is a
    :class:`PlanningError` saying how long it needs).

    ``s`` (N,), strictly increasing: the samples' path parameter (e.g. the fraction of a Cartesian line each IK
    sample solves), default the joint-space arc length. ``tolerance`` (rad, or (n,)): how far the fitted path
    may pass from the samples (0: through them; measured samples: :func:`measurement_tolerance`). ``bounds``
    (lower (n,), upper (n,)) rad: the joint limits; the path between samples is kept within them (see
    :meth:`~armctl.motion.joint_path.JointPath.from_samples`). Raises
    :class:`PlanningError` for a path that cannot be timed (a non-finite sample, a jump between samples).
    """
    path = JointPath.from_samples(path_q, s, tolerance=tolerance, bounds=bounds, error=PlanningError)
    v, a = as_limits(v_max, a_max, path.n)
    timing, t, _, q = timed_samples(path, v, a, dt, t0, bounds)
    if duration is not None and duration < timing.duration - 1e-9:
        raise PlanningError(
            f"{duration:.3f} s is too fast for the joint limits along this path (it needs {timing.duration:.3f} s)"
        )
    target = max(timing.duration, min_duration) if duration is None else duration
    if target > timing.duration + 1e-12:
        t, _, q = sample_timing(path, timing.stretched(target / timing.duration), dt, t0=t0)
        q = _clipped(q, bounds)
    return Trajectory(t, q)


# ------------------------------------------------------------------------------------------- helpers


def as_limits(v_max: ArrayLike, a_max: ArrayLike, n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Speed and acceleration limits as (n,) arrays (a scalar applies to every joint); ValueError if not > 0."""
    v = np.broadcast_to(np.asarray(v_max, dtype=float), (n,)).copy()
    a = np.broadcast_to(np.asarray(a_max, dtype=float), (n,)).copy()
    if not (np.all(np.isfinite(v)) and np.all(v > 0) and np.all(np.isfinite(a)) and np.all(a > 0)):
        raise ValueError(f"speed and acceleration limits must be positive and finite, got {v} and {a}")
    return v, a


def _clipped(q: NDArray[np.float64], bounds: tuple[ArrayLike, ArrayLike] | None) -> NDArray[np.float64]:
    return q if bounds is None else np.clip(q, np.asarray(bounds[0], dtype=float), np.asarray(bounds[1], dtype=float))


def _gridpoints(path: JointPath, count: int | None = None, timing: PathTiming | None = None) -> NDArray[np.float64]:
    """``count`` gridpoints evenly over the path (default: as many as it has samples, within the bounds) and,
    given a first ``timing`` of it, as many again evenly in that timing's time, so that stretches the path
    takes long over (where it slows to a stop) are resolved finely too: TOPP-RA's discretisation error
    shrinks as the gridpoints per unit of time grow."""
    n = int(np.clip(len(path.samples_s) if count is None else count, _MIN_GRIDPOINTS, _MAX_GRIDPOINTS // 2))
    grid = np.linspace(*path.interval, n)
    if timing is None:
        return grid
    grid = np.unique(np.concatenate([grid, timing.at(np.linspace(0.0, timing.duration, n))]))
    keep = np.concatenate([[True], np.diff(grid) > 1e-9 * (path.interval[1] - path.interval[0])])
    keep[-1] = True
    grid = grid[keep]
    if len(grid) > 2 and grid[-1] - grid[-2] <= 1e-9 * (path.interval[1] - path.interval[0]):
        grid = np.delete(grid, -2)
    return grid


def streamed(trajectory: Trajectory, dt: float) -> NDArray[np.float64]:
    """The joints (K, n) rad a controller streams for ``trajectory``: one sample every ``dt`` s from its first
    (linearly interpolated, as :meth:`~armctl.motion.trajectory.Trajectory.sample` does) to its last."""
    steps = max(1, math.ceil(trajectory.duration / dt - 1e-9))
    times = trajectory.t[0] + np.minimum(np.arange(steps + 1) * dt, trajectory.duration)
    return np.column_stack([np.interp(times, trajectory.t, trajectory.q[:, j]) for j in range(trajectory.q.shape[1])])


def tick_usage(q: ArrayLike, dt: float, v_max: ArrayLike, a_max: ArrayLike) -> float:
    """How much of its limits the stream ``q`` (K, n) rad, one sample per tick of ``dt`` s, uses as the safety
    gate sees it: the largest of |Δq/dt| / v_max and |Δv/dt| / a_max, from rest at ``q[0]`` to rest holding
    ``q[-1]`` (the gate passes a stream unchanged only at ≤ 1)."""
    Q = np.asarray(q, dtype=float)
    if len(Q) < 2:
        return 0.0
    v = np.diff(Q, axis=0) / dt
    zero = np.zeros((1, Q.shape[1]))
    dv = np.diff(np.vstack([zero, v, zero]), axis=0) / dt
    return max(float(np.max(np.abs(v) / v_max)), float(np.max(np.abs(dv) / a_max)))


def timed_samples(
    path: JointPath,
    v: NDArray[np.float64],
    a: NDArray[np.float64],
    dt: float,
    t0: float,
    bounds: tuple[ArrayLike, ArrayLike] | None,
    max_path_speed: float | None = None,
    start_speed: float = 0.0,
    end_speed: float = 0.0,
) -> tuple[PathTiming, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The time-optimal timing of ``path`` planned at :data:`PLAN_FRACTION` of the limits ``v`` (n,) rad/s and
    ``a`` (n,) rad/s², sampled every ``dt`` s from ``t0`` and kept within ``bounds``: (timing, times (K,),
    path parameters (K,), joints (K, n)), within the full limits as the gate sees a stream (:func:`tick_usage`
    ≤ :data:`GATE_EXACT`). TOPP-RA holds the limits at its gridpoints; where the samples between them would use
    more (a path that bends quickly) the grid is refined, and it is refined to a few gridpoints per control
    tick, where TOPP-RA's own error is well under 1 %. Options as :func:`parameterize`; PlanningError if it
    cannot be timed."""
    count = max(len(path.samples_s), _MIN_GRIDPOINTS)
    previous: PathTiming | None = None
    for attempt in range(_REFINEMENTS):
        for retry in (False, True):
            # TOPP-RA's LP steps fail now and then on a badly conditioned gridpoint: another grid may not
            grid = _gridpoints(path, count + (count // 2 + 1 if retry else 0), previous)
            try:
                timing = parameterize(
                    path,
                    v * PLAN_FRACTION,
                    a * PLAN_FRACTION,
                    gridpoints=grid,
                    max_path_speed=max_path_speed,
                    start_speed=start_speed,
                    end_speed=end_speed,
                )
                break
            except PlanningError:
                if retry:
                    raise
        t, s, q = sample_timing(path, timing, dt, t0=t0)
        q = _clipped(q, bounds)
        usage = tick_usage(q, dt, v, a)
        enough = len(grid) >= min(_MAX_GRIDPOINTS, _GRIDPOINTS_PER_TICK * len(t))
        if (attempt > 0 and usage <= GATE_EXACT and enough) or len(grid) >= _MAX_GRIDPOINTS:
            break
        previous = timing
        count = max(count * (2 if usage > GATE_EXACT else 1), _GRIDPOINTS_PER_TICK * len(t) // 2)
    if usage > GATE_EXACT:
        raise PlanningError(
            f"the path bends too sharply to be timed within the limits at this control period ({usage:.3f}× the "
            f"limits between {len(timing.s)} gridpoints)"
        )
    return timing, t, s, q


def _path_speed_limit(dof: int, max_speed: float) -> object:
    """A TOPP-RA constraint ds/dt ≤ ``max_speed``."""
    from toppra.constraint import LinearConstraint

    class PathSpeedLimit(LinearConstraint):
        def __init__(self) -> None:
            super().__init__()
            self.dof = dof

        def compute_constraint_params(self, path: object, gridpoints: NDArray[np.float64]) -> tuple[object, ...]:
            xbound = np.zeros((len(gridpoints), 2))
            xbound[:, 1] = max_speed * max_speed
            return None, None, None, None, None, None, xbound

    return PathSpeedLimit()


def _toppra_path(path: JointPath) -> object:
    """``path`` as a ``toppra`` geometric path over u ∈ [0, 1] (s = s0 + u·(s1 − s0))."""
    from toppra.interpolator import AbstractGeometricPath

    s0, s1 = path.interval
    span = s1 - s0

    class Adapter(AbstractGeometricPath):
        def __call__(self, uu: ArrayLike, order: int = 0) -> NDArray[np.float64]:
            x = np.asarray(uu, dtype=float)
            out = path(s0 + span * np.atleast_1d(x), order) * span**order
            return out[0] if x.ndim == 0 else out

        @property
        def dof(self) -> int:
            return path.n

        @property
        def path_interval(self) -> NDArray[np.float64]:
            return np.array([0.0, 1.0])

    return Adapter()
