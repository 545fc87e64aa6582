"""``armctl scan``, ``reboot``, ``calibrate``, ``sim-bus``: the Dynamixel bus itself.

* ``scan --port P [--baud B]``: every servo answering a broadcast Ping (id, model, firmware) at one or at every
  standard baud rate (about 1 s per rate, 4 s at 9600 bps).
* ``reboot CONFIG [--id N]`` or ``reboot --port P --id N``: reboot servos, which clears a latched hardware error
  (and turns their torque off: a servo holding the arm is refused without ``--force``).
* ``calibrate CONFIG``: torque off, the user poses the arm at its zero pose, each servo's position is recorded as its
  zero tick in the calibration file next to the config (:mod:`armctl.dynamixel.calibration`).
* ``sim-bus CONFIG [--physics twin|profile] [--start home|limp] [--hand FILE [--loop]]``: a virtual bus with the
  arm's servos, holding the home pose with torque on (``home``, as a real arm after its first torque-on) or limp;
  ``--hand``: limp, moved by a hand along a trajectory file (:mod:`armctl.dynamixel.virtual_bus.hand`); it
  answers only at its baud rate. Prints its port (the first line of stdout, to use with ``--port``) and serves until Ctrl-C (or
  SIGTERM), then exits 0.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from enum import Enum
from typing import TYPE_CHECKING

from armctl.cli.common import add_config_argument, add_json_flag, arm_from, print_json
from armctl.cli.numbers import BAUD, SERVO_ID
from armctl.errors import UsageError
from armctl.text import table

if TYPE_CHECKING:
    from armctl.dynamixel.link import Link
    from armctl.dynamixel.virtual_bus.hand import Hand
    from armctl.model.arm import Arm
    from armctl.twin.bus_physics import TwinPhysics


class SimPhysics(Enum):
    """What moves the servos of ``armctl sim-bus``."""

    TWIN = "twin"  # the MuJoCo twin: gravity, inertia, torque-off servos fall
    PROFILE = "profile"  # each servo follows its velocity profile, no load


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("scan", help="list the servos on a bus (id, model, firmware)")
    p.add_argument("--port", metavar="PORT", help="serial port, e.g. /dev/ttyUSB0")
    p.add_argument("--baud", type=BAUD, metavar="BPS", help=f"one baud rate, {BAUD.describe()} (default: every one)")
    p.add_argument("--remote", metavar="ENDPOINT", help="list the arms `armctl serve` serves there instead (Zenoh)")
    add_json_flag(p)
    p.set_defaults(run=run_scan)

    p = commands.add_parser("reboot", help="reboot servos (clears a latched hardware error; torque goes off)")
    p.add_argument("config", nargs="?", metavar="CONFIG", help="arm description: its servos, port and baud rate")
    p.add_argument("--port", metavar="PORT", help="serial port (default: the config's)")
    p.add_argument(
        "--baud", type=BAUD, metavar="BPS", help=f"baud rate, {BAUD.describe()} (default: the config's, else 1000000)"
    )
    p.add_argument(
        "--id",
        type=SERVO_ID,
        action="append",
        dest="ids",
        metavar="N",
        help=f"servo id, {SERVO_ID.describe()} (repeatable; default: every servo of CONFIG)",
    )
    p.add_argument("--force", action="store_true", help="reboot servos even if their torque is on (drops the arm)")
    p.set_defaults(run=run_reboot)

    p = commands.add_parser("calibrate", help="record each servo's zero tick with the arm posed at its zero pose")
    add_config_argument(p)
    p.add_argument("--port", metavar="PORT", help="serial port (default: the config's)")
    p.add_argument("--baud", type=BAUD, metavar="BPS", help=f"baud rate, {BAUD.describe()} (default: the config's)")
    p.add_argument(
        "--name", metavar="NAME", help="tell apart arms sharing this config: <config>.<NAME>.calibration.json"
    )
    p.add_argument("--gripper", action="store_true", help="also record the gripper servo (posed at its 0 deg angle)")
    p.add_argument("--yes", action="store_true", help="do not wait for Enter (the arm is already posed)")
    p.add_argument(
        "--force",
        action="store_true",
        help="record even a zero more than 20 deg from a servo's nominal zero tick (default: refuse)",
    )
    p.set_defaults(run=run_calibrate)

    p = commands.add_parser("sim-bus", help="serve a virtual Dynamixel bus with the arm's servos until Ctrl-C")
    add_config_argument(p)
    p.add_argument(
        "--physics",
        choices=[m.value for m in SimPhysics],
        default=SimPhysics.TWIN.value,
        help="twin (default): the MuJoCo twin moves the servos; profile: velocity profiles, no load",
    )
    p.add_argument(
        "--start",
        choices=("home", "limp"),
        help="home (default without --hand): the servos hold the home pose, torque on, as after a first "
        "torque-on; limp (with --hand, the only choice): torque off, the arm falls where gravity takes it",
    )
    p.add_argument(
        "--hand",
        metavar="FILE",
        help="a trajectory file: a hand moves the limp arm along it (positions imposed on every joint's servos, "
        "the gripper too if the file has its column), starting at the first instruction the bus receives",
    )
    p.add_argument("--loop", action="store_true", help="with --hand: play the file forwards, then backwards, for ever")
    p.add_argument(
        "--baud",
        type=BAUD,
        metavar="BPS",
        help=f"the bus's baud rate, the only one it answers at, {BAUD.describe()} (default: the config's)",
    )
    p.add_argument("--byte-timing", action="store_true", help="delay replies by their wire time at the baud rate")
    p.set_defaults(run=run_sim_bus)


# ---------------------------------------------------------------------------------------------- scan


def run_scan(args: argparse.Namespace) -> int:
    from armctl.dynamixel.link import STANDARD_BAUD_RATES, Link
    from armctl.errors import BackendError
    from armctl.model.servos import model_by_number

    if args.remote:
        return _scan_remote(args)
    if not args.port:
        raise UsageError("scan needs --port PORT (a serial port) or --remote ENDPOINT (served arms)")
    rates = [args.baud] if args.baud else list(STANDARD_BAUD_RATES)
    rows, skipped = [], []
    with Link(args.port, rates[0], retries=0) as link:
        for rate in rates:
            try:
                link.set_baudrate(rate)
            except BackendError:
                skipped.append(rate)
                continue
            for servo_id, (number, firmware) in sorted(link.broadcast_ping().items()):
                model = model_by_number(number)
                rows.append(
                    {
                        "baud": rate,
                        "id": servo_id,
                        "model": model.name if model else None,
                        "model_number": number,
                        "firmware": firmware,
                    }
                )
    if args.json:
        print_json({"port": args.port, "servos": rows, "skipped_baud_rates": skipped})
    elif rows:
        print(
            table(
                ["baud", "id", "model", "model number", "firmware"],
                [[r["baud"], r["id"], r["model"] or "unknown", r["model_number"], r["firmware"]] for r in rows],
                align="rrlrr",
            )
        )
    for rate in skipped:
        print(f"armctl scan: {args.port} cannot run at {rate} bps (skipped)", file=sys.stderr)
    if not rows:
        print(f"armctl scan: no servo answered on {args.port} at {', '.join(map(str, rates))} bps", file=sys.stderr)
        return 1
    return 0


# -------------------------------------------------------------------------------------------- reboot


def run_reboot(args: argparse.Namespace) -> int:
    from armctl.dynamixel.control_table import Item, Registers
    from armctl.dynamixel.link import Link, describe_status
    from armctl.dynamixel.servo_map import ServoMap
    from armctl.errors import BackendError
    from armctl.model.servos import model_by_number

    names: dict[int, str] = {}
    if args.config:
        arm = arm_from(args)
        smap = ServoMap.from_arm(arm)
        port, baud = args.port or arm.bus.port, args.baud or arm.bus.baudrate
        ids = args.ids or list(smap.ids)
        names = {c.servo_id: c.label for c in smap.channels}
        unknown = [i for i in ids if i not in smap]
        if unknown:
            raise UsageError(
                f"{arm.name} has no servo {', '.join(map(str, unknown))} (its ids: {', '.join(map(str, smap.ids))})"
            )
    else:
        if not args.port or not args.ids:
            raise UsageError("give CONFIG, or --port and --id")
        port, baud, ids = args.port, args.baud or 1_000_000, args.ids
    if not port:
        raise UsageError("no port: give --port or set [bus] port in the config")
    silent: list[str] = []  # servos that did not answer
    refused: dict[str, list[str]] = {}  # why -> the servos refused for it
    with Link(port, baud) as link:
        for servo_id in ids:
            label = names.get(servo_id, f"servo {servo_id}")
            reply = link.ping(servo_id)
            if reply is None:
                silent.append(label)
                continue
            model = model_by_number(reply.model_number)
            torque, hardware = None, None
            if model is not None:
                regs = Registers([model])
                start = regs.address(Item.TORQUE_ENABLE)
                span = regs.address(Item.HARDWARE_ERROR_STATUS) + 1 - start
                data, _ = link.read(servo_id, start, span, what="Torque Enable ~ Hardware Error Status")
                torque = regs.decode(data, start, Item.TORQUE_ENABLE)
                hardware = regs.decode(data, start, Item.HARDWARE_ERROR_STATUS)
            if (torque is None or torque) and not args.force:
                why = "torque on (it may be holding the arm)" if torque else "an unknown model, torque state unknown"
                refused.setdefault(why, []).append(label if torque else f"{label} (model {reply.model_number})")
                continue
            link.reboot(servo_id)
            if not _answers_again(link, servo_id):
                raise BackendError(f"{label} did not come back after the reboot", servo_id=servo_id)
            cleared = f"cleared {describe_status(0x80, hardware)}" if hardware else "no hardware error was latched"
            print(f"{label}: rebooted ({cleared}; torque off)")
    problems = [f"{', '.join(labels)}: {why}" for why, labels in refused.items()]
    if silent:
        problems.append(
            f"{', '.join(silent)} {'does' if len(silent) == 1 else 'do'} not answer on {port} at {baud} bps"
        )
    if problems:  # one line for every servo not rebooted
        advice = "; a reboot turns torque off: support the arm and use --force" if refused else ""
        print(f"armctl reboot: not rebooted: {'; '.join(problems)}{advice}", file=sys.stderr)
        return 1
    return 0


def _answers_again(link: Link, servo_id: int, timeout: float = 3.0) -> bool:
    """Whether ``servo_id`` answers a ping within ``timeout`` s (after a reboot)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if link.ping(servo_id) is not None:
            return True
        time.sleep(0.05)
    return False


