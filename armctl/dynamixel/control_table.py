"""The X-series control table as armctl uses it: one :class:`ControlItem` type, built once per model.

:func:`control_table` joins two sources: the addresses and sizes in the model files that ROBOTIS ships inside the
``dynamixel-sdk`` package (``dynamixel_easy_sdk/control_table/*.model``, read here without importing the SDK), and
the e-Manual facts those files do not carry (area, access, default, range, signedness:
:mod:`armctl.dynamixel.control_table_data`). The SDK files list only the first entry of each Indirect Address /
Indirect Data block; the table expands every entry. The emulated servos' memory, the pre-flight checks and the
per-cycle Sync Read/Write all read this one table.

:class:`ControlMode` names the values of the Operating Mode register; :class:`Item` the items the backend reads
and writes, and :class:`Registers` where they sit, checked to be the same on every servo of an arm (one Sync
Read/Write must serve them all).
"""

from __future__ import annotations

import importlib.util
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from enum import Enum, IntEnum
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from armctl.dynamixel import control_table_data as ctd
from armctl.errors import BackendError
from armctl.model.servos import ServoModel, servo_model

if TYPE_CHECKING:
    from armctl.dynamixel.servo_map import ServoMap

__all__ = [
    "ControlMode",
    "POSITION_CONTROL_MODES",
    "MULTI_TURN_MODES",
    "ControlItem",
    "control_table",
    "sdk_model_numbers",
    "Item",
    "Registers",
]


class ControlMode(IntEnum):
    """Values of the Operating Mode register (address 11; ROBOTIS e-Manual, X-series, "Operating Mode")."""

    CURRENT = 0  # Current Control Mode
    VELOCITY = 1  # Velocity Control Mode
    POSITION = 3  # Position Control Mode: one turn, within Min/Max Position Limit (the factory setting)
    EXTENDED_POSITION = 4  # Extended Position Control Mode: multi-turn, ±256 rev
    CURRENT_BASED_POSITION = 5  # Current-based Position Control Mode: multi-turn, with a current limit
    PWM = 16  # PWM Control Mode


#: The modes in which a servo drives to Goal Position along its profile.
POSITION_CONTROL_MODES = frozenset(
    {ControlMode.POSITION, ControlMode.EXTENDED_POSITION, ControlMode.CURRENT_BASED_POSITION}
)
#: The position modes whose Goal Position range is :data:`~armctl.dynamixel.control_table_data.EXTENDED_POSITION_RANGE`.
MULTI_TURN_MODES = frozenset({ControlMode.EXTENDED_POSITION, ControlMode.CURRENT_BASED_POSITION})


@dataclass(frozen=True)
class ControlItem:
    """One control-table item of a model: its name in the SDK's files, byte address and size, and what the
    e-Manual says about it (``info``). An Indirect Data byte also names the Indirect Address item that maps it."""

    name: str
    address: int
    size: int
    info: ctd.ItemInfo
    indirect_address: int | None = None  # Indirect Data n: the address of Indirect Address n

    @property
    def signed(self) -> bool:
        """Whether the value is two's complement."""
        return self.info.signed

    @property
    def eeprom(self) -> bool:
        """Whether the item is in the EEPROM area (writable only with Torque Enable = 0)."""
        return self.address < ctd.EEPROM_END

    def decode(self, data: bytes | bytearray) -> int:
        """The value held in ``data``, this item's ``size`` little-endian bytes."""
        return int.from_bytes(data, "little", signed=self.signed)

    def encode(self, value: int) -> bytes:
        """``value`` as this item's bytes; ``OverflowError`` when it does not fit."""
        return int(value).to_bytes(self.size, "little", signed=self.signed)


# ------------------------------------------------------------------------------------------- the SDK's files


def _sdk_control_table_dir() -> Path:
    # Locate the data files without importing dynamixel_easy_sdk (its __init__ pulls in the serial stack).
    spec = importlib.util.find_spec("dynamixel_easy_sdk")
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError("dynamixel-sdk is not installed (it ships the control-table files)")
    return Path(list(spec.submodule_search_locations)[0]) / "control_table"


@cache
def sdk_model_numbers() -> dict[str, int]:
    """``{"xm430_w350.model": 1020, ...}``: the SDK's own list of model numbers (``dynamixel.model``)."""
    numbers: dict[str, int] = {}
    lines = (_sdk_control_table_dir() / "dynamixel.model").read_text(encoding="utf-8").splitlines()
    for line in lines[1:]:
        parts = line.split("\t")
        if len(parts) >= 2 and parts[0].strip().isdigit():
            numbers[parts[1].strip()] = int(parts[0])
    return numbers


class _SdkEntry(NamedTuple):
    address: int
    size: int


def _sdk_entries(model: ServoModel) -> dict[str, _SdkEntry]:
    """``{"Goal Position": (116, 4), ...}`` as the SDK's file of ``model`` lists them (indirect anchors and
    aliases included)."""
    path = _sdk_control_table_dir() / model.sdk_file
    table: dict[str, _SdkEntry] = {}
    in_table = False
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.strip()
        if line.startswith("["):
            in_table = line == "[control table]"
            continue
        parts = line.split("\t")
        if in_table and len(parts) >= 3 and parts[0].isdigit():
            # The SDK files list indirect-address aliases after the real entries; keep the first occurrence.
            table.setdefault(parts[2], _SdkEntry(int(parts[0]), int(parts[1])))
    return table


