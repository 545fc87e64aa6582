"""The compiled inner loop of :mod:`armctl.kinematics.ik` (numba): chain FK and Jacobian, pose error, damped step, searches.

Everything here works on plain float64 arrays in rad and m, one goal at a time, without allocating per iteration;
:func:`armctl.kinematics.ik.solve` and :func:`armctl.kinematics.ik.solve_batch` validate their inputs, call :func:`solve_goal` or
:func:`solve_goals`, and classify failures. The maths is that of :mod:`armctl.kinematics.chain` and :mod:`armctl.kinematics.ik`:

* the chain ``T_tool = M_0 · Rz(θ_1) · M_1 · … · Rz(θ_n) · M_n`` (``arm.chain_constants``, ``θ_i = q_i + offset_i``),
  joint i turning about the z axis of the partial product before ``Rz(θ_i)``; Jacobian columns
  ``[z_i × (E − P_i); z_i]``. A prismatic joint (``slide[i]``) has the factor ``Rz(offset_i)·Tz(q_i)`` instead,
  Jacobian column ``[z_i; 0]``, and is never wrapped by whole turns (q in m). The constants are rigid transforms (bottom row 0 0 0 1), as ``chain_constants`` builds;
* the pose error ``[p_goal − p; rotvec(R_goal · Rᵀ)]``, with the symmetric-part axis beyond ~174°;
* the Levenberg–Marquardt step ``(Jᵀ W² J + λ I) Δq = Jᵀ W² e``, by Gaussian elimination with partial pivoting.

Compiled with ``cache=True``: the first call in a fresh environment compiles (seconds), later processes load the
machine code from ``__pycache__``. Importing this module imports numba; ``import armctl`` does not.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = [
    "chain_fk_jacobian",
    "chain_fk_jacobian_slides",
    "pose_error",
    "pushes_limit",
    "solve_goal",
    "solve_goals",
    "INFO_SIZE",
    "ITERATIONS",
    "SEARCHES",
    "COST",
    "CAPPED",
    "CONVERGED",
    "POS_ERR",
    "ROT_ERR",
    "AT_LIMIT",
    "DONE",
    "NEEDS_STARTS",
]

_TWO_PI = 2.0 * math.pi
_LIMIT_TOL = 1e-12  # as Arm.within_limits
# Levenberg–Marquardt damping schedule: shrink after a good step, grow after a rejected one; a search whose damping
# passes _LAMBDA_GIVE_UP, or whose accepted steps stop lowering the error, has stalled.
_LAMBDA_DOWN, _LAMBDA_UP, _LAMBDA_MIN, _LAMBDA_GIVE_UP = 0.2, 4.0, 1e-12, 1e6
# A search whose error has not halved over the last _PATIENCE iterations restarts: a fresh start is cheaper.
_PATIENCE, _SLOW = 10, 0.5

# The per-goal record ``info`` (INFO_SIZE,) float64 that solve_goal reads and writes: counts, best cost, flags
# (0/1), and the masked error norms of the best q. Start it as zeros with COST = inf. AT_LIMIT, set when the goal
# was not reached: the best q's undamped step (λ = _CLASSIFY_DAMPING) pushes a joint at a limit further out.
ITERATIONS, SEARCHES, COST, CAPPED, CONVERGED, POS_ERR, ROT_ERR, AT_LIMIT = range(8)
INFO_SIZE = 8
_CLASSIFY_DAMPING = 1e-9
# What solve_goal returns: finished (converged, or every search tried), or stopped for want of random starts.
DONE, NEEDS_STARTS = 0, 1

_jit = numba.njit(cache=True, nogil=True)


# ------------------------------------------------------------------------------------------- kinematics


@_jit
def _chain_into(M, offset, slide, q, T, J, P):
    """Tool pose into T (4, 4), Jacobian into J (6, n); P (n, 3) is scratch for the joint origins."""
    n = q.shape[0]
    for r in range(4):
        for k in range(4):
            T[r, k] = M[0, r, k]
    F = np.empty((4, 4))
    for i in range(n):
        for r in range(3):
            J[3 + r, i] = T[r, 2]
            P[i, r] = T[r, 3]
        theta = offset[i] if slide[i] else q[i] + offset[i]
        c, s = math.cos(theta), math.sin(theta)
        for k in range(4):  # F = Rz(θ_i) · M_i: rows 0 and 1 mix
            F[0, k] = c * M[i + 1, 0, k] - s * M[i + 1, 1, k]
            F[1, k] = s * M[i + 1, 0, k] + c * M[i + 1, 1, k]
            F[2, k] = M[i + 1, 2, k]
            F[3, k] = M[i + 1, 3, k]
        if slide[i]:  # F = Rz(θ_i) · Tz(q_i) · M_i: M_i's bottom row is 0 0 0 1, so only its z translation moves
            F[2, 3] += q[i]
        for r in range(3):  # T ← T · F; T's bottom row stays 0 0 0 1
            t0, t1, t2, t3 = T[r, 0], T[r, 1], T[r, 2], T[r, 3]
            for k in range(4):
                T[r, k] = t0 * F[0, k] + t1 * F[1, k] + t2 * F[2, k] + t3 * F[3, k]
    for i in range(n):
        zx, zy, zz = J[3, i], J[4, i], J[5, i]
        if slide[i]:  # [z_i; 0]
            J[0, i], J[1, i], J[2, i] = zx, zy, zz
            J[3, i] = J[4, i] = J[5, i] = 0.0
            continue
        rx, ry, rz = T[0, 3] - P[i, 0], T[1, 3] - P[i, 1], T[2, 3] - P[i, 2]
        J[0, i] = zy * rz - zz * ry
        J[1, i] = zz * rx - zx * rz
        J[2, i] = zx * ry - zy * rx


@_jit
def chain_fk_jacobian(M, offset, q):
    """Tool pose (4, 4) and geometric Jacobian (6, n) of one configuration ``q`` (n,) of revolute joints: as
    :func:`armctl.kinematics.chain.fk_and_jacobian`, from ``M = arm.chain_constants``, ``offset = arm.dh_theta_offset``."""
    return chain_fk_jacobian_slides(M, offset, np.zeros(q.shape[0], dtype=np.bool_), q)


@_jit
def chain_fk_jacobian_slides(M, offset, slide, q):
    """:func:`chain_fk_jacobian` with prismatic joints where ``slide`` (n,) bool (``arm.prismatic``) is True."""
    n = q.shape[0]
    T, J = np.empty((4, 4)), np.empty((6, n))
    _chain_into(M, offset, slide, q, T, J, np.empty((n, 3)))
    return T, J


@_jit
def _pose_error_into(T_goal, T, e):
    """``[p_goal − p; rotvec(R_goal · Rᵀ)]`` into e (6,), as :func:`armctl.kinematics.ik.pose_error`."""
    R = np.empty((3, 3))
    for a in range(3):
        e[a] = T_goal[a, 3] - T[a, 3]
        for b in range(3):
            R[a, b] = T_goal[a, 0] * T[b, 0] + T_goal[a, 1] * T[b, 1] + T_goal[a, 2] * T[b, 2]
    x, y, z = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    s2 = math.sqrt(x * x + y * y + z * z)  # 2 sin θ
    c2 = R[0, 0] + R[1, 1] + R[2, 2] - 1.0  # 2 cos θ
    theta = math.atan2(s2, c2)
    if c2 >= -1.99:
        scale = theta / s2 if s2 > 1e-12 else 0.5 + theta * theta / 12.0
        e[3], e[4], e[5] = scale * x, scale * y, scale * z
        return
    # beyond ~174° the skew part loses precision: (R + Rᵀ)/2 = cos θ·I + (1 − cos θ)·n nᵀ, whose column of the
    # largest diagonal entry, less cos θ·e_k, is parallel to n; the skew part (2 sin θ · n) gives the sign.
    k = 0
    if R[1, 1] > R[k, k]:
        k = 1
    if R[2, 2] > R[k, k]:
        k = 2
    u = np.empty(3)
    for a in range(3):
        u[a] = (R[a, k] + R[k, a]) * 0.5
    u[k] -= math.cos(theta)
    norm = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    dot = u[0] * x + u[1] * y + u[2] * z
    f = (-theta if dot < 0.0 else theta) / norm
    e[3], e[4], e[5] = f * u[0], f * u[1], f * u[2]


@_jit
def pose_error(T_goal, T):
    """``[p_goal − p; rotvec(R_goal · Rᵀ)]`` (6,) of two (4, 4) poses: :func:`armctl.kinematics.ik.pose_error`, compiled."""
    e = np.empty(6)
    _pose_error_into(T_goal, T, e)
    return e


@_jit
def _cost(e, w2):
    c = 0.0
    for a in range(6):
        c += w2[a] * e[a] * e[a]
    return c


@_jit
def _error_norms(e, w):
    """Position and rotation error norms over the masked components (w > 0)."""
    pos = rot = 0.0
    for a in range(3):
        if w[a] > 0.0:
            pos += e[a] * e[a]
        if w[3 + a] > 0.0:
            rot += e[3 + a] * e[3 + a]
    return math.sqrt(pos), math.sqrt(rot)


# ------------------------------------------------------------------------------------------------ steps


@_jit
def _damped_step_into(J, e, w2, lam, blocked, H, g, dq):
    """Δq into dq solving ``(Jᵀ W² J + λ I) Δq = Jᵀ W² e`` with the ``blocked`` joints' columns of J zeroed."""
    n = J.shape[1]
    for a in range(n):
        ga = 0.0
        for k in range(6):
            ga += J[k, a] * w2[k] * e[k]
        g[a] = 0.0 if blocked[a] else ga
        for b in range(a, n):
            h = 0.0
            if not (blocked[a] or blocked[b]):
                for k in range(6):
                    h += J[k, a] * w2[k] * J[k, b]
            H[a, b] = h
            H[b, a] = h
        H[a, a] += lam
    for col in range(n):  # Gaussian elimination with partial pivoting, as LAPACK's gesv
        p = col
        for r in range(col + 1, n):
            if abs(H[r, col]) > abs(H[p, col]):
                p = r
        if p != col:
            for c in range(col, n):
                H[col, c], H[p, c] = H[p, c], H[col, c]
            g[col], g[p] = g[p], g[col]
        for r in range(col + 1, n):
            f = H[r, col] / H[col, col]
            for c in range(col + 1, n):
                H[r, c] -= f * H[col, c]
            g[r] -= f * g[col]
    for r in range(n - 1, -1, -1):
        s = g[r]
        for c in range(r + 1, n):
            s -= H[r, c] * dq[c]
        dq[r] = s / H[r, r]


