"""``armctl teleop``: keyboard jogging in the terminal, with a live readout of the pose and joints.

The terminal is put in cbreak mode (keys arrive one by one, unechoed; Ctrl-C still interrupts, Ctrl-Z is
disabled) and the readout is drawn in place on the alternate screen with ANSI escapes; both are undone on every
way out (q, Ctrl-C, SIGTERM, SIGHUP, an error). Keys are read with ``select`` between control ticks, so the controller
keeps ticking (holding, or streaming a step or a held key's motion) at ``--rate`` on the wall clock whatever the
keyboard does; a key's arrival time is what the continuous mode's release timeouts measure. The logic
(what a key does) is :class:`armctl.motion.teleop.Teleop`; this module is only the terminal.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import select
import shutil
import sys
import termios
import textwrap
import time
import tty
from collections.abc import Iterator
from typing import TextIO

from armctl.cli.common import add_config_argument, arm_from, print_json
from armctl.cli.session import add_motion_options, describe_pose, motion_session, pose_json
from armctl.errors import UsageError
from armctl.motion.teleop import HELP, Mode, Status, Teleop, help_lines

__all__ = ["register", "run_teleop", "readout", "decode_keys"]

REDRAW_HZ = 20.0  # readout refreshes per second (and after every key)

_SEQUENCES = {
    b"\x1b[A": "up",
    b"\x1b[B": "down",
    b"\x1b[C": "right",
    b"\x1b[D": "left",
    b"\x1bOA": "up",
    b"\x1bOB": "down",
    b"\x1bOC": "right",
    b"\x1bOD": "left",
    b"\x1b[5~": "pageup",
    b"\x1b[6~": "pagedown",
}
_CONTROL = {0x20: "space", 0x03: "ctrl-c", 0x0D: "enter", 0x0A: "enter", 0x7F: "backspace", 0x09: "tab"}


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("teleop", help="jog the tool from the keyboard, with a live readout")
    add_config_argument(p)
    add_motion_options(p)
    p.add_argument(
        "--step",
        action="store_true",
        help="start in step mode (a key moves the tool one step; m toggles) instead of continuous (a held key "
        "moves it at the set speed, letting go stops it)",
    )
    p.set_defaults(run=run_teleop)


def run_teleop(args: argparse.Namespace) -> int:
    arm = arm_from(args)
    speed = args.speed
    if not sys.stdin.isatty():
        raise UsageError("stdin is not a terminal (teleop reads keys from the keyboard)")
    where = "the twin" if args.backend == "sim" else f"servos on {args.port or arm.bus.port}"
    title = f"armctl teleop: {arm.name} on {where}" + (f", recording to {args.record}" if args.record else "")
    with motion_session(args, arm, record_to=args.record, controller_speed=speed) as controller:
        teleop = Teleop(controller, mode=Mode.STEP if args.step else Mode.CONTINUOUS)
        controller.on_notice = teleop.notice  # on the readout's message line: a stderr line would tear the screen
        # IK's first call may load or compile its kernel: do it now, so that the first key answers at once
        arm.ik(controller.pose(), q0=controller.q, max_searches=1)
        with _raw_terminal(sys.stdin, sys.stdout) as screen:
            try:
                _loop(teleop, screen, title)
            except KeyboardInterrupt:
                teleop.stop()  # brake within the limits before the backend closes
                raise
        q = controller.q
    if args.json:
        print_json(pose_json(arm, q))
    else:
        print(describe_pose(arm, q))
    return 0


# ------------------------------------------------------------------------------------------- the loop


def _loop(teleop: Teleop, screen: _Screen, title: str) -> None:
    """Tick at the controller's rate on the wall clock; between ticks wait for keys; redraw after a key and at
    ``REDRAW_HZ``."""
    dt = teleop.controller.dt
    next_tick = time.monotonic()
    next_draw = 0.0
    while not teleop.done:
        keys = screen.read_keys(timeout=max(0.0, next_tick - time.monotonic()))
        for key in keys:
            teleop.press(key)
            if teleop.done:
                return
        now = time.monotonic()
        if now >= next_tick:
            # never two ticks closer than dt on the wall clock (the gate's limits assume dt between commands),
            # and no double pacing with a backend whose wait() already sleeps
            next_tick = now + dt
            teleop.update()
        if keys or now >= next_draw:
            screen.draw(readout(teleop.status(), title, screen.width(), keys=help_lines(teleop.arm)))
            next_draw = now + 1.0 / REDRAW_HZ


def readout(status: Status, title: str, width: int = 80, keys: tuple[str, ...] = HELP) -> list[str]:
    """The screen's lines: pose in mm and deg, joints in deg (mm for a prismatic joint), gripper, frame, step,
    activity, message, ``keys`` (the help lines: the arm's own, :func:`armctl.motion.teleop.help_lines`)."""
    x, y, z = (_tidy(v) for v in status.xyz_mm)
    roll, pitch, yaw = (_tidy(v) for v in status.rpy_deg)
    units = {unit for _, _, unit in status.joints}
    if len(units) == 1:  # one unit for all (deg; mm on a rail): in the heading
        heading = f"joints [{units.pop()}]"
        joints = "  ".join(f"{name} {_tidy(value):+.1f}" for name, value, _ in status.joints)
    else:  # revolute and prismatic joints: each with its own
        heading = "joints"
        joints = "  ".join(f"{name} {_tidy(value):+.1f} {unit}" for name, value, unit in status.joints)
    gripper = "none" if status.gripper_deg is None else f"{status.gripper_deg:.1f} deg"
    state = f"moving: {status.moving}" if status.moving else "idle"
    if status.mode is Mode.STEP:
        size = f"step {status.step_mm:g} mm / {status.step_deg:g} deg"
    else:
        size = f"continuous {status.speed_mm_s:g} mm/s / {status.speed_deg_s:g} deg/s"
    return [
        title,
        "",
        f"tool [mm]    x {x:+8.1f}   y {y:+8.1f}   z {z:+8.1f}",
        f"tool [deg]   roll {roll:+7.1f}   pitch {pitch:+7.1f}   yaw {yaw:+7.1f}",
        *textwrap.wrap(f"{heading} {joints}", width, subsequent_indent=" " * (len(heading) + 1)),
        f"gripper {gripper}   frame {status.frame.value}   {size}",
        state,
        *textwrap.wrap(f"> {status.message}", width, subsequent_indent="  ", max_lines=3),
        "",
        *keys,
    ]


def _tidy(value: float) -> float:
    """Rounded to the 0.1 shown, without a sign on zero ("+0.0", never "-0.0")."""
    return round(value, 1) + 0.0


# ------------------------------------------------------------------------------------------- terminal


def decode_keys(data: bytes) -> list[str]:
    """Key names ('w', 'up', 'space', 'ctrl-c', ...) of the bytes a terminal sent; letters are lower-cased."""
    keys: list[str] = []
    i = 0
    while i < len(data):
        if data[i] == 0x1B:
            seq = next((seq for seq in _SEQUENCES if data.startswith(seq, i)), None)
            if seq is not None:
                keys.append(_SEQUENCES[seq])
                i += len(seq)
            elif data[i + 1 : i + 2] in (b"[", b"O"):  # another escape sequence: skip it whole
                j = i + 2
                while j < len(data) and not 0x40 <= data[j] <= 0x7E:
                    j += 1
                keys.append("unknown")
                i = j + 1
            else:
                keys.append("esc")
                i += 1
            continue
        byte = data[i]
        i += 1
        keys.append(_CONTROL.get(byte) or (chr(byte).lower() if 0x21 <= byte < 0x7F else f"0x{byte:02x}"))
    return keys


class _Screen:
    """Keys from ``fd``; lines drawn in place on ``out`` (home the cursor, overwrite, clear the rest)."""

    def __init__(self, fd: int, out: TextIO) -> None:
        self.fd, self.out = fd, out
        self._drawn: list[str] | None = None

    def width(self) -> int:
        return shutil.get_terminal_size((80, 24)).columns

    def read_keys(self, timeout: float) -> list[str]:
        ready, _, _ = select.select([self.fd], [], [], timeout)
        if not ready:
            return []
        data = os.read(self.fd, 1024)
        if not data:  # the terminal went away
            raise KeyboardInterrupt
        return decode_keys(data)

    def draw(self, lines: list[str]) -> None:
        if lines == self._drawn:
            return
        self._drawn = lines
        width = self.width()
        self.out.write("\x1b[H" + "".join(line[:width] + "\x1b[K\n" for line in lines) + "\x1b[J")
        self.out.flush()


@contextlib.contextmanager
def _raw_terminal(stdin: TextIO, stdout: TextIO) -> Iterator[_Screen]:
    """cbreak mode, no Ctrl-Z, the alternate screen, a hidden cursor; all restored on exit (SIGTERM and SIGHUP
    arrive as Ctrl-C does: :mod:`armctl.cli.stop_signals`)."""
    fd = stdin.fileno()
    saved = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd, termios.TCSANOW)
        mode = termios.tcgetattr(fd)
        mode[6][termios.VSUSP] = 0  # _POSIX_VDISABLE: Ctrl-Z would leave the terminal raw in the background
        termios.tcsetattr(fd, termios.TCSANOW, mode)
        stdout.write("\x1b[?1049h\x1b[?25l\x1b[H\x1b[2J")
        stdout.flush()
        yield _Screen(fd, stdout)
    finally:
        with contextlib.suppress(OSError):
            stdout.write("\x1b[?25h\x1b[?1049l")
            stdout.flush()
        with contextlib.suppress(termios.error):
            termios.tcsetattr(fd, termios.TCSADRAIN, saved)