@cache
def control_table(model_name: str) -> Mapping[str, ControlItem]:
    """Every item of ``model_name``'s control table by name, e.g. ``control_table("XM430-W350")["Goal Position"]``
    (address 116, 4 bytes, signed), Indirect Address/Data 1 ~ n included. Items the e-Manual data does not cover
    are taken as read-write, default 0."""
    entries = _sdk_entries(servo_model(model_name))
    data = ctd.DATA[model_name]
    items: dict[str, ControlItem] = {}
    for name, entry in entries.items():
        if name.startswith("Indirect "):
            continue  # built from INDIRECT_BLOCKS below (the SDK lists only anchors and aliases)
        info = data.get(name)
        if info is None:
            info = ctd.ItemInfo("EEPROM" if entry.address < ctd.EEPROM_END else "RAM", "RW", 0)
        items[name] = ControlItem(name, entry.address, entry.size, info)
    for addr_anchor, data_anchor, count, addr_range in ctd.INDIRECT_BLOCKS.get(model_name, ()):
        a0, d0 = entries[addr_anchor].address, entries[data_anchor].address
        first = int(addr_anchor.rsplit(" ", 1)[-1]) if addr_anchor[-1].isdigit() else None
        if first is None:  # an alias anchor: number the block after the preceding one
            first = 1 + sum(1 for n in items if n.startswith("Indirect Address "))
        for k in range(count):
            n = first + k
            address_item = ControlItem(
                f"Indirect Address {n}", a0 + 2 * k, 2, ctd.ItemInfo("RAM", "RW", d0 + k, addr_range)
            )
            items[address_item.name] = address_item
            items[f"Indirect Data {n}"] = ControlItem(
                f"Indirect Data {n}", d0 + k, 1, ctd.ItemInfo("RAM", "RW", 0, (0, 255)), indirect_address=a0 + 2 * k
            )
    return items


# ------------------------------------------------------------------------------- the items armctl drives


class Item(Enum):
    """Control-table items armctl uses; values are the item names in the SDK's model files."""

    RETURN_DELAY_TIME = "Return Delay Time"
    DRIVE_MODE = "Drive Mode"
    OPERATING_MODE = "Operating Mode"
    SECONDARY_ID = "Secondary(Shadow) ID"
    MAX_POSITION_LIMIT = "Max Position Limit"
    MIN_POSITION_LIMIT = "Min Position Limit"
    TORQUE_ENABLE = "Torque Enable"
    STATUS_RETURN_LEVEL = "Status Return Level"
    HARDWARE_ERROR_STATUS = "Hardware Error Status"
    BUS_WATCHDOG = "Bus Watchdog"
    FEEDFORWARD_2ND_GAIN = "Feedforward 2nd Gain"
    FEEDFORWARD_1ST_GAIN = "Feedforward 1st Gain"
    PROFILE_ACCELERATION = "Profile Acceleration"
    PROFILE_VELOCITY = "Profile Velocity"
    GOAL_POSITION = "Goal Position"
    PRESENT_CURRENT = "Present Current"  # "Present Load" on models without current sensing (same place)
    PRESENT_VELOCITY = "Present Velocity"
    PRESENT_POSITION = "Present Position"


_ALIASES = {Item.PRESENT_CURRENT: ("Present Current", "Present Load")}


class Registers:
    """Where each :class:`Item` sits, shared by every model in ``models`` (address, size and signedness the same,
    as one Sync Read/Write needs)."""

    def __init__(self, models: Iterable[ServoModel]) -> None:
        names = list(dict.fromkeys(m.name for m in models))
        self._items: dict[Item, ControlItem] = {}
        for item in Item:
            found: dict[tuple[int, int, bool], ControlItem] = {}
            for name in names:
                table = control_table(name)
                entry = next((n for n in _ALIASES.get(item, (item.value,)) if n in table), None)
                if entry is None:
                    raise BackendError(f"{name} has no {item.value} item in its control table")
                it = table[entry]
                found.setdefault((it.address, it.size, it.signed), it)
            if len(found) > 1:
                raise BackendError(
                    f"the servo models {', '.join(names)} place {item.value} differently "
                    f"({sorted(found)}); one Sync Read/Write cannot serve them all"
                )
            self._items[item] = next(iter(found.values()))

    @classmethod
    def of(cls, servo_map: ServoMap) -> Registers:
        """The registers of every servo in ``servo_map``."""
        return cls(c.model for c in servo_map.channels)

    def item(self, item: Item) -> ControlItem:
        """The control-table item behind ``item`` (the first model's, where aliases differ in name only)."""
        return self._items[item]

    def address(self, item: Item) -> int:
        return self._items[item].address

    def size(self, item: Item) -> int:
        return self._items[item].size

    def span(self, items: Iterable[Item]) -> tuple[int, int]:
        """``(start address, length)`` of the contiguous block covering ``items``."""
        chosen = [self._items[i] for i in items]
        start = min(it.address for it in chosen)
        return start, max(it.address + it.size for it in chosen) - start

    def decode(self, block: bytes, start: int, item: Item) -> int:
        """The value of ``item`` in ``block``, bytes read from address ``start`` on."""
        it = self._items[item]
        return it.decode(block[it.address - start : it.address - start + it.size])

    def encode(self, item: Item, value: int) -> bytes:
        return self._items[item].encode(value)