@_jit
def _mark_blocked(lower, upper, q, dq, blocked):
    """Mark the joints at a limit whose step would push further out; True if any."""
    found = False
    for j in range(q.shape[0]):
        blocked[j] = (q[j] <= lower[j] + 1e-12 and dq[j] < 0.0) or (q[j] >= upper[j] - 1e-12 and dq[j] > 0.0)
        found |= blocked[j]
    return found


@_jit
def pushes_limit(J, e, w2, lam, q, lower, upper):
    """True if the damped step (λ = ``lam``) from ``q`` would push a joint at a limit further out."""
    n = q.shape[0]
    blocked = np.empty(n, dtype=np.bool_)
    for j in range(n):
        blocked[j] = False
    dq = np.empty(n)
    _damped_step_into(J, e, w2, lam, blocked, np.empty((n, n)), np.empty(n), dq)
    return _mark_blocked(lower, upper, q, dq, blocked)


@_jit
def _wrap(x, lower):
    """The equivalent angle in [lower, lower + 2π): same pose, no clipping."""
    return lower + np.mod(x - lower, _TWO_PI)


@_jit
def _project_into(lower, upper, slide, q, out):
    """The nearest in-limit angles: wrap by whole turns, then clip to the angularly nearer limit (a prismatic
    joint: clipped)."""
    for j in range(q.shape[0]):
        if slide[j]:
            out[j] = min(max(q[j], lower[j]), upper[j])
            continue
        r = _wrap(q[j], lower[j])
        if r > upper[j]:
            r = upper[j] if r - upper[j] <= lower[j] + _TWO_PI - r else lower[j]
        out[j] = r


