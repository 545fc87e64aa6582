"""Helpers shared by the CLI commands: the CONFIG argument and --json flag, loading the arm, angle lists in degrees."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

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


def print_json(obj: Any) -> None:
    print(json.dumps(obj, indent=None, allow_nan=False))
