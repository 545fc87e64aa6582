"""Inverse kinematics: damped least squares (Levenberg–Marquardt) with joint limits, and the analytic two-link case.

Pose error is ``e = [p_goal − p; rotvec(R_goal · Rᵀ)]`` in the world frame (m, rad), weighted by a task mask
``W = diag(w_x, w_y, w_z, w_rx, w_ry, w_rz)``. Each iteration solves the damped normal equations

    (Jᵀ W² J + λ I) Δq = Jᵀ W² e,

the n × n form of the damped pseudo-inverse ``Δq = Jᵀ(J Jᵀ + λ I)⁻¹ e``; λ adapts (Levenberg–Marquardt): it shrinks
after a step that lowers the error and grows after one that does not (that step is rejected).

Each search runs in two phases. The free phase wraps the angles by whole turns but does not clip them, so it can
pass beyond a limit on its way to a solution. If it converges outside the limits, the projected phase continues
from the nearest in-limit point with every iterate projected onto the limits and a joint pressed against a limit
dropped from the step; a free phase that stalls outside is judged at its nearest in-limit point. So the returned
``q`` is always within limits and its error is the one reported. Searches that stall restart from random in-limit
configurations (deterministic for a given ``seed``). Unreachable goals are a result, never an exception.

The searches run compiled, in :mod:`armctl.kinematics._ik_kernel` (numba, imported on the first solve); this module
validates the inputs, draws the random restarts from numpy's generator and names the outcome.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.interrupts import InterruptibleKernels
from armctl.transforms import rotvec_from_matrix

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = [
    "IKStatus",
    "IKResult",
    "IKBatchResult",
    "solve",
    "solve_batch",
    "two_link_ik",
    "default_mask",
    "pose_error",
    "Task",
    "arm_task",
    "null_space_step",
    "limit_gradient",
    "TASK_COMPONENTS",
]


class IKStatus(Enum):
    """Why an IK solve ended."""

    CONVERGED = "converged"  # within tolerance
    UNREACHABLE = "unreachable"  # no search got there: outside the workspace, or no solution was found
    JOINT_LIMITS = "joint_limits"  # the best solution found is held back by joint limits
    SINGULAR = "singular"  # the best solution found sits at a singularity of the masked task
    ITERATION_LIMIT = "iteration_limit"  # still improving when the iteration budget ran out


_STATUS_BY_CODE = tuple(IKStatus)


@dataclass(frozen=True)
class IKResult:
    """Outcome of one solve. ``q`` (n,) rad is always within limits; the errors are of ``fk(q)`` (m, rad),
    over the task components the mask selects. ``searches`` counts the starts tried (1 = no restart)."""

    q: NDArray[np.float64]
    success: bool
    status: IKStatus
    iterations: int
    searches: int
    pos_err: float
    rot_err: float


@dataclass(frozen=True)
class IKBatchResult:
    """Outcome of N solves: ``q`` (N, n) rad, ``success``/``iterations``/``pos_err``/``rot_err`` (N,),
    ``status_codes`` (N,) indices into ``IKStatus`` (see :attr:`status`)."""

    q: NDArray[np.float64]
    success: NDArray[np.bool_]
    status_codes: NDArray[np.int8]
    iterations: NDArray[np.int64]
    searches: NDArray[np.int64]
    pos_err: NDArray[np.float64]
    rot_err: NDArray[np.float64]

    @property
    def status(self) -> list[IKStatus]:
        return [_STATUS_BY_CODE[c] for c in self.status_codes]

    def __len__(self) -> int:
        return len(self.q)

    def __getitem__(self, i: int) -> IKResult:
        return IKResult(
            self.q[i],
            bool(self.success[i]),
            _STATUS_BY_CODE[self.status_codes[i]],
            int(self.iterations[i]),
            int(self.searches[i]),
            float(self.pos_err[i]),
            float(self.rot_err[i]),
        )


# ------------------------------------------------------------------------------------------ shared pieces


def default_mask(arm: Arm) -> NDArray[np.float64]:
    """Task weights [x, y, z, rx, ry, rz]: the full pose for arms with 6+ joints, position only below that."""
    return np.ones(6) if arm.n >= 6 else np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])


TASK_COMPONENTS = ("x", "y", "z", "roll", "pitch", "yaw")


@dataclass(frozen=True)
class Task:
    """The task components an arm controls: a subset of :data:`TASK_COMPONENTS` (``x y z`` world position;
    ``roll pitch yaw`` the tool's orientation, ``pitch`` of a planar wrist on a vertical first joint being the
    tool's tilt in the arm's vertical plane), and how many orientation components it controls in all
    (``rotations``: may exceed the named ones where no axis names them)."""

    components: tuple[str, ...]
    rotations: int

    @property
    def full(self) -> bool:
        """True for an arm that controls the whole pose (6 components)."""
        return len(self.components) == 6

    def describe(self) -> str:
        named = [c for c in self.components]
        extra = self.rotations - sum(c in TASK_COMPONENTS[3:] for c in self.components)
        if extra > 0:
            named.append(f"{extra} of roll/pitch/yaw")
        return ", ".join(named)


def arm_task(arm: Arm, samples: int = 12) -> Task:
    """The task ``arm`` controls, from the rank of its Jacobian at ``samples`` random configurations (seeded):
    the position components whose rows are ever nonzero (all three if the position block has rank 3), then
    the orientation: the world axes about which it can turn when those are as many as the spare rank (a planar
    arm: yaw), else ``pitch`` for one spare rank on a vertical first joint carrying parallel horizontal joints
    (OM-X), else unnamed."""
    J = arm.jacobian(arm.random_q(np.random.default_rng(0), samples))
    rank = max(int(np.linalg.matrix_rank(j, tol=1e-9)) for j in J)
    if rank >= 6:
        return Task(TASK_COMPONENTS, 3)
    position_rank = max(int(np.linalg.matrix_rank(j[:3], tol=1e-9)) for j in J)
    moves = np.abs(J).max(axis=(0, 2)) > 1e-9  # (6,): which rows ever move
    position = [c for c, m in zip(TASK_COMPONENTS[:3], moves[:3]) if m or position_rank == 3]
    spare = rank - len(position)
    turning = [c for c, m in zip(("roll", "pitch", "yaw"), moves[3:]) if m]
    if len(turning) == spare:
        return Task(tuple(position + turning), spare)
    axes = J[:, 3:, :]  # (samples, 3, n): each joint's axis in the world
    first_vertical = bool(np.all(np.abs(np.abs(axes[:, 2, 0]) - 1.0) < 1e-9))
    distal = axes[:, :, 1:]
    planar_wrist = bool(
        np.all(np.abs(distal[:, 2, :]) < 1e-9)  # horizontal
        and np.all(np.linalg.norm(np.cross(distal[:, :, :1], distal, axis=1), axis=1) < 1e-9)  # parallel
    )
    if spare == 1 and first_vertical and planar_wrist:
        return Task(tuple(position + ["pitch"]), 1)
    return Task(tuple(position), spare)


def null_space_step(J: ArrayLike, mask: ArrayLike, gradient: ArrayLike, rcond: float = 1e-9) -> NDArray[np.float64]:
    """``gradient`` (n,) projected into the null space of the masked task: ``(I − J_w⁺ J_w) g`` with
    ``J_w = W·J`` (``J`` (6, n), ``mask`` (6,) weights), the pseudo-inverse by SVD (singular values below
    ``rcond`` × the largest count as zero). Moving along it leaves the task unchanged to first order."""
    Jw = np.asarray(mask, dtype=float)[:, None] * np.asarray(J, dtype=float)
    g = np.asarray(gradient, dtype=float)
    _, sv, Vt = np.linalg.svd(Jw, full_matrices=False)
    rank = int(np.sum(sv > rcond * max(float(sv[0]) if sv.size else 0.0, 1e-300)))
    V = Vt[:rank]
    return g - V.T @ (V @ g)


def limit_gradient(arm: Arm, q: ArrayLike, zone: float = 0.25) -> NDArray[np.float64]:
    """A direction (n,) rad away from the joint limits: for a joint within ``zone`` × its range of a limit, the
    depth into that zone (rad) pointing inwards; 0 elsewhere (the descent direction of ½ Σ depth²)."""
    q = np.asarray(q, dtype=float)
    band = zone * (arm.upper - arm.lower)
    return np.maximum(arm.lower + band - q, 0.0) - np.maximum(q - (arm.upper - band), 0.0)


def _mask(arm: Arm, mask: ArrayLike | None) -> NDArray[np.float64]:
    if mask is None:
        return default_mask(arm)
    w = np.array(mask, dtype=float).reshape(-1)
    values = w.tolist()  # checked in Python: six numbers, where numpy's per-call overhead would dominate
    if len(values) != 6 or not all(math.isfinite(v) and v >= 0.0 for v in values) or max(values) <= 0.0:
        raise ValueError(f"mask must be 6 finite non-negative weights [x, y, z, rx, ry, rz], not all 0; got {mask}")
    return w


def pose_error(T_goal: NDArray[np.float64], T: NDArray[np.float64]) -> NDArray[np.float64]:
    """``[p_goal − p; rotvec(R_goal · Rᵀ)]`` (..., 6) in the world frame, m and rad."""
    R_err = T_goal[..., :3, :3] @ np.swapaxes(T[..., :3, :3], -1, -2)
    if R_err.ndim == 2:
        rotvec = _rotvec_single(R_err)
    else:
        rotvec = rotvec_from_matrix(R_err)
    e = np.empty(R_err.shape[:-2] + (6,))
    e[..., :3] = T_goal[..., :3, 3] - T[..., :3, 3]
    e[..., 3:] = rotvec
    return e


def _rotvec_single(R: NDArray[np.float64]) -> NDArray[np.float64] | tuple[float, float, float]:
    """Rotation vector of one (3, 3) matrix with scalar arithmetic (few numpy calls); near π, the general one."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    x, y, z = r21 - r12, r02 - r20, r10 - r01
    s2 = math.sqrt(x * x + y * y + z * z)
    c2 = r00 + r11 + r22 - 1.0
    if c2 < -1.99:
        return rotvec_from_matrix(R)
    theta = math.atan2(s2, c2)
    scale = theta / s2 if s2 > 1e-12 else 0.5 + theta * theta / 12.0
    return scale * x, scale * y, scale * z


