"""Human-facing text: aligned tables and number formats (degrees, millimetres) shared by the CLI, messages and benchmarks."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["fmt_deg", "fmt_joint", "fmt_joint_range", "fmt_xyz_mm", "joint_scale", "joint_unit", "joints_json", "table"]


def table(headers: Sequence[str], rows: Sequence[Sequence[Any]], align: str | None = None) -> str:
    """A plain aligned text table; ``align`` has one of 'l'/'r' per column (default: text left, numbers right)."""
    cells = [[str(c) for c in headers]] + [[_cell(c) for c in row] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    if align is None:
        align = "".join("r" if rows and isinstance(rows[0][i], (int, float)) else "l" for i in range(len(headers)))
    lines = []
    for k, row in enumerate(cells):
        parts = [c.rjust(w) if a == "r" else c.ljust(w) for c, w, a in zip(row, widths, align)]
        lines.append("  ".join(parts).rstrip())
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _cell(value: Any) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        return f"{value:.4f}".rstrip("0").rstrip(".") if abs(value) < 1e6 else f"{value:.4g}"
    return "-" if value is None else str(value)


def fmt_deg(values: NDArray[np.float64] | Sequence[float], digits: int = 2) -> str:
    """Angles in rad → a space-separated degree string."""
    return " ".join(f"{math.degrees(v):.{digits}f}" for v in values)


def fmt_xyz_mm(p: NDArray[np.float64]) -> str:
    """A point (3,) m as "(x, y, z) mm" for messages."""
    return "(" + ", ".join(f"{v * 1000:.1f}" for v in p) + ") mm"


def joint_unit(prismatic: bool | np.bool_) -> str:
    """The unit people see a joint's q in: ``"mm"`` (prismatic) or ``"deg"`` (revolute)."""
    return "mm" if prismatic else "deg"


def joint_scale(prismatic: bool | np.bool_) -> float:
    """Factor from a joint's q in SI (m or rad) to what people see (mm or deg)."""
    return 1000.0 if prismatic else 180.0 / math.pi


def fmt_joint(value: float, prismatic: bool | np.bool_, spec: str = ".2f", per: str = "") -> str:
    """A joint value in SI (m or rad; m/s or rad/s with ``per="/s"``) as people read it, formatted with ``spec``
    and its unit: ``"250.00 mm"``, ``"14.32 deg"``, ``"40.0 mm/s"``."""
    return f"{value * joint_scale(prismatic):{spec}} {joint_unit(prismatic)}{per}"


def fmt_joint_range(lower: float, upper: float, prismatic: bool | np.bool_, spec: str = ".2f") -> str:
    """A joint's limits in SI as ``"[0.00, 1000.00] mm"`` (or deg)."""
    k = joint_scale(prismatic)
    return f"[{lower * k:{spec}}, {upper * k:{spec}}] {joint_unit(prismatic)}"


def joints_json(
    values: NDArray[np.float64] | Sequence[float],
    prismatic: Sequence[bool] | NDArray[np.bool_],
    key: str = "q",
    units: bool = True,
) -> dict[str, list[Any]]:
    """Joint values (n,) SI for ``--json``: ``{key}_deg`` (deg) when every joint is revolute, else ``key`` in SI
    and, with ``units``, ``{key}_units`` naming each one's unit (``"m"`` or ``"rad"``), as ``ik --json`` does."""
    flags = [bool(p) for p in prismatic]
    if not any(flags):
        return {f"{key}_deg": np.degrees(np.asarray(values, dtype=float)).tolist()}
    out: dict[str, list[Any]] = {key: np.asarray(values, dtype=float).tolist()}
    if units:
        out[f"{key}_units"] = ["m" if p else "rad" for p in flags]
    return out