# ----------------------------------------------------------------------------------------- calibrate


def run_calibrate(args: argparse.Namespace) -> int:
    from armctl.dynamixel.calibration import (
        MAX_ZERO_OFFSET,
        Calibration,
        calibration_path,
        offset_problems,
        zero_offsets,
    )
    from armctl.dynamixel.control_table import Item, Registers
    from armctl.dynamixel.link import Link
    from armctl.dynamixel.preflight import identify
    from armctl.dynamixel.servo_map import Role, ServoMap
    from armctl.errors import BackendError

    arm = arm_from(args)
    smap = ServoMap.from_arm(arm)
    regs = Registers.of(smap)
    port, baud = args.port or arm.bus.port, args.baud or arm.bus.baudrate
    if not port:
        raise UsageError("no port: give --port or set [bus] port in the config")
    channels = [c for c in smap.channels if c.role is not Role.GRIPPER or args.gripper]
    with Link(port, baud) as link:
        pings = identify(link, smap)
        _prompt(args, "Support the arm: torque goes off on every servo being calibrated. Press Enter...")
        torque = regs.address(Item.TORQUE_ENABLE)
        for c in channels:
            error = link.write(c.servo_id, torque, regs.encode(Item.TORQUE_ENABLE, 0), what="Torque Enable")
            if error & 0x7F:
                raise BackendError(f"{c.label} refused torque off", servo_id=c.servo_id)
        zero_pose = "every joint at 0 deg (the config's DH zero)" + (", the gripper at 0 deg" if args.gripper else "")
        _prompt(args, f"Pose the arm at its zero pose: {zero_pose}. Press Enter to record...")
        start = regs.address(Item.PRESENT_POSITION)
        reader = link.sync_reader(start, regs.size(Item.PRESENT_POSITION), tuple(c.servo_id for c in channels))
        replies = link.sync_read(reader, what="Present Position")
    ticks = {i: regs.decode(data, start, Item.PRESENT_POSITION) for i, (data, _) in replies.items()}
    identities = {i: (r.model_number, r.firmware) for i, r in pings.items()}
    offsets = zero_offsets(smap, ticks)
    rows = [
        [c.servo_id, c.name, c.role.value, c.zero_tick, ticks[c.servo_id], math.degrees(offsets[c.servo_id])]
        for c in channels
    ]
    print(table(["id", "joint", "role", "config zero tick", "calibrated", "offset [deg]"], rows, align="rllrrr"))
    # a zero far from the nominal one is an arm not at its zero pose (slumped, mis-posed): refuse it
    problems = offset_problems(smap, ticks, MAX_ZERO_OFFSET)
    problems += ServoMap.from_arm(arm, ticks).range_problems()
    if problems and not args.force:
        raise UsageError(
            "not recording a calibration: " + "; ".join(problems) + ". Is the arm at its zero pose (every joint at "
            "0 deg)? Pose it and calibrate again, or record it anyway with --force"
        )
    for problem in problems:
        print(f"armctl calibrate: warning: {problem}", file=sys.stderr)
    calibration = Calibration.record(arm, smap, ticks, identities, port)
    path = calibration.save(calibration_path(arm.path or args.config, args.name))
    print(f"wrote {path} (torque is off)")
    return 0


