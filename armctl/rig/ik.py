"""IK for several end-effector goals at once: stacked tasks, damped least squares, every arm's limits respected.

Each goal is an arm's tool pose (4, 4) with 6 task weights ``w`` [x, y, z, rx, ry, rz] (default
:func:`armctl.kinematics.ik.default_mask` of that arm). The tasks stack into one error
``e = [e_1; …; e_k]`` (6k,) (each ``e_i = [p_goal − p; rotvec(R_goal Rᵀ)]``, :func:`armctl.kinematics.ik.pose_error`)
and one Jacobian ``J = [J_1; …; J_k]`` (6k, N_total) whose rows are zero for joints off a goal's path, so joints
shared by several paths (an arm carrying another) are solved jointly. Each iteration solves

    (Jᵀ W² J + λ I) Δq = Jᵀ W² e

and projects ``q + Δq`` onto the limits; a joint pressed against a limit and pushed beyond it is dropped from that
step. λ adapts (Levenberg–Marquardt): it shrinks after a step that lowers ``‖W e‖²`` and grows after one that does
not (that step is rejected). Joints on no goal's path keep their start values. A search that stalls restarts
from the best point so far with the joints on the unreached goals' paths drawn uniformly in their limits
(deterministic for a given ``seed``), so goals on separate joints are won one by one. Unreachable goals
are a result (``success`` False), never an exception.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.kinematics.ik import default_mask, pose_error
from armctl.rig.kinematics import traverse
from armctl.rig.tree import Rig, arm_frame_names

__all__ = ["RigIKResult", "solve_rig"]

_LAMBDA_MIN, _LAMBDA_MAX = 1e-12, 1e8


@dataclass(frozen=True)
class RigIKResult:
    """Outcome of a rig solve: ``q`` (N_total,) rad, always within limits; per-goal masked position (m) and
    rotation (rad) errors of ``fk(q)``, by arm name; ``searches`` counts the starts tried (1 = no restart)."""

    q: NDArray[np.float64]
    success: bool
    iterations: int
    searches: int
    pos_err: dict[str, float]
    rot_err: dict[str, float]


@dataclass(frozen=True)
class _Tasks:
    names: tuple[str, ...]
    frames: tuple[str, ...]
    goals: NDArray[np.float64]  # (k, 4, 4)
    weights: NDArray[np.float64]  # (k, 6)


def _tasks(rig: Rig, goals: Mapping[str, ArrayLike], weights: Mapping[str, ArrayLike] | None) -> _Tasks:
    if not goals:
        raise ValueError("no goals: give at least one arm's tool pose")
    unknown = sorted(set(goals) - set(rig.arm_names)) + sorted(set(weights or {}) - set(goals))
    if unknown:
        raise ValueError(
            f"rig {rig.name!r}: goal or weights for {unknown[0]!r}, which is not an arm with a goal "
            f"(arms: {', '.join(rig.arm_names)})"
        )
    names = tuple(goals)
    T = np.array([np.asarray(goals[n], dtype=float) for n in names])
    if T.shape != (len(names), 4, 4) or not np.all(np.isfinite(T)):
        raise ValueError("each goal must be a finite (4, 4) pose")
    w = []
    for n in names:
        given = None if weights is None else weights.get(n)
        wi = default_mask(rig.arm(n).arm) if given is None else np.asarray(given, dtype=float).reshape(-1)
        if wi.shape != (6,) or not np.all(np.isfinite(wi)) or np.any(wi < 0) or not np.any(wi > 0):
            raise ValueError(f"weights of {n!r} must be 6 finite non-negative numbers, not all 0; got {given}")
        w.append(wi)
    frames = tuple(arm_frame_names(n, rig.arm(n).arm)[-1] for n in names)
    return _Tasks(names, frames, T, np.array(w))


def _evaluate(
    rig: Rig, tasks: _Tasks, q: NDArray[np.float64], with_jacobian: bool
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Weighted stacked error W·e (6k,) and, if asked, weighted stacked Jacobian W·J (6k, N_total)."""
    poses = traverse(rig, q)
    T = np.array([poses.frames[f] for f in tasks.frames])
    e = (pose_error(tasks.goals, T) * tasks.weights).reshape(-1)
    if not with_jacobian:
        return e, None
    J = np.concatenate([poses.jacobian(f, rig.n) * w[:, None] for f, w in zip(tasks.frames, tasks.weights)])
    return e, J


