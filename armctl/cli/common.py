"""Helpers shared by the CLI commands: loading the arm, parsing angle lists, printing tables."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armctl.model.arm import Arm
from armctl.model.arm_file import load_arm


class UsageError(Exception):
    """Bad command-line input that argparse could not catch (e.g. the wrong number of joint angles): exit 2."""


def add_config_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", metavar="CONFIG", help="arm description (TOML), e.g. hardware_configs/wx250s.toml")


def add_json_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of text")


def arm_from(args: argparse.Namespace) -> Arm:
    return load_arm(args.config)


def joint_angles_deg(arm: Arm, values: Sequence[float] | None, flag: str) -> NDArray[np.float64]:
    """Joint angles from a CLI flag in degrees → rad (n,); None → the home pose."""
    if values is None:
        return arm.home.copy()
    if len(values) != arm.n:
        raise UsageError(f"{flag} needs {arm.n} angles in degrees ({', '.join(arm.joint_names)}), got {len(values)}")
    q = np.radians(np.asarray(values, dtype=float))
    if not np.all(np.isfinite(q)):
        raise UsageError(f"{flag}: angles must be finite numbers")
    return q


def print_json(obj: Any) -> None:
    print(json.dumps(obj, indent=None, allow_nan=False))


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
