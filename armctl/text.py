"""Human-facing text: aligned tables and number formats (degrees, millimetres) shared by the CLI, messages and benchmarks."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["fmt_deg", "fmt_xyz_mm", "table"]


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