@_jit
def _within(lower, upper, q):
    for j in range(q.shape[0]):  # noqa: SIM110 (numba compiles the loop, not a generator)
        if not (q[j] >= lower[j] - _LIMIT_TOL and q[j] <= upper[j] + _LIMIT_TOL):
            return False
    return True


# --------------------------------------------------------------------------------------------- searches


@_jit
def _descend(M, offset, slide, lower, upper, T_goal, w, q_start, limit, projected, pos_tol, rot_tol, damping):
    """One Levenberg–Marquardt descent from ``q_start``; ``projected`` keeps every iterate within the limits.

    Returns ``(q, e, J, cost, iterations, converged, capped)``."""
    n = q_start.shape[0]
    w2 = np.empty(6)
    for a in range(6):
        w2[a] = w[a] * w[a]
    q, q_try, dq, g = q_start.copy(), np.empty(n), np.empty(n), np.empty(n)
    T, T_try, H, P = np.empty((4, 4)), np.empty((4, 4)), np.empty((n, n)), np.empty((n, 3))
    J, J_try, e, e_try = np.empty((6, n)), np.empty((6, n)), np.empty(6), np.empty(6)
    blocked = np.empty(n, dtype=np.bool_)
    _chain_into(M, offset, slide, q, T, J, P)
    _pose_error_into(T_goal, T, e)
    cost = _cost(e, w2)
    lam = min(damping, max(cost, _LAMBDA_MIN))  # small errors need little damping
    history = np.empty(max(limit, 0) + 1)  # history[k]: the cost after k iterations
    history[0] = cost
    for iteration in range(limit + 1):
        pos, rot = _error_norms(e, w)
        if pos < pos_tol and rot < rot_tol:
            return q, e, J, cost, iteration, True, False
        if iteration == limit:
            break
        for j in range(n):
            blocked[j] = False
        _damped_step_into(J, e, w2, lam, blocked, H, g, dq)
        if projected:
            if _mark_blocked(lower, upper, q, dq, blocked):
                _damped_step_into(J, e, w2, lam, blocked, H, g, dq)
            for j in range(n):
                q_try[j] = q[j] + dq[j]
            _project_into(lower, upper, slide, q_try, q_try)
        else:
            for j in range(n):
                q_try[j] = q[j] + dq[j] if slide[j] else _wrap(q[j] + dq[j], lower[j])
        _chain_into(M, offset, slide, q_try, T_try, J_try, P)
        _pose_error_into(T_goal, T_try, e_try)
        cost_try = _cost(e_try, w2)
        if cost_try < cost:
            q, q_try, J, J_try, e, e_try, cost = q_try, q, J_try, J, e_try, e, cost_try
            lam = max(lam * _LAMBDA_DOWN, _LAMBDA_MIN)
        else:
            lam *= _LAMBDA_UP
            if lam > _LAMBDA_GIVE_UP:
                return q, e, J, cost, iteration + 1, False, False
        history[iteration + 1] = cost
        if iteration + 1 >= _PATIENCE and cost > _SLOW * history[iteration + 1 - _PATIENCE]:
            return q, e, J, cost, iteration + 1, False, False  # too slow: better to restart
    return q, e, J, cost, limit, False, True