_KERNEL: InterruptibleKernels | None = None


def _kernel() -> InterruptibleKernels:
    """:mod:`armctl.kinematics._ik_kernel`, imported on first use (it imports numba, which ``import armctl`` must
    not), its calls interruptible by Ctrl-C (:mod:`armctl.interrupts`)."""
    global _KERNEL
    if _KERNEL is None:
        from armctl.kinematics import _ik_kernel as ik_kernel

        _KERNEL = InterruptibleKernels(ik_kernel)
    return _KERNEL


def _classify_failure(
    arm: Arm, J: NDArray[np.float64], w: NDArray[np.float64], at_limit: bool, hit_iteration_cap: bool
) -> IKStatus:
    """Why a failed solve's best point (``J`` its Jacobian) is not a solution. ``at_limit``: the kernel found that
    the point's (almost) undamped step pushes a joint at a limit further out."""
    if at_limit:
        return IKStatus.JOINT_LIMITS
    sv = np.linalg.svd(J[w > 0], compute_uv=False)
    if sv.size and sv[-1] < 1e-6 * max(sv[0], 1e-12) and sv.size <= arm.n:
        return IKStatus.SINGULAR
    return IKStatus.ITERATION_LIMIT if hit_iteration_cap else IKStatus.UNREACHABLE


