"""The space an arm must stay in, as data: the table under it, a keep-out cylinder around its base, boxes.

Read from an arm description's ``[workspace]`` table (metres, the world frame; README, "The workspace"):

    [workspace]
    table_z = 0.0              # the table plane: nothing of the arm below it (the base itself excepted)
    base_radius = 0.07         # keep-out cylinder about the base's vertical axis, from the table ...
    base_height = 0.08         # ... up to table_z + base_height
    self_collision = true      # non-adjacent links must not touch (default false: opt in, see Workspace)
    [[workspace.box]]          # optional keep-out boxes, axis-aligned
    name = "camera"
    min = [0.2, -0.3, 0.0]
    max = [0.3, -0.2, 0.4]

What is checked against it (the twin's link capsules) is :mod:`armctl.motion.collision`. Units: m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from armctl.model.toml_table import TomlTable

__all__ = ["Workspace", "KeepOutBox", "parse_workspace"]


@dataclass(frozen=True)
class KeepOutBox:
    """An axis-aligned box (world frame, m) the arm must not enter: corners ``lo`` and ``hi`` (3,)."""

    name: str
    lo: NDArray[np.float64]
    hi: NDArray[np.float64]


@dataclass(frozen=True)
class Workspace:
    """Where the arm may not go (world frame, m): below ``table_z`` (None: no table), inside the cylinder of
    ``base_radius`` about the base's vertical axis up to ``base_height`` above the table (0: none), inside any
    of ``boxes``; and, with ``self_collision``, into itself. Self-collision is opt-in: the capsules are the
    twin's uniform link radius, coarser than a real arm where its links fold close (the Interbotix sleep pose
    resting the wrist on its cradle, the Koch arm's short wrist), so an arm turns it on where its capsules fit."""

    table_z: float | None = None
    base_radius: float = 0.0
    base_height: float = 0.0
    boxes: tuple[KeepOutBox, ...] = ()
    self_collision: bool = False


def parse_workspace(t: TomlTable) -> Workspace:
    """A validated :class:`Workspace` from the ``[workspace]`` table ``t``; ConfigError naming the key."""
    table_z = t.number("table_z") if t.has("table_z") else None
    base_radius = t.number("base_radius", 0.0)
    base_height = t.number("base_height", 0.0)
    for name, value in (("base_radius", base_radius), ("base_height", base_height)):
        if value < 0.0:
            raise t.error(name, f"must not be negative, got {value} m")
    if (base_radius > 0.0) != (base_height > 0.0):
        raise t.error("base_height" if base_radius > 0.0 else "base_radius", "base_radius and base_height go together")
    if base_height > 0.0 and table_z is None:
        raise t.error("base_height", "the base keep-out stands on the table: give table_z too")
    self_collision = t.get("self_collision", required=False)
    if self_collision is None:
        self_collision = False
    elif not isinstance(self_collision, bool):
        raise t.error("self_collision", "must be true or false")
    boxes = []
    for i, b in enumerate(t.tables("box")):
        name = b.get("name", required=False)
        if name is not None and not isinstance(name, str):
            raise b.error("name", "must be a string")
        lo = b.numbers(b.get("min"), "min", (3,))
        hi = b.numbers(b.get("max"), "max", (3,))
        if np.any(hi <= lo):
            raise b.error("max", "must be greater than min in x, y and z")
        b.finish()
        boxes.append(KeepOutBox(name or f"box {i + 1}", lo, hi))
    t.finish()
    return Workspace(table_z, base_radius, base_height, tuple(boxes), self_collision)
