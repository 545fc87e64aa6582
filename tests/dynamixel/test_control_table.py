"""Tests of armctl.dynamixel.control_table and its e-Manual data (armctl.dynamixel.control_table_data): the SDK's
model files joined with the e-Manual facts, one ControlItem per item, the operating modes, the shared Registers."""

from __future__ import annotations

import dataclasses

import pytest

from armctl.dynamixel import control_table as ct
from armctl.dynamixel import control_table_data as ctd
from armctl.dynamixel.control_table import ControlMode, Item, Registers, control_table, sdk_model_numbers
from armctl.errors import BackendError
from armctl.model.servos import SERVO_MODELS

XM = "XM430-W350"
XL = "XL430-W250"


@pytest.mark.parametrize("model", sorted(SERVO_MODELS))
def test_control_table_data_covers_sdk_items(model):
    table = control_table(model)
    data = ctd.DATA[model]
    for name, item in table.items():
        if name.startswith("Indirect "):
            continue
        assert name in data, f"{model}: no data for {name}"
        assert data[name].area == ("EEPROM" if item.address < ctd.EEPROM_END else "RAM"), name
        assert item.info is data[name] and item.eeprom == (data[name].area == "EEPROM")
    for name, info in data.items():
        assert name in table, f"{model}: {name} is not in the SDK file"
        assert info.access in ("R", "RW")
        if info.default is not None and isinstance(info.range, tuple) and all(isinstance(b, int) for b in info.range):
            assert info.range[0] <= info.default <= info.range[1], name
    assert data["Model Number"].default == SERVO_MODELS[model].model_number


@pytest.mark.parametrize("model", sorted(SERVO_MODELS))
def test_model_numbers_are_the_sdks(model):
    servo = SERVO_MODELS[model]
    assert sdk_model_numbers()[servo.sdk_file] == servo.model_number


def test_xm430_and_xl430_key_facts():
    xm, xl = ctd.DATA[XM], ctd.DATA[XL]
    assert xm["Return Delay Time"].default == 250 and xm["Velocity Limit"].default == 200
    assert xl["Velocity Limit"].default == 265 and xl["Max Voltage Limit"].default == 140
    assert xm["Goal Position"].range == ("Min Position Limit", "Max Position Limit")
    assert xm["Present Position"].access == "R" and xm["Torque Enable"].access == "RW"


def test_xm430_items_sit_where_the_emanual_says():
    table = control_table(XM)
    # (address, size, signed) from the e-Manual's XM430-W350 control table
    expected = {
        "Model Number": (0, 2, False),
        "Operating Mode": (11, 1, False),
        "Homing Offset": (20, 4, True),
        "Torque Enable": (64, 1, False),
        "Bus Watchdog": (98, 1, True),
        "Goal Position": (116, 4, True),
        "Present Current": (126, 2, True),
        "Present Position": (132, 4, True),
    }
    for name, (address, size, signed) in expected.items():
        item = table[name]
        assert (item.name, item.address, item.size, item.signed) == (name, address, size, signed)


def test_a_control_item_encodes_and_decodes_its_bytes():
    goal, torque = control_table(XM)["Goal Position"], control_table(XM)["Torque Enable"]
    assert goal.encode(-1) == b"\xff\xff\xff\xff" and goal.decode(b"\xff\xff\xff\xff") == -1
    assert goal.decode(goal.encode(1_048_575)) == 1_048_575
    assert torque.encode(1) == b"\x01" and torque.decode(b"\xff") == 255
    with pytest.raises(OverflowError):
        torque.encode(256)


def test_indirect_blocks_are_expanded_entry_by_entry():
    table = control_table(XM)
    # e-Manual: Indirect Address 1 ~ 28 at 168 ~ 222, Indirect Data 1 ~ 28 at 224 ~ 251; 29 ~ 56 at 578 / 634
    assert (table["Indirect Address 1"].address, table["Indirect Address 28"].address) == (168, 222)
    assert (table["Indirect Data 1"].address, table["Indirect Data 28"].address) == (224, 251)
    assert (table["Indirect Address 29"].address, table["Indirect Data 56"].address) == (578, 661)
    assert table["Indirect Data 2"].indirect_address == 170 and table["Indirect Address 2"].info.default == 225
    assert table["Indirect Address 1"].indirect_address is None
    xl330 = control_table("XL330-M288")
    assert "Indirect Address 20" in xl330 and "Indirect Address 21" not in xl330


def test_operating_mode_values_are_the_control_modes():
    assert ctd.DATA[XM]["Operating Mode"].values == tuple(sorted(ControlMode))
    assert ctd.DATA[XM]["Operating Mode"].default == ControlMode.POSITION
    assert set(ctd.DATA[XL]["Operating Mode"].values) < set(ControlMode)  # no current control on the XL430
    assert ct.MULTI_TURN_MODES < ct.POSITION_CONTROL_MODES
    assert ControlMode.EXTENDED_POSITION == 4 and ControlMode.PWM == 16


def test_registers_share_one_place_per_item_and_follow_aliases():
    regs = Registers(SERVO_MODELS.values())
    assert regs.address(Item.GOAL_POSITION) == 116 and regs.size(Item.GOAL_POSITION) == 4
    assert regs.span((Item.PRESENT_CURRENT, Item.PRESENT_VELOCITY, Item.PRESENT_POSITION)) == (126, 10)
    assert Registers([SERVO_MODELS[XL]]).item(Item.PRESENT_CURRENT).name == "Present Load"
    block = bytes(4) + Registers([SERVO_MODELS[XM]]).encode(Item.PRESENT_POSITION, -5)
    assert regs.decode(block, 128, Item.PRESENT_POSITION) == -5


def test_registers_refuse_models_that_place_an_item_differently(monkeypatch):
    real = control_table

    def moved(model_name):
        table = dict(real(model_name))
        if model_name == XL:
            table["Goal Position"] = dataclasses.replace(table["Goal Position"], address=120)
        return table

    monkeypatch.setattr(ct, "control_table", moved)
    with pytest.raises(BackendError, match="place Goal Position differently"):
        Registers([SERVO_MODELS[XM], SERVO_MODELS[XL]])
