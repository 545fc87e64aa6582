"""Helpers shared by the CLI commands: the CONFIG argument and --json flag, loading the arm, angle lists in degrees."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armctl.cli.numbers import LengthValue
from armctl.errors import UsageError
from armctl.model.arm import Arm
from armctl.model.arm_file import load_arm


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


def joint_values(arm: Arm, values: Sequence[float] | None, flag: str) -> NDArray[np.float64]:
    """``--q``/``--q0`` → q (n,) in SI: a bare number is deg (mm for a prismatic joint), a :class:`LengthValue` is
    m and only a prismatic joint takes one; None → home. An arm without prismatic joints: as everywhere else."""
    if values is None or not arm.has_prismatic:
        if values is not None and any(isinstance(v, LengthValue) for v in values):
            raise UsageError(f"{flag}: a length is a prismatic joint's value; {arm.name} has none (angles in deg)")
        return joint_angles_deg(arm, values, flag)
    if len(values) != arm.n:
        units = ", ".join(f"{j.name} [{j.unit}]" for j in arm.joints)
        raise UsageError(f"{flag} needs {arm.n} values ({units}), got {len(values)}")
    q = np.empty(arm.n)
    for i, (v, joint) in enumerate(zip(values, arm.joints)):
        if isinstance(v, LengthValue) and not joint.prismatic:
            raise UsageError(f"{flag}: {joint.name} is revolute: give degrees, not a length ({float(v):g} m)")
        q[i] = float(v) if isinstance(v, LengthValue) else float(v) / joint.to_display
    return q


_json_printed = False  # whether this command printed its JSON object (main() adds one for a failure if not)


def output_path(path: str, flag: str) -> Path:
    """``path`` as an output file: UsageError (exit 2) naming ``flag`` if its folder does not exist or it names
    a folder."""
    out = Path(path)
    if out.is_dir():
        raise UsageError(f"{flag} {path} is a folder: give a file name")
    if not out.parent.is_dir():
        raise UsageError(f"{flag} {path}: the folder {out.parent} does not exist")
    return out


def print_json(obj: Any) -> None:
    """Print ``obj`` as one line of JSON (NaN refused: JSON has none)."""
    global _json_printed
    print(json.dumps(obj, indent=None, allow_nan=False), flush=True)
    _json_printed = True


def json_printed() -> bool:
    """Whether :func:`print_json` printed since the last :func:`reset_json_printed`."""
    return _json_printed


def reset_json_printed() -> None:
    global _json_printed
    _json_printed = False
