"""The plumbing every motion command shares: the motion flags, the backend + controller session, progress, poses.

``jog``, ``record``, ``replay``, ``gripper`` (:mod:`armctl.cli.motion_cmds`) and ``teleop``
(:mod:`armctl.cli.teleop_cmd`) take the same ``--backend/--port/--baud/--realtime/--rate/--margin/--speed
[--record] --json`` flags (:func:`add_motion_options`), check them the same way before anything connects, and
run inside one :func:`motion_session`: the backend connected, a :class:`~armctl.motion.controller.Controller`
on it, a recorder if asked, and all of it closed on every way out. Human output is in mm and degrees.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from collections.abc import Iterator
from types import TracebackType
from typing import TYPE_CHECKING, TextIO

import numpy as np
from numpy.typing import NDArray

from armctl.cli.common import add_json_flag
from armctl.errors import UsageError
from armctl.model.arm import Arm
from armctl.transforms import rpy_from_matrix

if TYPE_CHECKING:
    from armctl.motion.backend import Backend
    from armctl.motion.controller import Controller
    from armctl.motion.trajectory_file import TrajectoryWriter

__all__ = [
    "add_motion_options",
    "check_speed",
    "motion_session",
    "ProgressBar",
    "pose_json",
    "describe_pose",
]


def add_motion_options(
    p: argparse.ArgumentParser, *, record: bool = True, speed_help: str | None = None, speed_max: float | None = 1.0
) -> None:
    """The flags of a motion command. ``record``: offer ``--record FILE``; ``speed_max``: the largest ``--speed``
    (None: unbounded, as replay's playback factor)."""
    p.add_argument(
        "--backend",
        choices=("sim", "dynamixel"),
        default="sim",
        help="sim (default): the MuJoCo twin; dynamixel: servos on --port",
    )
    p.add_argument("--port", metavar="PORT", help="serial port of the servos (default: the config's [bus] port)")
    p.add_argument("--baud", type=int, metavar="BPS", help="baud rate (default: the config's)")
    p.add_argument(
        "--realtime",
        action="store_true",
        help="sim: pace the twin to the wall clock (default: as fast as the CPU allows)",
    )
    p.add_argument("--rate", type=float, default=100.0, metavar="HZ", help="control rate, Hz (default 100)")
    p.add_argument(
        "--margin",
        type=float,
        default=0.0,
        metavar="DEG",
        help="keep every command this far inside the joint limits, deg (default 0)",
    )
    p.add_argument(
        "--speed",
        type=float,
        default=1.0,
        metavar="K",
        help=speed_help or "fraction of the speed limits to use, (0, 1] (default 1)",
    )
    p.set_defaults(speed_max=speed_max)
    if record:
        p.add_argument("--record", metavar="FILE", help="also record the measured joints to this trajectory file")
    add_json_flag(p)


def check_speed(args: argparse.Namespace) -> float:
    """``--speed`` checked against its bounds (``args.speed_max``, set by :func:`add_motion_options`)."""
    if not args.speed > 0 or (args.speed_max is not None and args.speed > args.speed_max):
        bound = f"(0, {args.speed_max:g}]" if args.speed_max is not None else "> 0"
        raise UsageError(f"--speed must be in {bound}, got {args.speed}")
    return float(args.speed)


def _margin(args: argparse.Namespace, arm: Arm) -> float:
    """``--margin`` in rad, checked by the gate's own rule before anything connects (ParameterError, exit 2)."""
    from armctl.motion.gate import check_margin

    margin = math.radians(args.margin)
    check_margin(arm, margin)
    return margin


def _backend(args: argparse.Namespace, arm: Arm) -> Backend:
    """The backend the flags name, not yet connected."""
    from armctl.motion.backend import make_backend

    if args.backend == "sim":
        if args.port:
            raise UsageError("--port is for --backend dynamixel (the sim backend runs the twin in-process)")
        return make_backend(arm, "sim", realtime=args.realtime)
    if args.realtime:
        raise UsageError("--realtime is for --backend sim (servos always run in real time)")
    port = args.port or arm.bus.port
    if not port:
        raise UsageError("--backend dynamixel needs --port (or [bus] port in the config)")
    return make_backend(arm, "dynamixel", port=port, baudrate=args.baud or arm.bus.baudrate)


@contextlib.contextmanager
def motion_session(
    args: argparse.Namespace, arm: Arm, *, record_to: str | None = None, controller_speed: float | None = None
) -> Iterator[Controller]:
    """Check the motion flags, connect the chosen backend, build a controller (recording to ``record_to`` if
    given; ``controller_speed`` (0, 1], default 1), and always close both."""
    from armctl.motion.controller import Controller
    from armctl.motion.trajectory_file import TrajectoryWriter

    if not args.rate > 0:
        raise UsageError(f"--rate must be positive, got {args.rate}")
    margin = _margin(args, arm)
    backend = _backend(args, arm)
    with contextlib.ExitStack() as stack:
        backend.connect()
        stack.callback(backend.close)
        recorder: TrajectoryWriter | None = None
        if record_to is not None:
            recorder = stack.enter_context(
                TrajectoryWriter(record_to, arm, rate_hz=args.rate, with_gripper=arm.gripper is not None)
            )
        yield Controller(
            backend,
            rate_hz=args.rate,
            speed=controller_speed if controller_speed else 1.0,
            margin=margin,
            recorder=recorder,
            on_notice=lambda text: print(f"armctl {args.command}: {text}", file=sys.stderr, flush=True),
        )


class ProgressBar:
    """A one-line progress bar on stderr, drawn only when stderr is a terminal.

    Call it with the fraction done, [0, 1]. Used as a context manager it ends its line on every way out, so that
    a message printed after it (the result, or "interrupted") starts on a line of its own.
    """

    def __init__(self, label: str, stream: TextIO | None = None) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = self.stream.isatty()
        self._last = -1

    def __call__(self, fraction: float) -> None:
        percent = int(fraction * 100)
        if self.enabled and percent != self._last:
            self._last = percent
            bar = "#" * (percent // 4)
            self.stream.write(f"\r{self.label} [{bar:<25}] {percent:3d}%")
            self.stream.flush()

    def done(self) -> None:
        """End the bar's line (once; nothing if nothing was drawn)."""
        if self.enabled and self._last >= 0:
            self.stream.write("\n")
            self.stream.flush()
        self._last = -1

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, traceback: TracebackType | None
    ) -> None:
        self.done()


def pose_json(arm: Arm, q: NDArray[np.float64]) -> dict[str, object]:
    """The tool pose at joints ``q`` (n,) rad for ``--json``: ``xyz`` (m), ``rpy_deg``, ``q_deg``."""
    T = arm.fk(q)
    return {
        "xyz": T[:3, 3].tolist(),
        "rpy_deg": np.degrees(rpy_from_matrix(T[:3, :3])).tolist(),
        "q_deg": np.degrees(q).tolist(),
    }


def describe_pose(arm: Arm, q: NDArray[np.float64]) -> str:
    """Two lines for a person: the tool position (mm) and orientation (deg), and the joints (deg)."""
    T = arm.fk(q)
    xyz = " ".join(f"{v * 1000:.1f}" for v in T[:3, 3])
    rpy = " ".join(f"{math.degrees(v):.1f}" for v in rpy_from_matrix(T[:3, :3]))
    joints = " ".join(f"{math.degrees(v):.1f}" for v in q)
    return f"tool xyz [mm]: {xyz}   rpy [deg]: {rpy}\njoints [deg]:  {joints}"
