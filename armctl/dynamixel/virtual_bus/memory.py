"""Control-table memory of one emulated servo: the address map of a model, and the access rules of a write.

:func:`memory_map` lays out a model's items (:func:`armctl.dynamixel.control_table.control_table`: addresses and
sizes from the SDK's model files, defaults, access and ranges from :mod:`armctl.dynamixel.control_table_data`,
Indirect Address/Data blocks included). :class:`ControlTableMemory`, the base of
:class:`~armctl.dynamixel.virtual_bus.servo.VirtualServo`, owns the bytes: typed access by item name, a protocol
Read, and the checks a protocol Write must pass before anything is applied (the servo's side effects are its
:meth:`~ControlTableMemory._commit`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache

from armctl.dynamixel import control_table_data as ctd
from armctl.dynamixel.control_table import MULTI_TURN_MODES, ControlItem, control_table
from armctl.dynamixel.protocol2 import ErrorCode
from armctl.model.servos import ServoModel

__all__ = ["MemoryMap", "memory_map", "ControlTableMemory", "GOAL_ITEMS"]


@dataclass(frozen=True)
class MemoryMap:
    """A model's control table laid out in memory: its items by name, the item owning each address (None: a
    gap), and the size in bytes."""

    items: Mapping[str, ControlItem]
    owner: tuple[ControlItem | None, ...]  # per address
    size: int


@cache
def memory_map(model_name: str) -> MemoryMap:
    """The :class:`MemoryMap` of ``model_name``."""
    items = control_table(model_name)
    size = max(it.address + it.size for it in items.values())
    owner: list[ControlItem | None] = [None] * size
    for it in items.values():
        for a in range(it.address, it.address + it.size):
            owner[a] = it
    return MemoryMap(items, tuple(owner), size)


#: The goal items: read-only while a fired Bus Watchdog is not cleared; a write can turn torque on (Drive Mode).
GOAL_ITEMS = ("Goal PWM", "Goal Current", "Goal Velocity", "Goal Position")


class ControlTableMemory:
    """Bytes of a ``model`` servo's control table (all zero until the servo loads its defaults) and the rules for
    reading and writing them. A subclass adds the side effects of a write in :meth:`_commit`."""

    def __init__(self, model: ServoModel) -> None:
        self.model = model
        self._map = memory_map(model.name)
        self.mem = bytearray(self._map.size)

    def item(self, name: str) -> ControlItem:
        """The control-table item called ``name``; ``KeyError`` naming the model when it has none."""
        try:
            return self._map.items[name]
        except KeyError:
            raise KeyError(f"{self.model.name} has no control-table item {name!r}") from None

    def has(self, name: str) -> bool:
        return name in self._map.items

    @property
    def id(self) -> int:
        """The ID register."""
        return self._raw("ID")

    @property
    def hardware_error(self) -> int:
        """The Hardware Error Status register (0: no error latched)."""
        return self._raw("Hardware Error Status")

    def _raw(self, name: str) -> int:
        it = self._map.items[name]
        return it.decode(self.mem[it.address : it.address + it.size])

    @staticmethod
    def _encode(it: ControlItem, value: int) -> bytes:
        """``value`` as the bytes of ``it``, in two's complement and wrapped to its size (memory holds what it is
        given; the range checks are :meth:`write_bytes`'s)."""
        return (int(value) & ((1 << (8 * it.size)) - 1)).to_bytes(it.size, "little")

    def _store(self, name: str, value: int) -> None:
        it = self._map.items.get(name)
        if it is not None:
            self.mem[it.address : it.address + it.size] = self._encode(it, value)

    def _commit(self, it: ControlItem, value: int, now: float) -> None:
        """Apply a checked write of ``value`` to ``it`` at time ``now`` (s): here, store it."""
        self._store(it.name, value)

    def _load_defaults(self, *, eeprom: bool) -> None:
        """Every item of the EEPROM area (``eeprom``) or of the RAM area back to its factory default."""
        for it in self._map.items.values():
            if it.eeprom == eeprom:
                self._store(it.name, it.info.default or 0)

    def _indirect_target(self, it: ControlItem) -> int:
        """The address Indirect Data item ``it`` maps to (its Indirect Address value)."""
        assert it.indirect_address is not None
        return int.from_bytes(self.mem[it.indirect_address : it.indirect_address + 2], "little")

    def read_bytes(self, address: int, length: int) -> tuple[int, bytes]:
        """``(error number, data)`` for a Read of ``length`` bytes at ``address`` (state must be up to date)."""
        if length <= 0 or address < 0 or address + length > self._map.size:
            return ErrorCode.ACCESS, b""
        data = bytearray(self.mem[address : address + length])
        owner = self._map.owner
        for i in range(length):
            it = owner[address + i]
            if it is not None and it.indirect_address is not None:
                target = self._indirect_target(it)
                if 0 <= target < self._map.size:
                    data[i] = self.mem[target]
        return ErrorCode.NONE, bytes(data)

    def write_bytes(
        self, address: int, data: bytes, now: float, *, check: bool = True, apply: bool = True, secondary: bool = False
    ) -> tuple[int, str]:
        """Validate (when ``check``) and apply (when ``apply``) a protocol Write of ``data`` at ``address``;
        ``secondary``: sent to this servo's Secondary ID. Returns ``(error number, reason)``.

        Nothing is applied when any check fails. Bytes written to Indirect Data go to the mapped address.
        """
        size = self._map.size
        if not data or address < 0 or address + len(data) > size:
            return ErrorCode.ACCESS, "address outside the control table"
        owner = self._map.owner
        targets: dict[int, int] = {}  # address -> new byte, Indirect Data resolved to its target
        plain: set[int] = set()  # addresses written directly (not through Indirect Data)
        for i, byte in enumerate(data):
            a = address + i
            it = owner[a]
            if it is None:
                return ErrorCode.ACCESS, f"address {a} is not defined"
            if it.indirect_address is not None:
                target = self._indirect_target(it)
                if not 0 <= target < size or owner[target] is None:
                    return ErrorCode.ACCESS, f"indirect target {target} is not defined"
                targets[target] = byte
            else:
                targets[a] = byte
                plain.add(a)
        # Per item: the current bytes with the new ones laid over them.
        new_bytes: dict[str, bytearray] = {}
        for a, byte in targets.items():
            it = owner[a]
            assert it is not None
            buf = new_bytes.setdefault(it.name, bytearray(self.mem[it.address : it.address + it.size]))
            buf[a - it.address] = byte
        items = sorted((self._map.items[n] for n in new_bytes), key=lambda it: it.address)
        values: dict[str, int] = {}
        for it in items:
            values[it.name] = it.decode(new_bytes[it.name])
        if secondary and any(it.eeprom for it in items):
            return ErrorCode.ACCESS, "EEPROM cannot be written through the Secondary ID"
        if check:
            torque_on = self._raw("Torque Enable") == 1
            for it in items:
                if it.info.access != "RW":
                    return ErrorCode.ACCESS, f"{it.name} is read-only"
            for it in items:
                if it.eeprom and torque_on:
                    return ErrorCode.ACCESS, f"{it.name} is in the EEPROM area and Torque Enable is 1"
            for it in items:
                covered = sum(1 for a in range(it.address, it.address + it.size) if a in plain)
                if 0 < covered < it.size:
                    return ErrorCode.DATA_LENGTH, f"{it.name} is {it.size} bytes, {covered} written"
            for it in items:
                code, why = self._check_value(it, values[it.name], values)
                if code:
                    return code, why
        if apply:
            for it in items:
                self._commit(it, values[it.name], now)
        return ErrorCode.NONE, ""

    def _bound(self, bound: int | str, values: Mapping[str, int]) -> int:
        if isinstance(bound, int):
            return bound
        sign = -1 if bound.startswith("-") else 1
        name = bound.lstrip("-")
        return sign * (values[name] if name in values else self._raw(name))

    def _check_value(self, it: ControlItem, value: int, values: Mapping[str, int]) -> tuple[int, str]:
        name, info = it.name, it.info
        if name in GOAL_ITEMS and self._raw("Bus Watchdog") == ctd.BUS_WATCHDOG_ERROR:
            return ErrorCode.DATA_RANGE, f"{name} is read-only while the Bus Watchdog error is set"
        if name == "Goal Position" and values.get("Operating Mode", self._raw("Operating Mode")) in MULTI_TURN_MODES:
            low, high = ctd.EXTENDED_POSITION_RANGE
            if not low <= value <= high:
                return ErrorCode.DATA_RANGE, f"{name} {value} outside {low} ~ {high}"
            return ErrorCode.NONE, ""
        if info.values is not None and value not in info.values:
            return ErrorCode.DATA_RANGE, f"{name} {value} is not one of {info.values}"
        if info.range is not None:
            low_b, high_b = info.range
            low, high = self._bound(low_b, values), self._bound(high_b, values)
            if not low <= value <= high:
                is_limit = isinstance(low_b, str) or isinstance(high_b, str)
                return (
                    ErrorCode.DATA_LIMIT if is_limit else ErrorCode.DATA_RANGE
                ), f"{name} {value} outside {low} ~ {high}"
        if name == "Torque Enable" and value == 1 and self.hardware_error:
            return ErrorCode.RESULT_FAIL, "torque cannot be enabled while a hardware error is latched"
        return ErrorCode.NONE, ""
