"""Deformations that move over time, applied to a path sampled at times t (N,) s.

Sample n of a path is deformed by the deformation in force at its own time ``times[n]``: a path that passes
through a moving deformed region is bent only where (and when) it meets the region.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.deform.base import Deformation, TimeVaryingDeformation, as_array, as_points, check_deformation
from armctl.deform.ffd import Lattice
from armctl.errors import DeformError

__all__ = ["MovingLattice", "apply_timed", "jacobian_timed"]


class MovingLattice:
    """A lattice as a function of time: ``lattice_at(t)`` (t in s) → :class:`Lattice`.

    Ready-made: :meth:`translating` (a fixed deformed lattice carried along ``offset(t)``) and :meth:`keyframed`
    (control points interpolated linearly between key times over a fixed rest geometry). Those two evaluate a
    whole path at once; a general ``lattice_at`` costs one Lattice per distinct sample time.
    """

    def __init__(
        self,
        lattice_at: Callable[[float], Lattice],
        _batch: Callable[[NDArray[np.float64], NDArray[np.float64], bool], NDArray[np.float64]] | None = None,
    ) -> None:
        if not callable(lattice_at):
            raise DeformError("MovingLattice needs a callable t -> Lattice")
        self._lattice_at, self._batch = lattice_at, _batch

    def at(self, t: float) -> Lattice:
        """The lattice in force at time ``t`` s."""
        lat = self._lattice_at(float(t))
        if not isinstance(lat, Lattice):
            raise DeformError(f"lattice_at({t}) returned {type(lat).__name__}, not a Lattice")
        return lat

    @classmethod
    def translating(cls, lattice: Lattice, offset: Callable[[float], ArrayLike]) -> MovingLattice:
        """``lattice`` (geometry and control points) translated by ``offset(t)`` (3,) m at time t s."""
        if not isinstance(lattice, Lattice) or not callable(offset):
            raise DeformError("translating needs a Lattice and a callable offset(t) -> (3,) m")

        def shift(t: float) -> NDArray[np.float64]:
            return as_array(offset(t), f"offset({t})", (3,))

        def at(t: float) -> Lattice:
            o = shift(t)
            return dataclasses.replace(lattice, origin=lattice.origin + o, control_points=lattice.control_points + o)

        def batch(X: NDArray[np.float64], t: NDArray[np.float64], jac: bool) -> NDArray[np.float64]:
            # the moved lattice at X is the fixed one at X − o(t), shifted back by o(t)
            ts, inv = np.unique(t, return_inverse=True)
            O = np.stack([shift(v) for v in ts])[inv.ravel()]
            if jac:
                return lattice.jacobian(X - O)
            out, ins = X.copy(), lattice.inside(X - O)
            out[ins] = lattice.apply(X[ins] - O[ins]) + O[ins]
            return out

        return cls(at, batch)

    @classmethod
    def keyframed(cls, lattice: Lattice, times: ArrayLike, control_points: ArrayLike) -> MovingLattice:
        """``lattice``'s rest geometry with control points (K, l+1, m+1, n+1, 3) m keyed at ``times`` (K,) s,
        strictly increasing; linear in between, held at the first/last key outside [times[0], times[-1]]."""
        if not isinstance(lattice, Lattice):
            raise DeformError("keyframed needs a Lattice")
        ts = as_array(times, "times", (-1,))
        l, m, n = lattice.divisions
        keys = as_array(control_points, "control_points", (len(ts), l + 1, m + 1, n + 1, 3))
        if len(ts) == 0 or np.any(np.diff(ts) <= 0):
            raise DeformError("keyframe times must be non-empty and strictly increasing")
        frames = [lattice.with_control_points(k) for k in keys]

        def weights(t: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
            """Key j before each time and the weight a of key j + 1 (a = 0 at and beyond the ends)."""
            j = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 1)
            nxt = np.minimum(j + 1, len(ts) - 1)
            span = np.where(nxt > j, ts[nxt] - ts[j], 1.0)
            a = np.where((nxt > j) & (t > ts[0]), (t - ts[j]) / span, 0.0)
            return j, a

        def at(t: float) -> Lattice:
            (j,), (a,) = weights(np.array([t]))
            if a == 0.0:
                return frames[j]
            return lattice.with_control_points((1.0 - a) * keys[j] + a * keys[j + 1])

        def batch(X: NDArray[np.float64], t: NDArray[np.float64], jac: bool) -> NDArray[np.float64]:
            # FFD is linear in its control points: blend the two keys' deformations, interval by interval
            j, a = weights(t)
            # outside the (shared) rest geometry every key is the identity
            out = np.broadcast_to(np.eye(3), (len(X), 3, 3)).copy() if jac else X.copy()
            ins = lattice.inside(X)
            for key in np.unique(j[ins]):
                sel = np.flatnonzero(ins & (j == key))
                f0 = frames[key].jacobian if jac else frames[key].apply
                f1 = frames[min(key + 1, len(ts) - 1)].jacobian if jac else frames[min(key + 1, len(ts) - 1)].apply
                w = a[sel].reshape((-1,) + (1,) * (out.ndim - 1))
                out[sel] = (1.0 - w) * f0(X[sel]) + w * f1(X[sel])
            return out

        return cls(at, batch)

    def apply(self, points: ArrayLike, times: ArrayLike) -> NDArray[np.float64]:
        """Points (N, 3) m, each deformed by the lattice at its time (N,) s; see :func:`apply_timed`."""
        return apply_timed(self, points, times)

    def jacobian(self, points: ArrayLike, times: ArrayLike) -> NDArray[np.float64]:
        """Jacobians (N, 3, 3), each of the lattice at the sample's time."""
        return jacobian_timed(self, points, times)


def _by_time(
    moving: TimeVaryingDeformation,
    points: ArrayLike,
    times: ArrayLike,
    fn: Callable[[Deformation, NDArray[np.float64]], NDArray[np.float64]],
    tail: tuple[int, ...],
) -> NDArray[np.float64]:
    if not callable(getattr(moving, "at", None)):
        raise DeformError(f"{moving!r} is not time-varying (needs at(t) -> Deformation)")
    X = as_points(points)
    t = as_array(times, "times", (len(X),))
    out = np.empty((len(X), *tail))
    if len(X) == 0:
        return out
    batch = getattr(moving, "_batch", None) if isinstance(moving, MovingLattice) else None
    if batch is not None:
        return batch(X, t, tail == (3, 3))
    order = np.argsort(t, kind="stable")
    ts = t[order]
    starts = np.flatnonzero(np.r_[True, ts[1:] != ts[:-1]])  # one group per distinct time
    for a, b in zip(starts, np.r_[starts[1:], len(ts)]):
        sel = order[a:b]
        out[sel] = fn(check_deformation(moving.at(float(ts[a])), f"at({ts[a]})"), X[sel])
    return out


def apply_timed(moving: TimeVaryingDeformation, points: ArrayLike, times: ArrayLike) -> NDArray[np.float64]:
    """Points (N, 3) m deformed sample by sample by ``moving.at(times[n])``; ``times`` (N,) s.

    Samples sharing a time share one evaluation; cost is one ``at(t)`` per distinct time.
    """
    return _by_time(moving, points, times, lambda d, x: d.apply(x), (3,))


def jacobian_timed(moving: TimeVaryingDeformation, points: ArrayLike, times: ArrayLike) -> NDArray[np.float64]:
    """Jacobians (N, 3, 3) of ``moving.at(times[n])`` at each point (N, 3) m (spatial derivative, t fixed)."""
    return _by_time(moving, points, times, lambda d, x: d.jacobian(x), (3, 3))
