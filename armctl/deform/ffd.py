"""Free-form deformation (Sederberg & Parry 1986): a trivariate Bernstein lattice of control points.

A lattice is a parallelepiped with corner ``origin`` P0 and edges S, T, U (m, not necessarily orthogonal),
divided l × m × n. A point X has local coordinates (s, t, u), linear in X:
``s = (T×U)·(X−P0) / ((T×U)·S)``, ``t = (S×U)·(X−P0) / ((S×U)·T)``, ``u = (S×T)·(X−P0) / ((S×T)·U)``; inside the lattice (all three in [0, 1]) it maps to
``X' = Σ B_i^l(s) B_j^m(t) B_k^n(u) P_ijk``. **Points outside the lattice are left unchanged** (J = I there):
to keep the deformation continuous across the lattice's faces, leave the outer layer of control points at rest
(two layers for a continuous Jacobian).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from math import comb

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.deform.base import as_array, as_float, as_ints, as_points, read_only
from armctl.errors import DeformError

__all__ = ["Lattice", "bernstein", "bernstein_derivative"]

# |S·(T×U)| at most this fraction of |S||T||U| is a degenerate (flat) lattice.
_COPLANAR = 1e-9
# Local coordinates this far outside [0, 1] still count as inside (rounding of points on a face).
_INSIDE_TOL = 1e-12


def bernstein(degree: int, x: ArrayLike) -> NDArray[np.float64]:
    """Bernstein basis ``B_i^degree(x) = C(degree, i) xⁱ (1−x)^(degree−i)``, shape (N, degree + 1), at x (N,)."""
    x = np.asarray(x, dtype=float)[:, None]
    i = np.arange(degree + 1)
    binom = np.array([comb(degree, v) for v in i], dtype=float)
    return binom * x**i * (1.0 - x) ** (degree - i)


def bernstein_derivative(degree: int, x: ArrayLike) -> NDArray[np.float64]:
    """d/dx of the Bernstein basis (N, degree + 1): ``degree·(B_{i−1}^{degree−1} − B_i^{degree−1})``."""
    x = np.asarray(x, dtype=float)
    d = np.zeros((len(x), degree + 1))
    if degree > 0:
        b = bernstein(degree - 1, x)
        d[:, 1:] += b
        d[:, :-1] -= b
        d *= degree
    return d


def _contract(
    Bs: NDArray[np.float64], Bt: NDArray[np.float64], Bu: NDArray[np.float64], P: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Σ_ijk Bs[n,i] Bt[n,j] Bu[n,k] P[i,j,k,:] for every n, (N, 3): one index at a time, k by a matrix product."""
    l1, m1, n1, _ = P.shape
    tmp = (Bu @ P.transpose(2, 0, 1, 3).reshape(n1, -1)).reshape(-1, l1, m1, 3)
    tmp = np.einsum("nj,nijd->nid", Bt, tmp)
    return np.einsum("ni,nid->nd", Bs, tmp)


