"""Dynamixel servo models: the physical facts armctl needs about each model, in one catalogue.

Every figure comes from the ROBOTIS e-Manual page of the model (emanual.robotis.com/docs/en/dxl/x/<model>/,
"Specifications"): model number, encoder resolution, stall torque and no-load speed at the nominal voltage given,
and mass. Control-table addresses and sizes are *not* typed here: :mod:`armctl.dynamixel.control_table` reads them
from the model files that ROBOTIS ships inside ``dynamixel-sdk`` (file name :attr:`ServoModel.sdk_file`), and a
test checks each model number against the SDK's own list.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ServoModel", "SERVO_MODELS", "DEFAULT_SERVO", "servo_model", "model_by_number"]


@dataclass(frozen=True)
class ServoModel:
    """One Dynamixel model. ``stall_torque`` in N·m and ``no_load_speed`` in rad/s at ``voltage`` volts; ``mass``
    in kg."""

    name: str  # as written in configs, e.g. "XM430-W350"
    model_number: int  # value of the Model Number register (address 0)
    sdk_file: str  # control-table file name inside dynamixel_easy_sdk/control_table
    ticks_per_rev: int  # position resolution
    stall_torque: float  # N·m
    no_load_speed: float  # rad/s
    voltage: float  # V, where the two figures above hold
    mass: float  # kg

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


SERVO_MODELS: dict[str, ServoModel] = {
    m.name: m
    for m in (
        # name, model number, SDK file, ticks/rev, stall torque N·m, no-load speed, at V, mass kg
        ServoModel("XM430-W350", 1020, "xm430_w350.model", 4096, 4.1, _rpm(46.0), 12.0, 0.082),
        ServoModel("XM430-W210", 1030, "xm430_w210.model", 4096, 3.0, _rpm(77.0), 12.0, 0.082),
        ServoModel("XH430-W350", 1000, "xh430_w350.model", 4096, 3.4, _rpm(30.0), 12.0, 0.082),
        ServoModel("XL430-W250", 1060, "xl430_w250.model", 4096, 1.5, _rpm(61.0), 12.0, 0.057),
        ServoModel("XM540-W270", 1120, "xm540_w270.model", 4096, 10.6, _rpm(30.0), 12.0, 0.165),
        ServoModel("XM540-W150", 1130, "xm540_w150.model", 4096, 7.3, _rpm(53.0), 12.0, 0.165),
        ServoModel("XL330-M288", 1200, "xl330_m288.model", 4096, 0.52, _rpm(103.0), 5.0, 0.018),
        ServoModel("XL330-M077", 1190, "xl330_m077.model", 4096, 0.215, _rpm(383.0), 5.0, 0.018),
    )
}

#: The servo assumed where an arm description names none (the textbook chains' joints, a gripper without servo):
#: the twin and the feed-forward model put it behind a gearbox (:mod:`armctl.dynamics.drives`).
DEFAULT_SERVO: ServoModel = SERVO_MODELS["XM430-W350"]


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
