"""The plumbing every motion command shares: the motion flags, the backend + controller session, progress, poses.

``jog``, ``record``, ``replay``, ``gripper`` (:mod:`armctl.cli.motion_cmds`) and ``teleop``
(:mod:`armctl.cli.teleop_cmd`) take the same ``--backend/--port/--baud/--realtime/--rate/--margin/--speed
[--record] --json`` flags (:func:`add_motion_options`, their ranges from :mod:`armctl.cli.numbers`), and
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
from armctl.cli.numbers import BAUD, MARGIN, RATE, SPEED, Real
from armctl.errors import UsageError
from armctl.model.arm import Arm
from armctl.text import fmt_joint, joints_json
from armctl.transforms import rpy_from_matrix

if TYPE_CHECKING:
    from armctl.motion.backend import Backend
    from armctl.motion.controller import Controller
    from armctl.motion.trajectory_file import TrajectoryWriter

__all__ = [
    "add_motion_options",
    "add_force_flag",
    "motion_session",
    "ProgressBar",
    "pose_json",
    "describe_pose",
]


def add_motion_options(
    p: argparse.ArgumentParser,
    *,
    record: bool = True,
    speed: Real = SPEED,
    speed_help: str = "fraction of the speed limits to use",
) -> None:
    """The flags of a motion command. ``record``: offer ``--record FILE``; ``speed``, ``speed_help``: the range
    and meaning of ``--speed`` (a fraction of the limits; replay's is a playback factor)."""
    p.add_argument(
        "--backend",
        choices=("sim", "dynamixel", "remote"),
        default="sim",
        help="sim (default): the MuJoCo twin; dynamixel: servos on --port; remote: an arm `armctl serve` serves at --connect",
    )
    p.add_argument("--connect", metavar="ENDPOINT", help="remote: the Zenoh endpoint `armctl serve` listens on")
    p.add_argument("--served-name", metavar="NAME", help="remote: the served arm's name (default: the config's)")
    p.add_argument(
        "--zenoh-config", metavar="FILE", help="remote: a Zenoh configuration file (JSON5): TLS, access control"
    )
    p.add_argument("--port", metavar="PORT", help="serial port of the servos (default: the config's [bus] port)")
    p.add_argument("--baud", type=BAUD, metavar="BPS", help=f"baud rate: {BAUD.describe()} (default: the config's)")
    p.add_argument(
        "--realtime",
        action="store_true",
        help="sim: pace the twin to the wall clock (default: as fast as the CPU allows)",
    )
    p.add_argument(
        "--rate", type=RATE, default=100.0, metavar="HZ", help=f"control rate, {RATE.describe()} (default 100)"
    )
    p.add_argument(
        "--margin",
        type=MARGIN,
        default=0.0,
        metavar="DEG",
        help=f"keep every command this far inside the joint limits, {MARGIN.describe()} (default 0)",
    )
    p.add_argument(
        "--speed", type=speed, default=1.0, metavar="K", help=f"{speed_help}, {speed.describe()} (default 1)"
    )
    if record:
        p.add_argument("--record", metavar="FILE", help="also record the measured joints to this trajectory file")
        add_force_flag(p, "--record")
    add_json_flag(p)


def add_force_flag(p: argparse.ArgumentParser, option: str) -> None:
    """``--force``: replace an existing recording (``option`` names the flag that gives its file)."""
    p.add_argument("--force", action="store_true", help=f"replace an existing {option} file (default: keep it)")


def _margin(args: argparse.Namespace, arm: Arm) -> float:
    """``--margin`` in rad, checked by the gate's own rule before anything connects (ParameterError, exit 2)."""
    from armctl.motion.gate import check_margin

    margin = math.radians(args.margin)
    check_margin(arm, margin)
    return margin


def _backend(args: argparse.Namespace, arm: Arm) -> Backend:
    """The backend the flags name, not yet connected."""
    from armctl.motion.backend import make_backend

    if args.backend == "remote":
        if args.port or args.realtime:
            raise UsageError("--port and --realtime are for --backend sim|dynamixel (a served arm runs in real time)")
        if not args.connect and not args.zenoh_config:
            raise UsageError("--backend remote needs --connect ENDPOINT (where `armctl serve` listens)")
        from armctl.remote.backend import RemoteBackend

        return RemoteBackend(
            arm,
            [args.connect] if args.connect else [],
            name=args.served_name,
            client_name=f"armctl {args.command}",
            config_file=args.zenoh_config,
        )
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
    args: argparse.Namespace,
    arm: Arm,
    *,
    record_to: str | None = None,
    controller_speed: float | None = None,
    inputs: tuple[str, ...] = (),
) -> Iterator[Controller]:
    """Check the motion flags, connect the chosen backend, build a controller (recording to ``record_to`` if
    given, which must not be the config or one of ``inputs`` nor, without ``--force``, exist; the file is created
    at the first sample; ``controller_speed`` (0, 1], default 1), and always close both."""
    from armctl.motion.controller import Controller
    from armctl.motion.trajectory_file import TrajectoryWriter

    margin = _margin(args, arm)
    recorder: TrajectoryWriter | None = None
    if record_to is not None:  # checked before connecting; the file itself is opened at the first sample
        recorder = TrajectoryWriter(
            record_to,
            arm,
            rate_hz=args.rate,
            with_gripper=arm.gripper is not None,
            force=args.force,
            inputs=(args.config, *inputs),
        )
    backend = _backend(args, arm)
    with contextlib.ExitStack() as stack:
        backend.connect()
        stack.callback(backend.close)
        if recorder is not None:
            stack.enter_context(recorder)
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
    """The tool pose at joints ``q`` (n,) rad for ``--json``: ``xyz`` (m), ``rpy_deg``, ``q_deg`` (an arm with a
    prismatic joint: ``q`` in SI and ``q_units``, as ``ik --json``)."""
    T = arm.fk(q)
    return {
        "xyz": T[:3, 3].tolist(),
        "rpy_deg": np.degrees(rpy_from_matrix(T[:3, :3])).tolist(),
        **joints_json(q, arm.prismatic),
    }


def describe_pose(arm: Arm, q: NDArray[np.float64]) -> str:
    """Two lines for a person: the tool position (mm) and orientation (deg), and the joints (deg)."""
    T = arm.fk(q)
    xyz = " ".join(f"{v * 1000:.1f}" for v in T[:3, 3])
    rpy = " ".join(f"{math.degrees(v):.1f}" for v in rpy_from_matrix(T[:3, :3]))
    if arm.has_prismatic:  # each joint with its unit (mm for a prismatic one)
        shown = " ".join(fmt_joint(v, p, ".1f") for v, p in zip(q, arm.prismatic))
        return f"tool xyz [mm]: {xyz}   rpy [deg]: {rpy}\njoints:  {shown}"
    joints = " ".join(f"{math.degrees(v):.1f}" for v in q)
    return f"tool xyz [mm]: {xyz}   rpy [deg]: {rpy}\njoints [deg]:  {joints}"
