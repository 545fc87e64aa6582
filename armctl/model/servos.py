"""Dynamixel servo models: the physical data armctl needs about each model.

Control-table addresses and sizes are *not* typed here: they are read from the model files that ROBOTIS ships
inside the ``dynamixel-sdk`` package (``dynamixel_easy_sdk/control_table/*.model``), see :func:`control_table`.
What the SDK files do not carry (model number, encoder resolution, stall torque, no-load speed) comes from the
ROBOTIS e-Manual page of each model, at the nominal voltage given below.
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass
from functools import cache
from pathlib import Path

__all__ = ["ServoModel", "ControlItem", "SERVO_MODELS", "servo_model", "control_table", "model_by_number"]


@dataclass(frozen=True)
class ServoModel:
    """One Dynamixel model. ``stall_torque`` in N·m and ``no_load_speed`` in rad/s at ``voltage`` volts."""

    name: str  # as written in configs, e.g. "XM430-W350"
    sdk_file: str  # control-table file name inside dynamixel_easy_sdk/control_table
    ticks_per_rev: int  # position resolution
    stall_torque: float  # N·m
    no_load_speed: float  # rad/s
    voltage: float  # V, where the two figures above hold

    @property
    def model_number(self) -> int:
        """Value of the Model Number register (address 0), from the SDK's ``dynamixel.model`` list."""
        return _sdk_model_numbers()[self.sdk_file]

    @property
    def ticks_per_rad(self) -> float:
        """Encoder ticks per radian of output shaft."""
        return self.ticks_per_rev / (2.0 * math.pi)

    @property
    def center_tick(self) -> int:
        """The tick at the middle of the single-turn range (2048 for 4096-tick models)."""
        return self.ticks_per_rev // 2


def _rpm(value: float) -> float:
    return value * 2.0 * math.pi / 60.0


# e-Manual figures (emanual.robotis.com/docs/en/dxl/x/<model>/, "Specifications"): stall torque and no-load speed.
SERVO_MODELS: dict[str, ServoModel] = {
    m.name: m
    for m in (
        ServoModel("XM430-W350", "xm430_w350.model", 4096, 4.1, _rpm(46.0), 12.0),
        ServoModel("XM430-W210", "xm430_w210.model", 4096, 3.0, _rpm(77.0), 12.0),
        ServoModel("XH430-W350", "xh430_w350.model", 4096, 3.4, _rpm(30.0), 12.0),
        ServoModel("XL430-W250", "xl430_w250.model", 4096, 1.5, _rpm(57.0), 12.0),
        ServoModel("XM540-W270", "xm540_w270.model", 4096, 10.6, _rpm(30.0), 12.0),
        ServoModel("XM540-W150", "xm540_w150.model", 4096, 7.3, _rpm(53.0), 12.0),
        ServoModel("XL330-M288", "xl330_m288.model", 4096, 0.52, _rpm(103.0), 5.0),
    )
}


def servo_model(name: str) -> ServoModel:
    """The :class:`ServoModel` called ``name`` (e.g. ``"XM430-W350"``); ``KeyError`` listing the known names."""
    try:
        return SERVO_MODELS[name]
    except KeyError:
        raise KeyError(f"unknown servo model {name!r}; known: {', '.join(sorted(SERVO_MODELS))}") from None


def model_by_number(model_number: int) -> ServoModel | None:
    """The known model whose Model Number register reads ``model_number``, or None."""
    for model in SERVO_MODELS.values():
        if model.model_number == model_number:
            return model
    return None


@dataclass(frozen=True)
class ControlItem:
    """One control-table entry: byte address and size in bytes."""

    address: int
    size: int


def _sdk_control_table_dir() -> Path:
    # Locate the data files without importing dynamixel_easy_sdk (its __init__ pulls in the serial stack).
    spec = importlib.util.find_spec("dynamixel_easy_sdk")
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError("dynamixel-sdk is not installed (it ships the control-table files)")
    return Path(list(spec.submodule_search_locations)[0]) / "control_table"


@cache
def _sdk_model_numbers() -> dict[str, int]:
    """``{"xm430_w350.model": 1020, ...}`` from the SDK's model list."""
    numbers: dict[str, int] = {}
    lines = (_sdk_control_table_dir() / "dynamixel.model").read_text(encoding="utf-8").splitlines()
    for line in lines[1:]:
        parts = line.split("\t")
        if len(parts) >= 2 and parts[0].strip().isdigit():
            numbers[parts[1].strip()] = int(parts[0])
    return numbers


@cache
def control_table(model_name: str) -> dict[str, ControlItem]:
    """Control table of ``model_name`` as ``{"Goal Position": ControlItem(116, 4), ...}``, read from the SDK's file."""
    path = _sdk_control_table_dir() / servo_model(model_name).sdk_file
    table: dict[str, ControlItem] = {}
    in_table = False
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.strip()
        if line.startswith("["):
            in_table = line == "[control table]"
            continue
        parts = line.split("\t")
        if in_table and len(parts) >= 3 and parts[0].isdigit():
            # The SDK files list indirect-address aliases after the real entries; keep the first occurrence.
            table.setdefault(parts[2], ControlItem(int(parts[0]), int(parts[1])))
    return table