def _prompt(args: argparse.Namespace, text: str) -> None:
    if args.yes:
        return
    if not sys.stdin.isatty():
        raise UsageError("stdin is not a terminal: pose the arm first and pass --yes")
    input(text)


# ------------------------------------------------------------------------------------------- sim-bus


def _settle(physics: TwinPhysics, timeout: float = 3.0) -> None:
    """Let the twin come to rest after power-up (the gripper's fingers settle onto their goal): at most
    ``timeout`` s, until no joint moves faster than 0.1 deg/s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        time.sleep(0.05)
        if physics.at_rest(math.radians(0.1)):
            return


def _hand(args: argparse.Namespace, arm: Arm) -> Hand:
    """The hand of ``--hand FILE`` (read and validated against ``arm``: a bad file raises TrajectoryError)."""
    from armctl.dynamixel.servo_map import ServoMap
    from armctl.dynamixel.virtual_bus.hand import Hand
    from armctl.motion.trajectory_file import read_trajectory

    return Hand(read_trajectory(args.hand, arm), ServoMap.from_arm(arm), loop=args.loop)


def run_sim_bus(args: argparse.Namespace) -> int:
    from armctl.dynamixel.virtual_bus import VirtualBus

    if args.loop and not args.hand:
        raise UsageError("--loop plays a --hand FILE: give one")
    if args.hand and args.start == "home":
        raise UsageError("--hand moves a limp arm (torque off): it cannot start at home holding it (drop --start)")
    start = args.start or ("limp" if args.hand else "home")
    arm = arm_from(args)
    if all(joint.servo is None for joint in arm.joints):
        raise UsageError(f"{arm.name} has no servos to emulate")
    hand = _hand(args, arm) if args.hand else None
    physics = None
    if SimPhysics(args.physics) is SimPhysics.TWIN:
        from armctl.twin.bus_physics import TwinPhysics

        if hand is None:
            physics = TwinPhysics(arm)
        else:  # the twin powers up where the hand is
            first = hand.trajectory
            grip = None if first.gripper is None else float(first.gripper[0])
            physics = TwinPhysics(arm, q0=first.q[0], gripper=grip)
    bus = VirtualBus.from_arm(
        arm,
        physics=physics,
        hand=hand,
        powered=start == "home",
        emulate_byte_timing=args.byte_timing,
        baudrate=args.baud or arm.bus.baudrate,
    )

    def stop(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    # SIGINT too: a shell without job control starts background commands with SIGINT ignored
    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    reported = False
    try:
        bus.start()
        if physics is not None and start == "home":
            _settle(physics)  # the port is given once the powered arm is at rest, as a real one long switched on
        print(bus.port, flush=True)
        state = "holding the home pose, torque on" if start == "home" else "limp, torque off"
        if hand is not None:
            state += (
                f", moved by hand along {args.hand} ({len(hand.trajectory)} samples, {hand.duration:.3f} s"
                f"{', forwards and backwards for ever' if hand.loop else ''}) from the first instruction"
            )
        print(
            f"armctl sim-bus: {arm.name}: servos {', '.join(map(str, bus.ids))} ({args.physics}, {state}) answering "
            f"at {bus.baudrate} bps only; use --port {bus.port}; Ctrl-C to stop",
            file=sys.stderr,
            flush=True,
        )
        while True:
            time.sleep(0.2)
            problem = bus.thread_error or (physics.error if physics is not None else None)
            if problem and not reported:
                print(f"armctl sim-bus: warning: {problem}", file=sys.stderr, flush=True)
                reported = True
    except KeyboardInterrupt:
        pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        bus.stop()
        if physics is not None:
            physics.close()
    print("armctl sim-bus: stopped", file=sys.stderr)
    return 0


def _scan_remote(args: argparse.Namespace) -> int:
    """The arms served at ``--remote`` (their liveliness tokens): a table or JSON; exit 1 when there is none."""
    from armctl.remote.discovery import list_served_arms

    arms = list_served_arms(args.remote)
    if args.json:
        print_json(
            {
                "endpoint": args.remote,
                "arms": [
                    {
                        "name": a.name,
                        "arm": a.arm,
                        "joints": list(a.joints),
                        "gripper": a.gripper,
                        "backend": a.backend,
                        "rate_hz": a.rate_hz,
                        "commanded_by": a.commanded_by,
                        "joint_states_key": a.joint_states_key,
                    }
                    for a in arms
                ],
            }
        )
    elif arms:
        rows = [
            [a.name, a.arm, len(a.joints), a.gripper or "-", a.backend, a.rate_hz, a.commanded_by or "-"] for a in arms
        ]
        print(table(["name", "arm", "joints", "gripper", "backend", "rate [Hz]", "commanded by"], rows))
    if not arms:
        print(f"armctl scan: no served arm answered at {args.remote}", file=sys.stderr)
        return 1
    return 0