@_jit
def solve_goal(
    M,
    offset,
    slide,
    lower,
    upper,
    dh_a,
    reach_d,
    base,
    tool,
    T_goal,
    w,
    q0,
    starts,
    pos_tol,
    rot_tol,
    max_iterations,
    polish_iterations,
    max_searches,
    damping,
    best_q,
    best_e,
    best_J,
    info,
):
    """The searches of :func:`armctl.kinematics.ik.solve` for one goal; the best end goes to best_q/best_e/best_J and info.

    Search 1 starts from ``q0`` (projected into the limits), search k > 1 from
    ``lower + (upper − lower) · starts[k − 2]`` (``starts`` (m, n) uniform in [0, 1)). ``info`` (see INFO_SIZE) is
    read on entry: a call that returned NEEDS_STARTS (every row of ``starts`` used, searches left) resumes where it
    stopped when called again with more rows. A goal farther from the base than the chain can reach (and a mask
    that weighs all of x, y, z) gets one search (``reach_d`` (n,): each row's largest |d|, ``arm.reach_d``).
    """
    n = q0.shape[0]
    reach = math.sqrt(tool[0, 3] ** 2 + tool[1, 3] ** 2 + tool[2, 3] ** 2)
    for j in range(n):
        reach += abs(dh_a[j]) + abs(reach_d[j])
    dx, dy, dz = T_goal[0, 3] - base[0, 3], T_goal[1, 3] - base[1, 3], T_goal[2, 3] - base[2, 3]
    if math.sqrt(dx * dx + dy * dy + dz * dz) > reach + pos_tol and min(w[0], w[1], w[2]) > 0.0:
        max_searches = 1  # out of reach: one search
    done, iterations = int(info[SEARCHES]), int(info[ITERATIONS])
    start, nearest = np.empty(n), np.empty(n)
    free, projected, evaluate = np.bool_(False), np.bool_(True), np.int64(0)  # not literals: one _descend build
    while done < max_searches:
        if done == 0:
            _project_into(lower, upper, slide, q0, start)
        elif done - 1 < starts.shape[0]:
            for j in range(n):
                start[j] = lower[j] + (upper[j] - lower[j]) * starts[done - 1, j]
        else:
            info[SEARCHES], info[ITERATIONS] = done, iterations
            return NEEDS_STARTS
        done += 1
        q, e, J, cost, its, converged, capped = _descend(
            M, offset, slide, lower, upper, T_goal, w, start, max_iterations, free, pos_tol, rot_tol, damping
        )
        iterations += its
        if converged and not _within(lower, upper, q):  # polish from the nearest in-limit point
            _project_into(lower, upper, slide, q, nearest)
            q, e, J, cost, its, converged, capped = _descend(
                M,
                offset,
                slide,
                lower,
                upper,
                T_goal,
                w,
                nearest,
                polish_iterations,
                projected,
                pos_tol,
                rot_tol,
                damping,
            )
            iterations += its
        converged = converged and _within(lower, upper, q)
        if not converged and not _within(lower, upper, q):  # a free search stalled outside: judge its nearest
            _project_into(lower, upper, slide, q, nearest)  # in-limit point (which may happen to be a solution); the
            # search keeps its own capped flag: evaluating a point is no iteration budget running out
            q, e, J, cost, its, converged, _ = _descend(
                M, offset, slide, lower, upper, T_goal, w, nearest, evaluate, projected, pos_tol, rot_tol, damping
            )
        if converged or done == 1 or cost < info[COST]:
            for j in range(n):
                best_q[j] = q[j]
                for a in range(6):
                    best_J[a, j] = J[a, j]
            for a in range(6):
                best_e[a] = e[a]
            info[COST], info[CAPPED] = cost, 1.0 if capped else 0.0
            info[POS_ERR], info[ROT_ERR] = _error_norms(e, w)
        if converged:
            info[CONVERGED] = 1.0
            break
    info[SEARCHES], info[ITERATIONS] = done, iterations
    if not info[CONVERGED]:
        w2 = np.empty(6)
        for a in range(6):
            w2[a] = w[a] * w[a]
        info[AT_LIMIT] = 1.0 if pushes_limit(best_J, best_e, w2, _CLASSIFY_DAMPING, best_q, lower, upper) else 0.0
    return DONE


@_jit
def solve_goals(
    M,
    offset,
    slide,
    lower,
    upper,
    dh_a,
    reach_d,
    base,
    tool,
    T_goals,
    w,
    Q0,
    starts,
    pos_tol,
    rot_tol,
    max_iterations,
    polish_iterations,
    max_searches,
    damping,
    best_q,
    best_e,
    best_J,
    info,
):
    """:func:`solve_goal` for each goal i of T_goals (N, 4, 4) from Q0[i] with restarts ``starts[i]`` (N, m, n)
    (m ≥ max_searches − 1); results in row i of best_q (N, n), best_e (N, 6), best_J (N, 6, n), info (N, ·)."""
    for i in range(T_goals.shape[0]):
        solve_goal(
            M,
            offset,
            slide,
            lower,
            upper,
            dh_a,
            reach_d,
            base,
            tool,
            T_goals[i],
            w,
            Q0[i],
            starts[i],
            pos_tol,
            rot_tol,
            max_iterations,
            polish_iterations,
            max_searches,
            damping,
            best_q[i],
            best_e[i],
            best_J[i],
            info[i],
        )
