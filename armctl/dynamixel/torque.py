"""Torque on and off on every servo of an arm at once, without a jump (ROBOTIS e-Manual, X-series, "Torque Enable").

X-series servos head for Goal Position the moment torque comes on, so torque on first writes Goal Position :=
Present Position (within the position limits, which a servo would refuse, keeping a stale goal) and confirms it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from armctl.dynamixel.control_table import Item, Registers
from armctl.dynamixel.link import Link
from armctl.dynamixel.servo_map import ServoMap
from armctl.errors import BackendError

__all__ = ["switch_torque"]


def switch_torque(
    link: Link,
    regs: Registers,
    servo_map: ServoMap,
    on: bool,
    present: Callable[[], NDArray[np.int64]] | None,
    on_status: Callable[[int, int], None],
) -> dict[int, int] | None:
    """Torque on or off on every servo at once (one Sync Write, checked by one Sync Read); returns the goals
    written, ``{id: tick}``, for torque on. Torque on needs ``present()`` (Present Position of every servo, map
    order): nothing jumps, and the few ms from reading to torque on is all the motion a moving (falling) joint can
    make. ``on_status(id, error)`` handles a status error byte (it raises)."""
    ids = servo_map.ids
    goals = None
    if on:
        if present is None:
            raise ValueError("torque on needs present(): the goals are written from Present Position")
        ticks = servo_map.clip_ticks(present()).tolist()
        _sync_write_item(link, regs, Item.GOAL_POSITION, ids, ticks)
        taken = _sync_read_item(link, regs, servo_map, Item.GOAL_POSITION, on_status)
        refused = [i for i, g in zip(ids, ticks) if taken[i] != g]
        if refused:
            c = servo_map.channel(refused[0])
            raise BackendError(
                f"{', '.join(servo_map.channel(i).label for i in refused)} did not take Goal Position "
                ":= Present Position; torque stays off",
                servo_id=c.servo_id,
                joint=c.name,
            )
        goals = dict(zip(ids, ticks))
    _sync_write_item(link, regs, Item.TORQUE_ENABLE, ids, [1 if on else 0] * len(ids))
    state = _sync_read_item(link, regs, servo_map, Item.TORQUE_ENABLE, on_status)
    wrong = [i for i in ids if bool(state[i]) != bool(on)]
    if wrong:
        c = servo_map.channel(wrong[0])
        raise BackendError(
            f"{', '.join(servo_map.channel(i).label for i in wrong)} did not turn torque {'on' if on else 'off'}",
            servo_id=c.servo_id,
            joint=c.name,
        )
    return goals


def _sync_write_item(link: Link, regs: Registers, item: Item, ids: tuple[int, ...], values: list[int]) -> None:
    writer = link.sync_writer(regs.address(item), regs.size(item))
    for servo_id, value in zip(ids, values):
        writer.addParam(servo_id, list(regs.encode(item, value)))
    link.sync_write(writer)


def _sync_read_item(
    link: Link, regs: Registers, servo_map: ServoMap, item: Item, on_status: Callable[[int, int], None]
) -> dict[int, int]:
    start = regs.address(item)
    reader = link.sync_reader(start, regs.size(item), servo_map.ids)
    out = {}
    for servo_id, (data, error) in link.sync_read(reader, what=item.value).items():
        if error:
            on_status(servo_id, error)
        out[servo_id] = regs.decode(data, start, item)
    return out
