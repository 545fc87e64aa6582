"""Shared pieces of :mod:`armctl.deform`: the error, the ``Deformation`` interface, input checks, composition.

Conventions: SI units (m), float64, points (N, 3), Jacobians (N, 3, 3) with ``J[n, r, c] = ∂X'_r / ∂X_c``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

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
]


@runtime_checkable
class Deformation(Protocol):
    """A map of space X ↦ X' (m → m): ``apply`` (N, 3) → (N, 3) and its Jacobian ``jacobian`` (N, 3) → (N, 3, 3)."""

    def apply(self, points: ArrayLike) -> NDArray[np.float64]: ...

    def jacobian(self, points: ArrayLike) -> NDArray[np.float64]: ...


@runtime_checkable
class TimeVaryingDeformation(Protocol):
    """A deformation that changes with time: ``at(t)`` (t in s) is the :class:`Deformation` in force at t."""

    def at(self, t: float) -> Deformation: ...


# ----------------------------------------------------------------------------------------------- input checks
def as_array(x: ArrayLike, name: str, shape: Sequence[int] | None = None) -> NDArray[np.float64]:
    """``x`` as a finite float64 array (a copy), of ``shape`` if given (-1 = any length), else DeformError."""
    try:
        a = np.array(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DeformError(f"{name}: not a numeric array ({exc})") from None
    if shape is not None and (a.ndim != len(shape) or any(s not in (-1, d) for s, d in zip(shape, a.shape))):
        want = "(" + ", ".join("N" if s == -1 else str(s) for s in shape) + ")"
        raise DeformError(f"{name} must have shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise DeformError(f"{name} contains NaN or infinite values")
    return a


def as_points(points: ArrayLike, name: str = "points") -> NDArray[np.float64]:
    """Points as a finite float64 (N, 3) array, else DeformError."""
    return as_array(points, name, (-1, 3))


def as_float(x: object, name: str) -> float:
    """A finite real number, else DeformError."""
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise DeformError(f"{name} must be a real number, got {x!r}")
    if not np.isfinite(x):
        raise DeformError(f"{name} must be finite, got {x!r}")
    return float(x)


def as_int(x: object, name: str, minimum: int | None = None) -> int:
    """An integer (not a bool, not a float) ≥ ``minimum``, else DeformError."""
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)):
        raise DeformError(f"{name} must be an integer, got {x!r}")
    if minimum is not None and x < minimum:
        raise DeformError(f"{name} must be ≥ {minimum}, got {x}")
    return int(x)


def as_ints(x: object, name: str, count: int, minimum: int | None = None) -> tuple[int, ...]:
    """A sequence of ``count`` integers each ≥ ``minimum``, else DeformError."""
    if isinstance(x, (str, bytes)) or not isinstance(x, (Sequence, np.ndarray)) or len(x) != count:
        raise DeformError(f"{name} must be a sequence of {count} integers, got {x!r}")
    return tuple(as_int(v, f"{name}[{i}]", minimum) for i, v in enumerate(x))


def as_frame(frame: ArrayLike | None, name: str = "frame") -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Rotation (3, 3) and origin (3,) of a 4x4 homogeneous frame (None = identity); its columns are its axes."""
    if frame is None:
        return np.eye(3), np.zeros(3)
    F = as_array(frame, name, (4, 4))
    R = F[:3, :3]
    if not np.allclose(F[3], [0.0, 0.0, 0.0, 1.0], atol=1e-12):
        raise DeformError(f"{name}: the last row of a homogeneous frame must be [0, 0, 0, 1], got {F[3]}")
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise DeformError(f"{name}: the rotation part is not a proper rotation (orthonormal, det +1)")
    return R.copy(), F[:3, 3].copy()


def read_only(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a`` marked read-only (stored state of the frozen deformation objects)."""
    a.setflags(write=False)
    return a


def check_deformation(d: object, name: str) -> Deformation:
    """``d`` if it has callable ``apply`` and ``jacobian``, else DeformError."""
    if not (callable(getattr(d, "apply", None)) and callable(getattr(d, "jacobian", None))):
        raise DeformError(f"{name} is not a deformation (needs apply(points) and jacobian(points)), got {d!r}")
    return d  # type: ignore[return-value]


