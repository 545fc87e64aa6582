"""The Bus Watchdog (ROBOTIS e-Manual, X-series, "Bus Watchdog (98)"): its period in register units, and after a
silence it may have fired in, which servos it stopped and whether they stopped at rest.

A servo whose watchdog fired has set goal := present and refuses goal writes until Bus Watchdog is written 0.
Whether that stop is a fault is judged from the commanded velocity of the last command sent (the gate knows it),
not from the distance to the last goal (a servo tracking a slow stream is always close to it): stopped while
commanded to hold still, arming it again cannot make it jump; stopped while commanded to move is a fault.
"""

from __future__ import annotations

from armctl.dynamixel import control_table_data as ctd
from armctl.dynamixel.control_table import Item, Registers
from armctl.dynamixel.link import Link
from armctl.dynamixel.servo_map import ServoMap
from armctl.errors import WatchdogStop

__all__ = ["watchdog_units", "fired_watchdogs", "check_watchdog_stop"]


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


def check_watchdog_stop(servo_map: ServoMap, fired: list[int], moving: bool, silence: float, period: float) -> None:
    """Raise :class:`~armctl.errors.WatchdogStop` if servos in ``fired`` were stopped by their Bus Watchdog while the last command
    sent ``moving`` the arm (its commanded velocity not zero), after ``silence`` s without an instruction (the
    watchdog's ``period`` s). A stop while the arm was held still is not a fault (the caller re-arms)."""
    if not fired or not moving:
        return
    c = servo_map.channel(fired[0])
    raise WatchdogStop(
        f"{', '.join(servo_map.channel(i).label for i in fired)} stopped by the Bus Watchdog while moving: armctl "
        f"sent nothing for {silence * 1000:.0f} ms (limit {period * 1000:.0f} ms); it holds where it stopped; "
        "connect again to resume",
        servo_id=c.servo_id,
        joint=c.name,
        silence=silence,
        period=period,
    )
