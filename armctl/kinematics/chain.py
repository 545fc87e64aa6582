"""Forward kinematics and the geometric Jacobian of a DH chain (pure numpy, no I/O).

The chain functions take an :class:`~armctl.model.arm.Arm` (:func:`dh_transform` the DH parameters themselves) and joint
values in rad (m for a prismatic joint, whose q adds to the row's d while its θ stays at the row's offset), either one configuration ``q`` of shape (n,) or a batch ``Q`` of shape (N, n); results carry the batch
axis first. Poses are (4, 4) homogeneous float64 in
the world frame, lengths in m.

Forward kinematics concatenates the link transforms (Parent's "hierarchical model"):
``T_tool = T_base · A_1(q_1) · … · A_n(q_n) · T_tool_offset``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from armctl.model.arm import Arm, DHConvention

__all__ = ["dh_transform", "chain_constants", "fk", "fk_all", "fk_and_jacobian", "jacobian"]


def dh_transform(
    a: ArrayLike, alpha: ArrayLike, d: ArrayLike, theta: ArrayLike, convention: DHConvention | str = "standard"
) -> NDArray[np.float64]:
    """Link transform(s) (..., 4, 4) of DH parameters (broadcast together; m and rad).

    standard:  ``A = Rz(θ) · Tz(d) · Tx(a) · Rx(α)``
    modified:  ``A = Rx(α) · Tx(a) · Rz(θ) · Tz(d)``  (Craig; α and a are those of the previous link)

    >>> dh_transform(1.0, 0.0, 0.0, np.pi / 2)[:3, 3].round(12)
    array([0., 1., 0.])
    """
    a, alpha, d, theta = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (a, alpha, d, theta)))
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    A = np.zeros(a.shape + (4, 4))
    A[..., 3, 3] = 1.0
    if _is_modified(convention):
        A[..., 0, 0], A[..., 0, 1], A[..., 0, 3] = ct, -st, a
        A[..., 1, 0], A[..., 1, 1], A[..., 1, 2], A[..., 1, 3] = st * ca, ct * ca, -sa, -sa * d
        A[..., 2, 0], A[..., 2, 1], A[..., 2, 2], A[..., 2, 3] = st * sa, ct * sa, ca, ca * d
    else:
        A[..., 0, 0], A[..., 0, 1], A[..., 0, 2], A[..., 0, 3] = ct, -st * ca, st * sa, a * ct
        A[..., 1, 0], A[..., 1, 1], A[..., 1, 2], A[..., 1, 3] = st, ct * ca, -ct * sa, a * st
        A[..., 2, 1], A[..., 2, 2], A[..., 2, 3] = sa, ca, d
    return A


def _is_modified(convention: DHConvention | str) -> bool:
    return getattr(convention, "value", convention) == "modified"


def _link_transforms(arm: Arm, q: NDArray[np.float64]) -> NDArray[np.float64]:
    """(..., n, 4, 4) link transforms A_i(q_i): θ = q + offset, or for a prismatic joint d = d_row + q."""
    if not arm.has_prismatic:
        return dh_transform(arm.dh_a, arm.dh_alpha, arm.dh_d, q + arm.dh_theta_offset, arm.convention)
    slide = arm.prismatic
    theta = np.where(slide, arm.dh_theta_offset, q + arm.dh_theta_offset)
    return dh_transform(arm.dh_a, arm.dh_alpha, np.where(slide, arm.dh_d + q, arm.dh_d), theta, arm.convention)


def chain_constants(arm: Arm) -> NDArray[np.float64]:
    """The constant factors M_0..M_n (n + 1, 4, 4) of ``T_tool = M_0 · Rz(θ_1) · M_1 · … · Rz(θ_n) · M_n``.

    Each link splits as ``A_i = L_i · Rz(θ_i) · R_i`` (standard: L = I, R = Tz(d)·Tx(a)·Rx(α); modified:
    L = Rx(α)·Tx(a)·Tz(d), R = I, since Tz and Rz commute), and neighbouring constants merge:
    ``M_0 = base·L_1``, ``M_i = R_i·L_{i+1}``, ``M_n = R_n·tool``. Joint i turns about the z axis of the partial
    product up to ``M_{i-1}``. A prismatic row is the same with its joint factor ``Rz(θ_i)·Tz(q_i)`` (θ_i its
    fixed offset; Tz commutes with Rz and, at the row's d, with L and R's own Tz(d)): it slides along that axis.
    """
    zero = np.zeros(arm.n)
    if _is_modified(arm.convention):
        left = dh_transform(arm.dh_a, arm.dh_alpha, arm.dh_d, zero, "modified")
        right = np.broadcast_to(np.eye(4), left.shape)
    else:
        right = dh_transform(arm.dh_a, arm.dh_alpha, arm.dh_d, zero, "standard")
        left = np.broadcast_to(np.eye(4), right.shape)
    M = np.empty((arm.n + 1, 4, 4))
    M[0] = arm.base @ left[0]
    for i in range(1, arm.n):
        M[i] = right[i - 1] @ left[i]
    M[arm.n] = right[arm.n - 1] @ arm.tool
    return M


def _as_q(arm: Arm, q: ArrayLike) -> NDArray[np.float64]:
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (arm.n,) or q.ndim > 2:
        raise ValueError(f"{arm.name}: expected joint angles of shape ({arm.n},) or (N, {arm.n}), got {q.shape}")
    return q


def _chain(
    arm: Arm, q: NDArray[np.float64], keep_axes: bool
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, NDArray[np.float64] | None]:
    """Tool pose (..., 4, 4) and, if ``keep_axes``, every joint's axis z_i and a point P_i on it (..., n, 3).

    One configuration: the n factors ``Rz(θ_i)·M_i`` are built at once, then multiplied (few numpy calls).
    A batch: a running product kept column by column, batch last (each column (3, N) contiguous): Rz mixes
    columns 0 and 1, and M_i is one (4 × 4)·(4 × 3N) matrix product for the whole batch.
    """
    if arm.has_prismatic:
        return _chain_with_slides(arm, q, keep_axes)
    M = arm.chain_constants
    if q.ndim == 2:  # joint-major, so each joint's angles are contiguous for the column updates below
        theta = np.ascontiguousarray((q + arm.dh_theta_offset).T)  # (n, N)
        C, S = np.cos(theta), np.sin(theta)
    else:
        theta = q + arm.dh_theta_offset
        c, s = np.cos(theta), np.sin(theta)
    if q.ndim == 1:
        factors = M[1:].copy()  # Rz(θ_i) · M_i: only rows 0 and 1 change
        c1, s1 = c[:, None], s[:, None]
        factors[:, 0] = c1 * M[1:, 0] - s1 * M[1:, 1]
        factors[:, 1] = s1 * M[1:, 0] + c1 * M[1:, 1]
        T = M[0]
        if not keep_axes:
            for factor in factors:
                T = T @ factor
            return T, None, None
        frames = np.empty((arm.n, 4, 4))
        for i, factor in enumerate(factors):
            frames[i] = T
            T = T @ factor
        return T, frames[:, :3, 2], frames[:, :3, 3]
    N = q.shape[0]
    cols = np.empty((4, 3, N))  # cols[k] = column k of the top three rows of the running product
    cols[:] = M[0, :3, :].T[:, :, None]
    z = np.empty((arm.n, 3, N)) if keep_axes else None
    p = np.empty((arm.n, 3, N)) if keep_axes else None
    for i in range(arm.n):
        if z is not None and p is not None:
            z[i], p[i] = cols[2], cols[3]
        x = cols[0] * C[i]
        x += cols[1] * S[i]
        cols[1] *= C[i]
        cols[1] -= cols[0] * S[i]
        cols[0] = x
        cols = (M[i + 1].T @ cols.reshape(4, 3 * N)).reshape(4, 3, N)
    T = np.empty((N, 4, 4))
    T[:, :3, :] = cols.transpose(2, 1, 0)
    T[:, 3, :3] = 0.0
    T[:, 3, 3] = 1.0
    if z is None or p is None:
        return T, None, None
    return T, z.transpose(2, 0, 1), p.transpose(2, 0, 1)


def _chain_with_slides(
    arm: Arm, q: NDArray[np.float64], keep_axes: bool
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, NDArray[np.float64] | None]:
    """:func:`_chain` for an arm with prismatic joints: factor i is ``Rz(θ_i)·Tz(s_i)·M_i`` with (θ_i, s_i) =
    (q_i + offset_i, 0) for a revolute joint and (offset_i, q_i) for a prismatic one. ``Tz(s)·M`` adds s to M's
    z translation (its bottom row is 0 0 0 1). Plain batched matrix products: the revolute arms keep the fast
    path above."""
    M = arm.chain_constants
    slide = arm.prismatic
    theta = np.where(slide, arm.dh_theta_offset, q + arm.dh_theta_offset)  # (..., n)
    c, s = np.cos(theta)[..., None], np.sin(theta)[..., None]
    factors = np.broadcast_to(M[1:], q.shape + (4, 4)).copy()  # (..., n, 4, 4)
    factors[..., 2, 3] += np.where(slide, q, 0.0)
    rows0, rows1 = factors[..., 0, :].copy(), factors[..., 1, :].copy()
    factors[..., 0, :] = c * rows0 - s * rows1
    factors[..., 1, :] = s * rows0 + c * rows1
    T = np.broadcast_to(M[0], q.shape[:-1] + (4, 4)).copy()
    z = np.empty(q.shape + (3,)) if keep_axes else None
    p = np.empty(q.shape + (3,)) if keep_axes else None
    for i in range(arm.n):
        if z is not None and p is not None:
            z[..., i, :], p[..., i, :] = T[..., :3, 2], T[..., :3, 3]
        T = T @ factors[..., i, :, :]
    return T, z, p


def fk_all(arm: Arm, q: ArrayLike) -> NDArray[np.float64]:
    """Every frame of the chain in the world: (n + 2, 4, 4), or (N, n + 2, 4, 4) for a batch.

    Index 0 is the base frame (DH frame 0), 1..n the link frames, n + 1 the tool frame (equal to :func:`fk`).
    Computed link by link from :func:`dh_transform`, as the textbook writes it.
    """
    q = _as_q(arm, q)
    A = _link_transforms(arm, q)
    frames = np.empty(q.shape[:-1] + (arm.n + 2, 4, 4))
    frames[..., 0, :, :] = arm.base
    for i in range(arm.n):
        frames[..., i + 1, :, :] = frames[..., i, :, :] @ A[..., i, :, :]
    frames[..., arm.n + 1, :, :] = frames[..., arm.n, :, :] @ arm.tool
    return frames


def fk(arm: Arm, q: ArrayLike) -> NDArray[np.float64]:
    """Tool pose in the world: q (n,) → (4, 4); Q (N, n) → (N, 4, 4)."""
    return _chain(arm, _as_q(arm, q), keep_axes=False)[0]


def fk_and_jacobian(arm: Arm, q: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Tool pose (..., 4, 4) and geometric Jacobian (..., 6, n) in one pass (what IK needs each iteration).

    Column i of a revolute joint: ``[z_i × (E − P_i); z_i]`` with z_i the joint axis, P_i a point on it and E the
    tool point, all in the world frame; of a prismatic joint ``[z_i; 0]`` (m per m: the tool slides along z_i).
    """
    T, z, p = _chain(arm, _as_q(arm, q), keep_axes=True)  # z, p: (..., n, 3)
    assert z is not None and p is not None  # kept: keep_axes=True
    r = T[..., None, :3, 3] - p
    J = np.empty(T.shape[:-2] + (6, arm.n))
    J[..., 0, :] = z[..., 1] * r[..., 2] - z[..., 2] * r[..., 1]
    J[..., 1, :] = z[..., 2] * r[..., 0] - z[..., 0] * r[..., 2]
    J[..., 2, :] = z[..., 0] * r[..., 1] - z[..., 1] * r[..., 0]
    J[..., 3:, :] = z.swapaxes(-1, -2)
    if arm.has_prismatic:
        slide = arm.prismatic
        J[..., :3, slide] = z[..., slide, :].swapaxes(-1, -2)
        J[..., 3:, slide] = 0.0
    return T, J


def jacobian(arm: Arm, q: ArrayLike) -> NDArray[np.float64]:
    """Geometric Jacobian at the tool point, world frame, rows [v; ω]: (6, n), or (N, 6, n) for a batch."""
    return fk_and_jacobian(arm, q)[1]