def _errors(tasks: _Tasks, We: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-goal errors (m, rad) over the selected components, from the weighted error (weights divided out)."""
    e = We.reshape(-1, 6) / np.where(tasks.weights > 0, tasks.weights, 1.0)
    sel = tasks.weights > 0
    pos = np.sqrt(np.sum(np.where(sel[:, :3], e[:, :3] ** 2, 0.0), axis=1))
    rot = np.sqrt(np.sum(np.where(sel[:, 3:], e[:, 3:] ** 2, 0.0), axis=1))
    return pos, rot


def _search(
    rig: Rig,
    tasks: _Tasks,
    q: NDArray[np.float64],
    pos_tol: float,
    rot_tol: float,
    max_iterations: int,
    damping: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], int, bool]:
    """One LM search from ``q``: (best q, its weighted error, iterations, converged)."""
    lo, hi = rig.lower, rig.upper
    q = np.clip(q, lo, hi)
    e, J = _evaluate(rig, tasks, q, True)
    cost, lam = float(e @ e), damping
    for iteration in range(max_iterations):
        pos, rot = _errors(tasks, e)
        if np.all(pos <= pos_tol) and np.all(rot <= rot_tol):
            return q, e, iteration, True
        assert J is not None  # evaluated with the Jacobian after every accepted step
        g = J.T @ e
        H = J.T @ J
        free = np.ones(rig.n, dtype=bool)
        for _ in range(2):  # solve, drop the joints pushed beyond a limit they rest on, solve again
            A = np.where(np.outer(free, free), H, 0.0) + lam * np.eye(rig.n)
            dq = np.linalg.solve(A, np.where(free, g, 0.0))
            blocked = ((q <= lo + 1e-12) & (dq < 0)) | ((q >= hi - 1e-12) & (dq > 0))
            if not np.any(blocked & free):
                break
            free &= ~blocked
        q_new = np.clip(q + dq, lo, hi)
        e_new, J_new = _evaluate(rig, tasks, q_new, True)  # one traversal gives both: kept if the step is taken
        cost_new = float(e_new @ e_new)
        if cost_new < cost:
            q, cost, e, J = q_new, cost_new, e_new, J_new
            lam = max(lam / 10.0, _LAMBDA_MIN)
        else:
            lam *= 10.0
            if lam > _LAMBDA_MAX:
                break
    pos, rot = _errors(tasks, e)
    return q, e, max_iterations, bool(np.all(pos <= pos_tol) and np.all(rot <= rot_tol))


def solve_rig(
    rig: Rig,
    goals: Mapping[str, ArrayLike],
    q0: ArrayLike | None = None,
    weights: Mapping[str, ArrayLike] | None = None,
    seed: int | None = None,
    *,
    pos_tol: float = 1e-6,
    rot_tol: float = 1e-6,
    max_iterations: int = 100,
    max_searches: int = 50,
    damping: float = 1e-3,
) -> RigIKResult:
    """Solve every goal at once: ``goals`` maps arm names to tool poses (4, 4) in the world (m).

    ``q0`` (N_total,) rad: the first start (default the rig's home), e.g. the measured joints. ``weights`` maps
    arm names to 6 task weights (default :func:`~armctl.kinematics.ik.default_mask` of the arm). ``pos_tol`` m,
    ``rot_tol`` rad: success thresholds on each goal's selected error. ``max_iterations`` per search;
    ``max_searches`` starts in all. ``damping``: the initial λ.
    """
    tasks = _tasks(rig, goals, weights)
    start = np.array(rig.home if q0 is None else rig.as_q(q0), dtype=float)
    if not np.all(np.isfinite(start)):
        raise ValueError("q0 must be finite")
    if max_iterations < 1 or max_searches < 1 or not (math.isfinite(damping) and damping > 0):
        raise ValueError("max_iterations and max_searches must be ≥ 1 and damping > 0")
    paths = traverse(rig, start).paths
    on_path = np.zeros((len(tasks.names), rig.n), dtype=bool)  # (k, N_total): the joints on each goal's path
    for i, f in enumerate(tasks.frames):
        on_path[i, list(paths[f])] = True
    rng = np.random.default_rng(seed)
    best: tuple[float, NDArray[np.float64], NDArray[np.float64]] | None = None
    iterations = 0
    q_start, searches = start, 0
    for _ in range(max_searches):
        searches += 1
        q, e, its, converged = _search(rig, tasks, q_start, pos_tol, rot_tol, max_iterations, damping)
        iterations += its
        if best is None or float(e @ e) < best[0]:
            best = (float(e @ e), q, e)
        if converged:
            break
        # Restart from the best point so far with only the unreached goals' joints drawn anew, so goals already
        # reached (another arm's, on separate joints) stay reached and each goal needs only its own luck.
        pos, rot = _errors(tasks, best[2])
        missed = (pos > pos_tol) | (rot > rot_tol)
        redraw = np.any(on_path[missed], axis=0)
        q_start = np.where(redraw, rng.uniform(rig.lower, rig.upper), best[1])
    assert best is not None  # at least one search ran
    _, q, e = best
    pos, rot = _errors(tasks, e)
    success = bool(np.all(pos <= pos_tol) and np.all(rot <= rot_tol))
    return RigIKResult(
        q,
        success,
        iterations,
        searches,
        {n: float(p) for n, p in zip(tasks.names, pos)},
        {n: float(r) for n, r in zip(tasks.names, rot)},
    )
