"""Shape deformations of robot tool paths (pure numpy).

SI units (m, rad, s), float64; points (N, 3), Jacobians (N, 3, 3) with ``J[n, r, c] = ∂X'_r/∂X_c``, poses
(N, 4, 4). Every deformation of space has ``apply(points)`` and an analytic ``jacobian(points)``
(:class:`Deformation`); :func:`deform_poses` uses both to carry tool poses along.

* :func:`attenuated_warp` — drag waypoint i, neighbours within n indices follow with falloff
  :func:`attenuation` (index-based, not a deformation of space).
* :class:`Grid2D` — bilinear grid over a planar path; points outside its rectangle are unchanged.
* :class:`Taper`, :class:`Twist` (:func:`taper`, :func:`twist`) — global deformations about a frame's z axis.
* :class:`Lattice` — Sederberg–Parry free-form deformation; points outside the lattice are unchanged.
  :class:`HierarchicalFFD` (children first, then parent), :class:`MovingLattice` (a lattice over time).
* :func:`compose` — deformations in sequence, the first one first.

Bad input raises :class:`DeformError` (an :class:`~armctl.errors.ArmctlError`).
"""

from __future__ import annotations

from armctl.deform.base import (
    AffineDeformation,
    Composed,
    Deformation,
    FunctionDeformation,
    TimeVaryingDeformation,
    compose,
    finite_difference_jacobian,
)
from armctl.deform.ffd import Lattice, bernstein, bernstein_derivative
from armctl.deform.grid import Grid2D, PlaneFit, fit_plane, plane_frame
from armctl.deform.hierarchy import HierarchicalFFD, child_lattice
from armctl.deform.moving import MovingLattice, apply_timed, jacobian_timed
from armctl.deform.orientation import deform_poses, polar_rotation
from armctl.deform.taper_twist import Taper, Twist, taper, taper_matrix, taper_scale, twist, twist_matrix
from armctl.deform.warp import attenuated_warp, attenuated_warp_poses, attenuation
from armctl.errors import DeformError

__all__ = [
    "DeformError",
    "Deformation",
    "TimeVaryingDeformation",
    "Composed",
    "compose",
    "AffineDeformation",
    "FunctionDeformation",
    "finite_difference_jacobian",
    "attenuation",
    "attenuated_warp",
    "attenuated_warp_poses",
    "Grid2D",
    "plane_frame",
    "fit_plane",
    "PlaneFit",
    "Taper",
    "Twist",
    "taper",
    "twist",
    "taper_matrix",
    "twist_matrix",
    "taper_scale",
    "Lattice",
    "bernstein",
    "bernstein_derivative",
    "HierarchicalFFD",
    "child_lattice",
    "MovingLattice",
    "apply_timed",
    "jacobian_timed",
    "deform_poses",
    "polar_rotation",
]