# ------------------------------------------------------------------------------------------------- composition
class Composed:
    """Deformations applied in sequence, the first one first: ``apply(X) = dₙ(…d₂(d₁(X)))``.

    The Jacobian follows the chain rule, ``J = Jₙ(Xₙ₋₁) ··· J₂(X₁) · J₁(X)``.
    """

    def __init__(self, *steps: Deformation) -> None:
        self.steps: tuple[Deformation, ...] = tuple(check_deformation(d, f"step {i}") for i, d in enumerate(steps))

    def apply(self, points: ArrayLike) -> NDArray[np.float64]:
        """Deformed points (N, 3) m of points (N, 3) m."""
        x = as_points(points)
        for d in self.steps:
            x = d.apply(x)
        return x

    def jacobian(self, points: ArrayLike) -> NDArray[np.float64]:
        """Jacobian (N, 3, 3) of the whole sequence at points (N, 3) m."""
        x = as_points(points)
        J = np.broadcast_to(np.eye(3), (len(x), 3, 3)).copy()
        for d in self.steps:
            J = d.jacobian(x) @ J
            x = d.apply(x)
        return J

    def __repr__(self) -> str:
        return f"Composed({', '.join(repr(d) for d in self.steps)})"


def compose(*deformations: Deformation) -> Composed:
    """The deformations applied one after the other, the first one first (none at all = the identity)."""
    return Composed(*deformations)


class AffineDeformation:
    """The affine map ``X' = A·X + b`` (A (3, 3), b (3,) m) over all of space; its Jacobian is A everywhere."""

    def __init__(self, A: ArrayLike, b: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        self.A = read_only(as_array(A, "A", (3, 3)))
        self.b = read_only(as_array(b, "b", (3,)))

    def apply(self, points: ArrayLike) -> NDArray[np.float64]:
        """``A·X + b`` for points (N, 3) m → (N, 3) m."""
        return as_points(points) @ self.A.T + self.b

    def jacobian(self, points: ArrayLike) -> NDArray[np.float64]:
        """A, repeated (N, 3, 3)."""
        return np.broadcast_to(self.A, (len(as_points(points)), 3, 3)).copy()


def finite_difference_jacobian(
    fn: Callable[[NDArray[np.float64]], NDArray[np.float64]], points: ArrayLike, step: float = 1e-6
) -> NDArray[np.float64]:
    """Central-difference Jacobian (N, 3, 3) of a map ``fn`` (N, 3) → (N, 3) at points (N, 3); ``step`` in m.

    Only a fallback for maps with no analytic Jacobian (error O(step²), plus rounding O(ε/step)).
    """
    x = as_points(points)
    h = as_float(step, "step")
    if h <= 0:
        raise DeformError(f"step must be > 0, got {h}")
    J = np.empty((len(x), 3, 3))
    for c in range(3):
        e = np.zeros(3)
        e[c] = h
        J[:, :, c] = (np.asarray(fn(x + e)) - np.asarray(fn(x - e))) / (2.0 * h)
    return J


class FunctionDeformation:
    """A user map ``fn`` (N, 3) → (N, 3) m as a :class:`Deformation`.

    ``jacobian_fn`` (N, 3) → (N, 3, 3) if you have it; otherwise central differences with ``step`` (m).
    """

    def __init__(
        self,
        fn: Callable[[NDArray[np.float64]], ArrayLike],
        jacobian_fn: Callable[[NDArray[np.float64]], ArrayLike] | None = None,
        step: float = 1e-6,
    ) -> None:
        if not callable(fn) or (jacobian_fn is not None and not callable(jacobian_fn)):
            raise DeformError("fn and jacobian_fn must be callables")
        self.fn, self.jacobian_fn, self.step = fn, jacobian_fn, as_float(step, "step")

    def apply(self, points: ArrayLike) -> NDArray[np.float64]:
        """``fn(points)`` checked to be (N, 3) and finite."""
        x = as_points(points)
        return as_array(self.fn(x), "fn(points)", (len(x), 3))

    def jacobian(self, points: ArrayLike) -> NDArray[np.float64]:
        """``jacobian_fn(points)`` (N, 3, 3), or central differences of ``fn``."""
        x = as_points(points)
        if self.jacobian_fn is not None:
            return as_array(self.jacobian_fn(x), "jacobian_fn(points)", (len(x), 3, 3))
        return finite_difference_jacobian(self.apply, x, self.step)
