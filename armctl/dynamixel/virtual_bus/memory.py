"""Control-table memory of one emulated servo: the address map of a model, and the access rules of a write.

:func:`_memory_map` lays out a model's items (addresses and sizes from :func:`armctl.model.servos.control_table`,
defaults, access and ranges from :mod:`armctl.dynamixel.control_table_data`, Indirect Address/Data blocks included).
:class:`_ControlTableMemory` is the part of :class:`~armctl.dynamixel.virtual_bus.servo.VirtualServo` that owns the bytes:
typed access by item name, a protocol Read, and the checks a protocol Write must pass before anything is applied
(the servo's side effects live in its ``_commit``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache

from armctl.dynamixel import control_table_data as ctd
from armctl.dynamixel.protocol2 import ErrorCode
from armctl.model.servos import ServoModel, control_table


@dataclass(frozen=True)
class _Item:
    name: str
    address: int
    size: int
    info: ctd.ItemInfo
    indirect_data: int | None = None  # address of the Indirect Address item this data byte follows


@dataclass(frozen=True)
class _MemoryMap:
    items: dict[str, _Item]
    owner: tuple[_Item | None, ...]  # per address
    size: int


@cache
def _memory_map(model_name: str) -> _MemoryMap:
    table = control_table(model_name)
    data = ctd.DATA[model_name]
    items: dict[str, _Item] = {}
    for name, entry in table.items():
        if name.startswith("Indirect "):
            continue  # built from INDIRECT_BLOCKS below (the SDK lists only anchors and aliases)
        info = data.get(name)
        if info is None:
            area = "EEPROM" if entry.address < ctd.EEPROM_END else "RAM"
            info = ctd.ItemInfo(area, "RW", 0)
        items[name] = _Item(name, entry.address, entry.size, info)
    for addr_anchor, data_anchor, count, addr_range in ctd.INDIRECT_BLOCKS.get(model_name, ()):
        a0, d0 = table[addr_anchor].address, table[data_anchor].address
        first = int(addr_anchor.rsplit(" ", 1)[-1]) if addr_anchor[-1].isdigit() else None
        if first is None:  # an alias anchor: number the block after the preceding one
            first = 1 + sum(1 for n in items if n.startswith("Indirect Address "))
        for k in range(count):
            n = first + k
            items[f"Indirect Address {n}"] = _Item(
                f"Indirect Address {n}", a0 + 2 * k, 2, ctd.ItemInfo("RAM", "RW", d0 + k, addr_range)
            )
            items[f"Indirect Data {n}"] = _Item(
                f"Indirect Data {n}", d0 + k, 1, ctd.ItemInfo("RAM", "RW", 0, (0, 255)), indirect_data=a0 + 2 * k
            )
    size = max(it.address + it.size for it in items.values())
    owner: list[_Item | None] = [None] * size
    for it in items.values():
        for a in range(it.address, it.address + it.size):
            owner[a] = it
    return _MemoryMap(items, tuple(owner), size)


def _to_unsigned(value: int, size: int) -> int:
    return value & ((1 << (8 * size)) - 1)


def _to_signed(value: int, size: int) -> int:
    bits = 8 * size
    return value - (1 << bits) if value & (1 << (bits - 1)) else value


def _to_bytes(value: int, size: int) -> bytes:
    """``value`` as the ``size`` little-endian bytes of an item (negative values in two's complement)."""
    return _to_unsigned(int(value), size).to_bytes(size, "little")


def _from_bytes(it: _Item, data: bytes | bytearray) -> int:
    """The value of item ``it`` held in ``data`` (its bytes), signed where the item is."""
    value = int.from_bytes(data, "little")
    return _to_signed(value, it.size) if it.info.signed else value


_GOAL_ITEMS = ("Goal PWM", "Goal Current", "Goal Velocity", "Goal Position")
_POSITION_MODES = (3, 4, 5)


class _ControlTableMemory:
    """Bytes of a servo's control table and the rules for reading and writing them (a mixin of ``VirtualServo``).

    The host sets ``model``, ``_map`` and ``mem`` and provides ``hardware_error`` and ``_commit(item, value, now)``.
    """

    model: ServoModel
    _map: _MemoryMap
    mem: bytearray

    def _item(self, name: str) -> _Item:
        try:
            return self._map.items[name]
        except KeyError:
            raise KeyError(f"{self.model.name} has no control-table item {name!r}") from None

    def has(self, name: str) -> bool:
        return name in self._map.items

    def _raw(self, name: str) -> int:
        it = self._map.items[name]
        return _from_bytes(it, self.mem[it.address : it.address + it.size])

    def _store(self, name: str, value: int) -> None:
        it = self._map.items.get(name)
        if it is not None:
            self.mem[it.address : it.address + it.size] = _to_bytes(value, it.size)

    def _load_defaults(self, *, eeprom: bool) -> None:
        """Every item of the EEPROM area (``eeprom``) or of the RAM area back to its factory default."""
        for it in self._map.items.values():
            if (it.address < ctd.EEPROM_END) == eeprom:
                self._store(it.name, it.info.default or 0)

    def _indirect_target(self, it: _Item) -> int:
        """The address Indirect Data item ``it`` maps to (its Indirect Address value)."""
        assert it.indirect_data is not None
        return int.from_bytes(self.mem[it.indirect_data : it.indirect_data + 2], "little")

    def read_bytes(self, address: int, length: int) -> tuple[int, bytes]:
        """``(error number, data)`` for a Read of ``length`` bytes at ``address`` (state must be up to date)."""
        if length <= 0 or address < 0 or address + length > self._map.size:
            return ErrorCode.ACCESS, b""
        data = bytearray(self.mem[address : address + length])
        owner = self._map.owner
        for i in range(length):
            it = owner[address + i]
            if it is not None and it.indirect_data is not None:
                target = self._indirect_target(it)
                if 0 <= target < self._map.size:
                    data[i] = self.mem[target]
        return ErrorCode.NONE, bytes(data)

    def _write(
        self, address: int, data: bytes, now: float, *, check: bool = True, apply: bool = True, secondary: bool = False
    ) -> tuple[int, str]:
        """Validate (when ``check``) and apply (when ``apply``) a write; returns ``(error number, reason)``.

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
            if it.indirect_data is not None:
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
            values[it.name] = _from_bytes(it, new_bytes[it.name])
        if secondary and any(it.address < ctd.EEPROM_END for it in items):
            return ErrorCode.ACCESS, "EEPROM cannot be written through the Secondary ID"
        if check:
            torque_on = self._raw("Torque Enable") == 1
            for it in items:
                if it.info.access != "RW":
                    return ErrorCode.ACCESS, f"{it.name} is read-only"
            for it in items:
                if it.address < ctd.EEPROM_END and torque_on:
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

    def _check_value(self, it: _Item, value: int, values: Mapping[str, int]) -> tuple[int, str]:
        name, info = it.name, it.info
        if name in _GOAL_ITEMS and self._raw("Bus Watchdog") == ctd.BUS_WATCHDOG_ERROR:
            return ErrorCode.DATA_RANGE, f"{name} is read-only while the Bus Watchdog error is set"
        if name == "Goal Position" and values.get("Operating Mode", self._raw("Operating Mode")) in (4, 5):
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