def _all_finite(a: NDArray[np.float64]) -> bool:
    """``np.isfinite(a).all()`` for the few numbers of one pose or configuration, in a quarter of the time."""
    return all(map(math.isfinite, a.ravel().tolist()))


def _options(
    pos_tol: float, rot_tol: float, max_iterations: int, polish_iterations: int, max_searches: int, damping: float
) -> tuple[float, float, int, int, int, float]:
    """The solver options as the kernel takes them (exact Python types: one compiled signature)."""
    if max_iterations < 0 or polish_iterations < 0 or max_searches < 1:
        raise ValueError(
            "max_iterations and polish_iterations must be at least 0 and max_searches at least 1, got "
            f"{max_iterations}, {polish_iterations} and {max_searches}"
        )
    return (
        float(pos_tol),
        float(rot_tol),
        int(max_iterations),
        int(polish_iterations),
        int(max_searches),
        float(damping),
    )


def _kernel_arrays(arm: Arm) -> tuple[NDArray[np.float64] | NDArray[np.bool_], ...]:
    """The arm's arrays the kernel takes, in its argument order: chain constants, offsets, which joints are
    prismatic, limits, DH a, each row's largest |d|, base and tool."""
    return (
        arm.chain_constants,
        arm.dh_theta_offset,
        arm.prismatic,
        arm.lower,
        arm.upper,
        arm.dh_a,
        arm.reach_d,
        arm.base,
        arm.tool,
    )


