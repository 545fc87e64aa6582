"""Geometric joint paths: joints ``q(s)`` (n,) rad along a parameter ``s``, with their first two derivatives.

A path given as samples is a cubic spline through them, or — for measured samples, which carry encoder
quantisation — the smoothest cubic spline (least ∫q''² ds) that stays within a stated tolerance of every
sample (per joint: a smoothing spline whose weight is the largest that keeps every residual within the
tolerance). Time-optimal timing (:mod:`armctl.motion.timing`) reads the speeds and accelerations a timing
implies from these derivatives, so noise between samples must not reach them. SI units: rad.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.errors import ArmctlError, PlanningError
from armctl.model.arm import MM_PER_DEG
from armctl.text import fmt_joint

__all__ = ["JointPath", "check_samples", "MAX_STEP"]

# Consecutive samples of a path differ by at most this much (rad) in every joint: a larger step is a jump (a
# branch change, a glitch), not a path. The same threshold as the IK tracking's branch-jump check.
MAX_STEP = math.radians(20.0)
# A sample this close (rad) to a joint limit touches it.
_TOUCH = 1e-9
# Without parameters, samples closer together than this fraction of the path's length are thinned out.
_MIN_SPACING = 1e-4
# The smoothing weight search: a factor of 10³ per bracketing step, then this many bisections of its logarithm.
_BRACKET, _BISECTIONS = 1e3, 14
# Weights over u ∈ [0, 1]; the spline's smoothing length is about weight^¼ of the path: from ≪ a sample
# spacing (interpolation, in effect) to several path lengths (a straight line), starting at 1 % of the path.
_MIN_WEIGHT, _FIRST_WEIGHT, _MAX_WEIGHT = 1e-24, 1e-8, 1e4


def check_samples(
    q: ArrayLike,
    source: str = "path",
    error: type[ArmctlError] = PlanningError,
    joint_names: Sequence[str] | None = None,
    prismatic: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """``q`` as (N, n) float samples of a continuous path, or ``error`` naming ``source``, the sample and the
    joint: a non-finite value, or a step over :data:`MAX_STEP` between consecutive samples (``prismatic`` (n,)
    bool, default none: those joints' q is m, their step limit as many mm as MAX_STEP is degrees)."""
    Q = np.asarray(q, dtype=float)
    if Q.ndim != 2 or len(Q) < 2 or Q.shape[1] < 1:
        raise ValueError(f"a path needs samples of shape (N ≥ 2, n), got {Q.shape}")

    def name(j: int) -> str:
        return joint_names[j] if joint_names is not None else f"joint {j + 1}"

    bad = ~np.isfinite(Q)
    if np.any(bad):
        i, j = map(int, np.argwhere(bad)[0])
        raise error(f"{source}: sample {i}: {name(j)} is {Q[i, j]} (not a number): the path cannot be timed")
    slides = np.zeros(Q.shape[1], dtype=bool) if prismatic is None else np.asarray(prismatic, dtype=bool)
    limit = np.where(slides, MAX_STEP * MM_PER_DEG, MAX_STEP)  # 20 deg; 20 mm on a prismatic joint
    step = np.abs(np.diff(Q, axis=0))
    if np.any(step > limit):
        i, j = map(int, np.argwhere(step > limit)[0])
        raise error(
            f"{source}: sample {i + 1}: {name(j)} jumps {fmt_joint(step[i, j], slides[j], '.1f')} from the previous "
            f"sample (more than {fmt_joint(limit[j], slides[j], '.0f')}): the path is not continuous, it cannot be "
            "timed"
        )
    return Q


def _spread(Q: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Which samples (N,) to keep so that consecutive ones lie at least :data:`_MIN_SPACING` of the path's
    length apart (the first and the last always kept)."""
    step = np.linalg.norm(np.diff(Q, axis=0), axis=1)
    length = float(step.sum())
    keep = np.zeros(len(Q), dtype=bool)
    keep[0] = True
    if length == 0.0:
        return keep
    gap, last = _MIN_SPACING * length, 0
    for i in range(1, len(Q)):
        if np.linalg.norm(Q[i] - Q[last]) >= gap:
            keep[i], last = True, i
    if not keep[-1]:  # the end: it replaces the last kept sample if that lies too close to it
        if last > 0 and np.linalg.norm(Q[-1] - Q[last]) < gap:
            keep[last] = False
        keep[-1] = True
    return keep


class JointPath:
    """Joints ``q(s)`` (n,) rad for ``s`` in :attr:`interval`, a cubic spline (C²).

    ``samples_s`` (N,): the parameters of the samples it was made from; ``deviation`` (n,) rad: the largest
    distance of the path from those samples, per joint (0 through them).
    """

    def __init__(self, spline: object, interval: tuple[float, float], samples_s: ArrayLike, deviation: ArrayLike):
        # a scipy piecewise polynomial over u ∈ [0, 1], u = (s − s0) / (s1 − s0), and its two derivatives
        self._derivatives = [spline, spline.derivative(1), spline.derivative(2)]  # type: ignore[attr-defined]
        self.interval = (float(interval[0]), float(interval[1]))
        self.samples_s = np.asarray(samples_s, dtype=float)
        self.deviation = np.asarray(deviation, dtype=float)
        self.n = int(np.shape(spline.c)[2])  # type: ignore[attr-defined]

    @classmethod
    def line(cls, q_start: ArrayLike, q_goal: ArrayLike) -> JointPath:
        """The straight joint-space line ``q_start + s·(q_goal − q_start)``, s ∈ [0, 1]."""
        from scipy.interpolate import CubicSpline

        Q = np.vstack([np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)])
        return cls(CubicSpline([0.0, 1.0], Q, axis=0), (0.0, 1.0), [0.0, 1.0], np.zeros(Q.shape[1]))

    @classmethod
    def from_samples(
        cls,
        q: ArrayLike,
        s: ArrayLike | None = None,
        *,
        tolerance: float | ArrayLike = 0.0,
        bounds: tuple[ArrayLike, ArrayLike] | None = None,
        error: type[ArmctlError] = PlanningError,
        source: str = "path",
        joint_names: Sequence[str] | None = None,
        prismatic: ArrayLike | None = None,
    ) -> JointPath:
        """The path through samples ``q`` (N, n) rad at parameters ``s`` (N,), strictly increasing (default: the
        joint-space arc length, keeping only samples at least :data:`_MIN_SPACING` of the path's length apart:
        samples closer than that, as a plan's first and last ticks are, carry no geometry but their noise).

        ``tolerance`` (rad: one for all, (n,) per joint or (N, n) per sample) > 0: the smoothest cubic spline
        within it of every sample, for measured samples; 0: the interpolating cubic spline (not-a-knot).
        ``bounds`` (lower (n,), upper (n,)) rad, the joint limits, keep the path within them where its samples
        touch them (IK holding a joint at its limit, an arm resting on a stop): a smoothed joint is fitted to its
        samples moved inside the limits by its tolerance (at most a quarter of its range), an interpolated one
        that touches a limit by the shape-preserving cubic (PCHIP, Fritsch & Carlson 1980: it never overshoots
        its samples, at the price of a second derivative that jumps at the samples). Bad samples raise
        ``error`` (:func:`check_samples`, given ``joint_names`` and ``prismatic``).
        """
        from scipy.interpolate import CubicSpline, PchipInterpolator, PPoly

        Q = check_samples(q, source, error, joint_names, prismatic)
        tol = np.broadcast_to(np.asarray(tolerance, dtype=float), Q.shape)  # scalar, (n,) or (N, n)
        if np.any(tol < 0) or not np.all(np.isfinite(tol)):
            raise ValueError(f"tolerance must be finite and ≥ 0, got {tolerance!r}")
        if s is None:
            keep = _spread(Q)
            Q, tol = Q[keep], tol[keep]
            if len(Q) < 2:
                raise error(f"{source}: every sample is the same: there is no path to time")
            S = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Q, axis=0), axis=1))])
        else:
            S = np.asarray(s, dtype=float)
            if S.shape != (len(Q),) or not np.all(np.isfinite(S)) or np.any(np.diff(S) <= 0):
                raise ValueError(f"s must be ({len(Q)},) finite and strictly increasing")
        s0, s1 = float(S[0]), float(S[-1])
        u = (S - s0) / (s1 - s0)
        lower, upper = (None, None) if bounds is None else (np.asarray(b, dtype=float) for b in bounds)
        if np.all(tol == 0.0) or len(Q) < 5:
            spline = CubicSpline(u, Q, axis=0)
            if lower is not None and upper is not None and len(Q) > 2:
                touching = np.any((Q - lower <= _TOUCH) | (upper - Q <= _TOUCH), axis=0)
                if np.any(touching):
                    c = spline.c.copy()
                    for j in np.flatnonzero(touching):
                        c[:, :, j] = PchipInterpolator(u, Q[:, j]).c
                    spline = PPoly(c, u)
            return cls(spline, (s0, s1), S, np.zeros(Q.shape[1]))
        fitted = Q
        if lower is not None and upper is not None:
            room = np.minimum(tol, (upper - lower) / 4.0)
            fitted = np.clip(Q, lower + room, upper - room)
        spline, _ = _smoothest_within(u, fitted, tol)
        deviation = np.max(np.abs(spline(u) - Q), axis=0)  # type: ignore[operator]
        return cls(spline, (s0, s1), S, deviation)

    def __call__(self, s: ArrayLike, order: int = 0) -> NDArray[np.float64]:
        """The path (order 0), or its first or second derivative with respect to s, at ``s`` (K,): (K, n)."""
        s0, s1 = self.interval
        u = np.clip((np.asarray(s, dtype=float) - s0) / (s1 - s0), 0.0, 1.0)
        return np.asarray(self._derivatives[order](u), dtype=float) / (s1 - s0) ** order


def _smoothest_within(
    u: NDArray[np.float64], Q: NDArray[np.float64], tol: NDArray[np.float64]
) -> tuple[object, NDArray[np.float64]]:
    """Per joint, the natural cubic smoothing spline of ``Q[:, j]`` over ``u`` with the largest weight whose
    residuals all stay within ``tol[:, j]`` (N,) (interpolating where that is all 0), as one piecewise polynomial."""
    from scipy.interpolate import PPoly

    smoother = _Smoother(u)
    values, second = np.empty_like(Q), np.zeros_like(Q)
    for j in range(Q.shape[1]):
        values[:, j], second[1:-1, j] = smoother.smoothest_within(Q[:, j], tol[:, j])
    deviation = np.max(np.abs(values - Q), axis=0)
    h = np.diff(u)[:, None]
    coefficients = np.stack(
        [
            (second[1:] - second[:-1]) / (6.0 * h),
            second[:-1] / 2.0,
            np.diff(values, axis=0) / h - h * (2.0 * second[:-1] + second[1:]) / 6.0,
            values[:-1],
        ]
    )
    return PPoly(coefficients, u), deviation


class _Smoother:
    """The natural cubic smoothing spline over knots ``u`` (N ≥ 3), by Reinsch's algorithm (Green & Silverman,
    "Nonparametric Regression and Generalized Linear Models", 1994, §2.3): for a weight α it minimises
    Σ (y_i − f(u_i))² + α ∫ f''² du by solving (R + α QᵀQ) γ = Qᵀy, a banded system, for the second derivatives γ
    at the interior knots; the fitted values are f = y − α Q γ."""

    def __init__(self, u: NDArray[np.float64]) -> None:
        h = np.diff(u)
        self.a, self.c = 1.0 / h[:-1], 1.0 / h[1:]  # Q's column j: rows j, j+1, j+2 hold a_j, b_j, c_j
        self.b = -self.a - self.c
        m = len(h) - 1
        self.r_diag, self.r_off = (h[:-1] + h[1:]) / 3.0, h[1:-1] / 6.0
        a, b, c = self.a, self.b, self.c
        self.qq0 = a * a + b * b + c * c
        self.qq1 = b[:-1] * a[1:] + c[:-1] * b[1:]
        self.qq2 = c[:-2] * a[2:]
        self.m = m

    def _q(self, gamma: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.zeros(self.m + 2)
        out[:-2] += self.a * gamma
        out[1:-1] += self.b * gamma
        out[2:] += self.c * gamma
        return out

    def smoothest_within(
        self, y: NDArray[np.float64], tol: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The fit (values, interior second derivatives) with the largest weight (within a factor
        ``_BRACKET ** 2 ** -_BISECTIONS``) whose residuals all stay within ``tol`` (N,); interpolating for 0."""
        best = self.fit(y, 0.0)
        if np.all(tol <= 0.0):
            return best

        def within(weight: float) -> bool:
            nonlocal best
            try:
                fit = self.fit(y, weight)
            except np.linalg.LinAlgError:  # a weight this large is past what float64 resolves: too smooth
                return False
            ok = bool(np.all(np.abs(fit[0] - y) <= tol))
            if ok and weight > largest_ok:
                best = fit
            return ok

        largest_ok = 0.0
        # bracket [lo, hi]: lo within the tolerance, hi beyond it, a factor _BRACKET apart
        lo = hi = _FIRST_WEIGHT
        if within(lo):
            largest_ok = lo
            while hi < _MAX_WEIGHT:
                hi = lo * _BRACKET
                if not within(hi):
                    break
                largest_ok = lo = hi
            else:
                return best  # a straight line fits (nearly) within the tolerance
        else:
            while lo > _MIN_WEIGHT:
                lo = hi / _BRACKET
                if within(lo):
                    largest_ok = lo
                    break
                hi = lo
            else:
                return best  # only the interpolating spline fits
        for _ in range(_BISECTIONS):
            mid = math.sqrt(lo * hi)
            if within(mid):
                largest_ok = lo = mid
            else:
                hi = mid
        return best

    def fit(self, y: NDArray[np.float64], weight: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Fitted values (N,) and interior second derivatives (N − 2,) for data ``y`` (N,) and weight α ≥ 0."""
        from scipy.linalg import solveh_banded

        m = self.m
        bands = np.zeros((3, m))
        bands[2] = self.r_diag + weight * self.qq0
        bands[1, 1:] = self.r_off + weight * self.qq1
        bands[0, 2:] = weight * self.qq2
        rhs = self.a * y[:-2] + self.b * y[1:-1] + self.c * y[2:]
        gamma = solveh_banded(bands, rhs, check_finite=False)
        return y - weight * self._q(gamma), gamma
