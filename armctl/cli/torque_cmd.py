"""``armctl torque CONFIG on|off``: switch the torque of every servo of the arm (joints and gripper).

Torque on never jumps: the servos' Goal Position is first set to their Present Position (within the position
limits) and confirmed, then torque comes on (:func:`armctl.dynamixel.torque.switch_torque`, through the Dynamixel
backend's pre-flight checks). Torque off makes the arm limp: it falls where gravity takes it, so support it.

The sim backend runs a fresh twin inside each command, so there is no torque state that outlives the command:
``torque`` refuses it and points at ``armctl sim-bus``, whose emulated servos keep their torque between commands.
"""

from __future__ import annotations

import argparse

from armctl.cli.common import add_config_argument, add_json_flag, arm_from, print_json
from armctl.cli.numbers import BAUD
from armctl.errors import UsageError

__all__ = ["register", "run_torque"]

SIM_REFUSAL = (
    "the sim backend is a fresh twin inside each command, so its torque cannot stay switched after the command; "
    "run `armctl sim-bus CONFIG` and use --backend dynamixel --port PORT"
)


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("torque", help="switch the servos' torque on (holding where they are) or off (limp)")
    add_config_argument(p)
    p.add_argument("state", choices=("on", "off"), help="on: hold the present position (no jump); off: limp")
    p.add_argument(
        "--backend",
        choices=("sim", "dynamixel"),
        default="dynamixel",
        help="dynamixel (default): the servos on --port; sim: refused (see armctl sim-bus)",
    )
    p.add_argument("--port", metavar="PORT", help="serial port of the servos (default: the config's [bus] port)")
    p.add_argument("--baud", type=BAUD, metavar="BPS", help=f"baud rate, {BAUD.describe()} (default: the config's)")
    add_json_flag(p)
    p.set_defaults(run=run_torque)


def run_torque(args: argparse.Namespace) -> int:
    from armctl.dynamixel.backend import CloseAction, DynamixelBackend

    arm = arm_from(args)
    if args.backend == "sim":
        raise UsageError(SIM_REFUSAL)
    port = args.port or arm.bus.port
    if not port:
        raise UsageError("no port: give --port or set [bus] port in the config")
    on = args.state == "on"
    backend = DynamixelBackend(
        arm,
        port=port,
        baudrate=args.baud or arm.bus.baudrate,
        torque=on,
        on_close=CloseAction.HOLD if on else CloseAction.TORQUE_OFF,
        watchdog=None,  # the servos are left on their own after the command: no Bus Watchdog to stop them
    )
    try:
        backend.connect()  # identifies the servos, checks their settings; torque on writes goal := present first
        ids = list(backend.servo_map.ids)
    finally:
        backend.close()
    if args.json:
        print_json({"port": port, "torque": on, "servo_ids": ids})
    elif on:
        print(f"{arm.name}: torque on, servos {', '.join(map(str, ids))} holding where they were")
    else:
        print(f"{arm.name}: torque off, servos {', '.join(map(str, ids))} limp (the arm falls unless supported)")
    return 0