# ----------------------------------------------------------------------------------------------- single


def solve(
    arm: Arm,
    T_goal: ArrayLike,
    q0: ArrayLike | None = None,
    mask: ArrayLike | None = None,
    seed: int | None = None,
    *,
    pos_tol: float = 1e-6,
    rot_tol: float = 1e-6,
    max_iterations: int = 60,
    polish_iterations: int = 10,
    max_searches: int = 200,
    damping: float = 1e-3,
) -> IKResult:
    """Solve ``fk(q) ≈ T_goal`` for one (4, 4) goal (m, rad).

    ``q0`` (n,) rad: the first start (default the home pose), e.g. the measured joints, so the nearest solution
    wins. ``mask``: 6 task weights [x, y, z, rx, ry, rz] (default :func:`default_mask`). ``pos_tol`` m and
    ``rot_tol`` rad: success thresholds on the masked error. ``max_iterations``: per phase of a search;
    ``max_searches``: starts in all (restarts are uniform in the limits, drawn from ``seed``). ``damping``: the
    initial λ (m²).

    Each search runs in two phases. The free phase iterates with angles wrapped by whole turns but not clipped,
    so it can pass through the region beyond a limit on its way to a solution (clipping there traps most searches
    on the boundary). If it converges outside the limits, the projected phase continues from the nearest in-limit
    point with every iterate inside the limits and blocked joints frozen. Only in-limit points are ever returned.
    """
    k = _kernel()
    T_goal = np.array(T_goal, dtype=float, order="C")  # a private copy in the layout the kernel was built for
    if T_goal.shape != (4, 4) or not _all_finite(T_goal):
        raise ValueError(f"T_goal must be a finite (4, 4) pose, got shape {T_goal.shape}")
    w = _mask(arm, mask)
    q = np.array(arm.home if q0 is None else q0, dtype=float, order="C")
    if q.shape != (arm.n,) or not _all_finite(q):
        raise ValueError(f"q0 must be finite with shape ({arm.n},), got {q.shape}")
    opts = _options(pos_tol, rot_tol, max_iterations, polish_iterations, max_searches, damping)
    n = arm.n
    best_q, best_e, best_J, info = np.empty(n), np.empty(6), np.empty((6, n)), np.zeros(k.INFO_SIZE)
    info[k.COST] = math.inf
    arrays = _kernel_arrays(arm)
    # The restarts are drawn only when the first search fails: the common warm start never seeds a generator.
    if k.solve_goal(*arrays, T_goal, w, q, np.empty((0, n)), *opts, best_q, best_e, best_J, info) == k.NEEDS_STARTS:
        starts = np.random.default_rng(seed).random((opts[4] - 1, n))  # = arm.random_q(rng) draw by draw, scaled
        k.solve_goal(*arrays, T_goal, w, q, starts, *opts, best_q, best_e, best_J, info)
    record = info.tolist()
    success = bool(record[k.CONVERGED])
    status = (
        IKStatus.CONVERGED
        if success
        else _classify_failure(arm, best_J, w, bool(record[k.AT_LIMIT]), bool(record[k.CAPPED]))
    )
    return IKResult(
        best_q,
        success,
        status,
        int(record[k.ITERATIONS]),
        int(record[k.SEARCHES]),
        record[k.POS_ERR],
        record[k.ROT_ERR],
    )


# ---------------------------------------------------------------------------------------------- batched

_STARTS_PER_CHUNK = 1 << 20  # random numbers drawn at a time for solve_batch's restarts (8 MB)


