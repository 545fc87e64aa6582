"""Tool poses along a deformed path: positions through the deformation, orientations through its Jacobian.

With ``orientation="rotate"`` each pose's rotation is pre-multiplied by the rotation factor R of the polar
decomposition J = R·S of the deformation's Jacobian at the pose's position: the tool turns the way the
material around it turned. Where J is singular (a taper's apex, a flattened lattice) that rotation is not
unique and the one returned by the SVD is used.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.deform.base import Deformation, TimeVaryingDeformation, as_array, check_deformation
from armctl.deform.moving import apply_timed, jacobian_timed
from armctl.errors import DeformError

__all__ = ["polar_rotation", "deform_poses"]


def polar_rotation(J: ArrayLike) -> NDArray[np.float64]:
    """Rotation factor R (..., 3, 3) of the polar decomposition J = R·S (S symmetric positive semi-definite).

    From the SVD J = W·Σ·Vᵀ: R = W·diag(1, 1, det(W·Vᵀ))·Vᵀ, the proper rotation closest to J (det R = +1
    even where det J < 0 — there the smallest singular direction is flipped).
    """
    J = as_array(J, "J")
    if J.ndim < 2 or J.shape[-2:] != (3, 3):
        raise DeformError(f"J must have shape (..., 3, 3), got {J.shape}")
    W, _, Vt = np.linalg.svd(J)
    d = np.sign(np.linalg.det(W @ Vt))
    W[..., :, 2] *= np.where(d == 0, 1.0, d)[..., None]
    return W @ Vt


def deform_poses(
    poses: ArrayLike,
    deformation: Deformation | TimeVaryingDeformation,
    orientation: str = "rotate",
    times: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Poses (N, 4, 4) (or one (4, 4)) with positions (m) mapped by ``deformation``.

    ``orientation``: ``"rotate"`` pre-multiplies each rotation by :func:`polar_rotation` of the Jacobian at
    the pose's position; ``"keep"`` leaves rotations as they are. With ``times`` (N,) s, ``deformation`` is
    time-varying (``at(t)``, e.g. :class:`MovingLattice`) and sample n uses the deformation at ``times[n]``.
    """
    if orientation not in ("rotate", "keep"):
        raise DeformError(f"orientation must be 'rotate' or 'keep', got {orientation!r}")
    T = as_array(poses, "poses")
    single = T.shape == (4, 4)
    if single:
        T = T[None]
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise DeformError(f"poses must have shape (N, 4, 4) or (4, 4), got {T.shape}")
    if not np.allclose(T[:, 3], [0.0, 0.0, 0.0, 1.0], atol=1e-12):
        raise DeformError("poses: the last row of every homogeneous pose must be [0, 0, 0, 1]")
    p = T[:, :3, 3]
    out = T.copy()
    if times is None:
        d = check_deformation(deformation, "deformation")
        out[:, :3, 3] = d.apply(p)
        J = d.jacobian(p) if orientation == "rotate" else None
    else:
        out[:, :3, 3] = apply_timed(deformation, p, times)  # type: ignore[arg-type]
        J = jacobian_timed(deformation, p, times) if orientation == "rotate" else None  # type: ignore[arg-type]
    if J is not None:
        out[:, :3, :3] = polar_rotation(J) @ T[:, :3, :3]
    return out[0] if single else out