@dataclass(frozen=True, eq=False, init=False)
class Lattice:
    """An FFD lattice: ``origin`` (3,) m, edges ``S``, ``T``, ``U`` (3,) m, ``divisions`` (l, m, n) ≥ 1 and
    ``control_points`` (l+1, m+1, n+1, 3) m (default: at rest, ``P0 + (i/l)S + (j/m)T + (k/n)U`` = identity).

    Immutable: the editing helpers (:meth:`moved`, :meth:`affine`, :meth:`with_control_points`) return new
    lattices over the same rest geometry. The constructor takes anything array-like; the attributes are
    read-only float64 arrays.
    """

    origin: NDArray[np.float64]
    S: NDArray[np.float64]
    T: NDArray[np.float64]
    U: NDArray[np.float64]
    divisions: tuple[int, int, int]
    control_points: NDArray[np.float64]
    # (3, 3): rows ∇s, ∇t, ∇u, so that (s, t, u) = _grad · (X − P0)
    _grad: NDArray[np.float64] = field(init=False, repr=False)

    def __init__(
        self,
        origin: ArrayLike,
        S: ArrayLike,
        T: ArrayLike,
        U: ArrayLike,
        divisions: Sequence[int] = (1, 1, 1),
        control_points: ArrayLike | None = None,
    ) -> None:
        P0, S, T, U = (as_array(v, f, (3,)) for v, f in ((origin, "origin"), (S, "S"), (T, "T"), (U, "U")))
        l, m, n = as_ints(divisions, "divisions", 3, minimum=1)
        TxU, SxU, SxT = np.cross(T, U), np.cross(S, U), np.cross(S, T)
        volume, size = float(S @ TxU), float(np.linalg.norm(S) * np.linalg.norm(T) * np.linalg.norm(U))
        if size == 0.0 or abs(volume) <= _COPLANAR * size:
            raise DeformError(
                f"degenerate lattice: edges S, T, U are (nearly) coplanar or zero "
                f"(|S·(T×U)| = {abs(volume):.3g}, |S||T||U| = {size:.3g})"
            )
        grad = np.stack([TxU / (TxU @ S), SxU / (SxU @ T), SxT / (SxT @ U)])
        for name, value in (("origin", P0), ("S", S), ("T", T), ("U", U), ("_grad", grad)):
            object.__setattr__(self, name, read_only(value))
        object.__setattr__(self, "divisions", (l, m, n))
        rest = self.rest_control_points()
        cp = rest if control_points is None else as_array(control_points, "control_points", (l + 1, m + 1, n + 1, 3))
        object.__setattr__(self, "control_points", read_only(cp))

    # ------------------------------------------------------------------------------------------ constructors
    @classmethod
    def box(cls, lower: ArrayLike, upper: ArrayLike, divisions: tuple[int, int, int] = (1, 1, 1)) -> Lattice:
        """Axis-aligned lattice from corner ``lower`` (3,) m to corner ``upper`` (3,) m, at rest."""
        lo, hi = as_array(lower, "lower", (3,)), as_array(upper, "upper", (3,))
        return cls(lo, (hi[0] - lo[0], 0, 0), (0, hi[1] - lo[1], 0), (0, 0, hi[2] - lo[2]), divisions)

    @classmethod
    def around(cls, points: ArrayLike, divisions: tuple[int, int, int] = (1, 1, 1), margin: float = 0.0) -> Lattice:
        """Axis-aligned lattice at rest around points (N, 3) m, grown by ``margin`` m on every side."""
        P, pad = as_points(points), as_float(margin, "margin")
        if len(P) == 0 or pad < 0:
            raise DeformError("Lattice.around needs at least one point and a margin ≥ 0")
        return cls.box(P.min(axis=0) - pad, P.max(axis=0) + pad, divisions)

    # -------------------------------------------------------------------------------------------- geometry
    def rest_control_points(self) -> NDArray[np.float64]:
        """Undeformed control points (l+1, m+1, n+1, 3) m: ``P0 + (i/l)S + (j/m)T + (k/n)U``."""
        l, m, n = self.divisions
        i = (np.arange(l + 1) / l)[:, None, None, None]
        j = (np.arange(m + 1) / m)[None, :, None, None]
        k = (np.arange(n + 1) / n)[None, None, :, None]
        return self.origin + i * self.S + j * self.T + k * self.U

    @property
    def displacements(self) -> NDArray[np.float64]:
        """Control points minus their rest positions (l+1, m+1, n+1, 3) m."""
        return self.control_points - self.rest_control_points()

    def local_coords(self, points: ArrayLike) -> NDArray[np.float64]:
        """Local coordinates (s, t, u) (N, 3), dimensionless, of points (N, 3) m; [0, 1]³ inside the lattice."""
        return (as_points(points) - self.origin) @ self._grad.T

    def inside(self, points: ArrayLike) -> NDArray[np.bool_]:
        """Whether each point (N, 3) m lies in the lattice (faces included), (N,) bool."""
        stu = self.local_coords(points)
        return np.all((stu >= -_INSIDE_TOL) & (stu <= 1.0 + _INSIDE_TOL), axis=1)

    # ---------------------------------------------------------------------------------------- deformation
    def apply(self, points: ArrayLike) -> NDArray[np.float64]:
        """Deformed points (N, 3) m; points outside the lattice are returned unchanged."""
        X = as_points(points)
        stu = self.local_coords(X)
        ins = np.all((stu >= -_INSIDE_TOL) & (stu <= 1.0 + _INSIDE_TOL), axis=1)
        out = X.copy()
        if np.any(ins):
            (l, m, n), s = self.divisions, stu[ins]
            out[ins] = _contract(
                bernstein(l, s[:, 0]), bernstein(m, s[:, 1]), bernstein(n, s[:, 2]), self.control_points
            )
        return out

    def jacobian(self, points: ArrayLike) -> NDArray[np.float64]:
        """Analytic Jacobian dX'/dX (N, 3, 3): [∂X'/∂s ∂X'/∂t ∂X'/∂u] · ∇(s, t, u); identity outside."""
        X = as_points(points)
        stu = self.local_coords(X)
        ins = np.all((stu >= -_INSIDE_TOL) & (stu <= 1.0 + _INSIDE_TOL), axis=1)
        J = np.broadcast_to(np.eye(3), (len(X), 3, 3)).copy()
        if np.any(ins):
            (l, m, n), s, P = self.divisions, stu[ins], self.control_points
            Bs, Bt, Bu = bernstein(l, s[:, 0]), bernstein(m, s[:, 1]), bernstein(n, s[:, 2])
            dBs, dBt, dBu = (
                bernstein_derivative(l, s[:, 0]),
                bernstein_derivative(m, s[:, 1]),
                bernstein_derivative(n, s[:, 2]),
            )
            cols = [_contract(dBs, Bt, Bu, P), _contract(Bs, dBt, Bu, P), _contract(Bs, Bt, dBu, P)]  # ∂/∂s, ∂/∂t, ∂/∂u
            J[ins] = np.stack(cols, axis=-1) @ self._grad
        return J

    # ------------------------------------------------------------------------------------------- editing
    def with_control_points(self, control_points: ArrayLike) -> Lattice:
        """The same rest geometry with new control points (l+1, m+1, n+1, 3) m."""
        return type(self)(self.origin, self.S, self.T, self.U, self.divisions, control_points)

    def moved(self, index: Sequence[int], displacement: ArrayLike) -> Lattice:
        """A new lattice with control point ``index`` = (i, j, k) moved by ``displacement`` (3,) m."""
        idx = as_ints(index, "index", 3, minimum=0)
        if any(v > d for v, d in zip(idx, self.divisions)):
            raise DeformError(f"control point index {idx} out of range for divisions {self.divisions}")
        cp = np.array(self.control_points)
        cp[idx] += as_array(displacement, "displacement", (3,))
        return self.with_control_points(cp)

    def affine(self, A: ArrayLike, b: ArrayLike = (0.0, 0.0, 0.0)) -> Lattice:
        """A new lattice with every control point P mapped to ``A·P + b`` (A (3, 3), b (3,) m).

        By linear precision, points inside the lattice then map to ``A·X + b`` (for the rest lattice).
        """
        A, b = as_array(A, "A", (3, 3)), as_array(b, "b", (3,))
        return self.with_control_points(self.control_points @ A.T + b)

    def cell(self, index: Sequence[int], divisions: Sequence[int] = (1, 1, 1)) -> Lattice:
        """A child lattice at rest spanning the rest cell ``index`` = (i, j, k), 0 ≤ i < l etc., of this one."""
        idx = as_ints(index, "index", 3, minimum=0)
        if any(v >= d for v, d in zip(idx, self.divisions)):
            raise DeformError(f"cell index {idx} out of range for divisions {self.divisions}")
        (i, j, k), (l, m, n) = idx, self.divisions
        corner = self.origin + (i / l) * self.S + (j / m) * self.T + (k / n) * self.U
        return Lattice(corner, self.S / l, self.T / m, self.U / n, divisions)

    def __repr__(self) -> str:
        moved = int(np.count_nonzero(np.any(self.displacements != 0.0, axis=-1)))
        return (
            f"Lattice(origin={self.origin.tolist()}, S={self.S.tolist()}, T={self.T.tolist()}, "
            f"U={self.U.tolist()}, divisions={self.divisions}, {moved} control point(s) moved)"
        )