def solve_batch(
    arm: Arm,
    T_goals: ArrayLike,
    q0: ArrayLike | None = None,
    mask: ArrayLike | None = None,
    seed: int | None = None,
    *,
    pos_tol: float = 1e-6,
    rot_tol: float = 1e-6,
    max_iterations: int = 60,
    polish_iterations: int = 10,
    max_searches: int = 200,
    damping: float = 1e-3,
) -> IKBatchResult:
    """Solve N goals (N, 4, 4) at once in one compiled loop: the algorithm and options of :func:`solve`, per goal.

    ``q0``: (n,) for every goal or (N, n), default the home pose. Restarts draw from ``seed``: goal i takes the
    i-th block of ``max_searches − 1`` configurations of the generator's stream, so its result depends on its
    index, not on the other goals, and a batch of one gives :func:`solve`'s answer for the same seed.
    """
    k = _kernel()
    T_goals = np.require(np.asarray(T_goals, dtype=float), requirements=["C", "W"])
    if T_goals.ndim != 3 or T_goals.shape[1:] != (4, 4) or not np.all(np.isfinite(T_goals)):
        raise ValueError(f"T_goals must be finite (N, 4, 4) poses, got shape {T_goals.shape}")
    N, n = len(T_goals), arm.n
    w = _mask(arm, mask)
    start = np.asarray(arm.home if q0 is None else q0, dtype=float)
    if start.shape not in ((n,), (N, n)) or not np.all(np.isfinite(start)):
        raise ValueError(f"q0 must be finite with shape ({n},) or ({N}, {n}), got {start.shape}")
    Q0 = np.empty((N, n))  # C order (a copy of a broadcast is Fortran-ordered)
    Q0[:] = start
    opts = _options(pos_tol, rot_tol, max_iterations, polish_iterations, max_searches, damping)
    best_q, best_e, best_J = np.empty((N, n)), np.empty((N, 6)), np.empty((N, 6, n))
    info = np.zeros((N, k.INFO_SIZE))
    info[:, k.COST] = math.inf
    arrays = _kernel_arrays(arm)
    rng = np.random.default_rng(seed)
    per_goal = opts[4] - 1
    rows = max(1, _STARTS_PER_CHUNK // max(per_goal * n, 1))
    for lo in range(0, N, rows):
        hi = min(lo + rows, N)
        starts = rng.random((hi - lo, per_goal, n))
        k.solve_goals(
            *arrays,
            T_goals[lo:hi],
            w,
            Q0[lo:hi],
            starts,
            *opts,
            best_q[lo:hi],
            best_e[lo:hi],
            best_J[lo:hi],
            info[lo:hi],
        )
    success = info[:, k.CONVERGED] > 0
    codes = np.zeros(N, dtype=np.int8)
    for i in np.flatnonzero(~success):
        status = _classify_failure(arm, best_J[i], w, bool(info[i, k.AT_LIMIT]), bool(info[i, k.CAPPED]))
        codes[i] = _STATUS_BY_CODE.index(status)
    return IKBatchResult(
        best_q,
        success,
        codes,
        info[:, k.ITERATIONS].astype(np.int64),
        info[:, k.SEARCHES].astype(np.int64),
        info[:, k.POS_ERR].copy(),
        info[:, k.ROT_ERR].copy(),
    )


# --------------------------------------------------------------------------------------------- analytic


def two_link_ik(l1: float, l2: float, x: float, y: float) -> list[tuple[float, float]]:
    """Both elbow solutions ``(q1, q2)`` in rad of a planar two-link arm reaching (x, y) (m); [] if out of reach.

    Law of cosines: ``cos q2 = (x² + y² − l1² − l2²) / (2 l1 l2)``, ``q1 = atan2(y, x) − atan2(l2 sin q2,
    l1 + l2 cos q2)``. At the boundary of the workspace the two branches coincide and one solution is returned.

    >>> [tuple(round(v, 6) for v in s) for s in two_link_ik(1.0, 1.0, 1.0, 1.0)]
    [(0.0, 1.570796), (1.570796, -1.570796)]
    """
    r2 = x * x + y * y
    c2 = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if c2 > 1.0 + 1e-12 or c2 < -1.0 - 1e-12 or r2 == 0.0:
        return []
    c2 = min(1.0, max(-1.0, c2))
    solutions: list[tuple[float, float]] = []
    for sign in (1.0, -1.0):
        q2 = sign * math.acos(c2)
        q1 = math.atan2(y, x) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
        q1 = math.atan2(math.sin(q1), math.cos(q1))
        if not any(abs(q1 - a) < 1e-12 and abs(q2 - b) < 1e-12 for a, b in solutions):
            solutions.append((q1, q2))
    return solutions
