"""The Bus Watchdog (ROBOTIS e-Manual, X-series, "Bus Watchdog (98)"): its period in register units, and after a
silence it may have fired in, which servos it stopped and whether they stopped at rest.

A servo whose watchdog fired has set goal := present and refuses goal writes until Bus Watchdog is written 0. One
that stopped within :data:`WATCHDOG_REARM_TOLERANCE` of its last goal was at rest: arming it again cannot make
it jump. One that stopped short of its goal was moving: that is a fault.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from armctl.dynamixel import control_table_data as ctd
from armctl.dynamixel.control_table import Item, Registers
from armctl.dynamixel.link import Link
from armctl.dynamixel.servo_map import ServoMap
from armctl.errors import BackendError

__all__ = ["WATCHDOG_REARM_TOLERANCE", "watchdog_units", "fired_watchdogs", "check_stopped_at_rest"]

WATCHDOG_REARM_TOLERANCE = math.radians(2.0)  # a servo its watchdog stopped this close to its goal was at rest


def watchdog_units(period: float | None) -> int:
    """Bus Watchdog register value (20 ms units) of ``period`` s; 0 (off) for None or a period ≤ 0.
    ``ValueError`` outside 0.02 ~ 2.54 s."""
    if period is None or period <= 0:
        return 0
    units = round(period * 1000.0 / ctd.BUS_WATCHDOG_UNIT_MS)
    if not 1 <= units <= 127:
        raise ValueError(f"watchdog must be 0.02 ~ 2.54 s, got {period} s")
    return units


def fired_watchdogs(link: Link, regs: Registers, servo_map: ServoMap) -> list[int]:
    """The ids of the servos whose Bus Watchdog has fired (one Sync Read)."""
    start = regs.address(Item.BUS_WATCHDOG)
    reader = link.sync_reader(start, 1, servo_map.ids)
    return [
        i
        for i, (data, _) in link.sync_read(reader, what="Bus Watchdog").items()
        if regs.decode(data, start, Item.BUS_WATCHDOG) == ctd.BUS_WATCHDOG_ERROR
    ]


def check_stopped_at_rest(
    servo_map: ServoMap,
    fired: list[int],
    present: Mapping[int, int],
    last_goal: Mapping[int, int],
    silence: float,
    period: float,
) -> None:
    """Raise :class:`BackendError` if a servo in ``fired`` stopped more than :data:`WATCHDOG_REARM_TOLERANCE` from
    its last goal (``present`` and ``last_goal`` in ticks by id), after ``silence`` s without an instruction (the
    watchdog's ``period`` s)."""
    moving = [
        i
        for i in fired
        if i in last_goal
        and abs(servo_map.channel(i).to_rad(present[i]) - servo_map.channel(i).to_rad(last_goal[i]))
        > WATCHDOG_REARM_TOLERANCE
    ]
    if moving:
        c = servo_map.channel(moving[0])
        raise BackendError(
            f"{', '.join(servo_map.channel(i).label for i in moving)} stopped short of its "
            f"goal by the Bus Watchdog: armctl sent nothing for {silence * 1000:.0f} ms (limit "
            f"{period * 1000:.0f} ms) while the arm was moving; it holds where it stopped; "
            "connect again to resume",
            servo_id=c.servo_id,
            joint=c.name,
        )
