"""Hierarchical FFD: a coarse parent lattice refined by child lattices placed in its cells.

Order (a choice, documented): **children first, in the order given, then the parent.** A child is built in the
parent's *rest* space (:meth:`Lattice.cell` spans an undeformed parent cell), so it edits the path where the
path really is; the parent's coarse deformation then carries the locally edited result along. This is
``compose(*children, parent)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.deform.base import Composed, Deformation, check_deformation
from armctl.deform.ffd import Lattice
from armctl.errors import DeformError

__all__ = ["HierarchicalFFD", "child_lattice"]


def child_lattice(parent: Lattice, index: tuple[int, int, int], divisions: tuple[int, int, int] = (1, 1, 1)) -> Lattice:
    """A child lattice at rest spanning the rest cell ``index`` = (i, j, k) of ``parent``, divided ``divisions``."""
    if not isinstance(parent, Lattice):
        raise DeformError(f"parent must be a Lattice, got {parent!r}")
    return parent.cell(index, divisions)


@dataclass(frozen=True, eq=False)
class HierarchicalFFD:
    """``parent`` (any Deformation, typically a Lattice) refined by ``children``: children applied first, in
    order, then the parent. Its Jacobian is the chain rule through that sequence."""

    parent: Deformation
    children: Sequence[Deformation] = ()
    _sequence: Composed = field(init=False, repr=False)  # children, then the parent

    def __post_init__(self) -> None:
        check_deformation(self.parent, "parent")
        kids = tuple(check_deformation(c, f"children[{i}]") for i, c in enumerate(self.children))
        object.__setattr__(self, "children", kids)
        object.__setattr__(self, "_sequence", Composed(*kids, self.parent))

    def with_child(self, child: Deformation) -> HierarchicalFFD:
        """A new hierarchy with ``child`` appended (applied after the existing children, before the parent)."""
        return HierarchicalFFD(self.parent, (*self.children, child))

    def apply(self, points: ArrayLike) -> NDArray[np.float64]:
        """Deformed points (N, 3) m: children in order, then the parent."""
        return self._sequence.apply(points)

    def jacobian(self, points: ArrayLike) -> NDArray[np.float64]:
        """Jacobian (N, 3, 3) of the whole hierarchy."""
        return self._sequence.jacobian(points)
