"""``armctl serve CONFIG``: hold one arm (the twin, or servos / ``sim-bus`` through ``--backend dynamixel``) and
serve it over Zenoh until Ctrl-C: its state on the ROS 2 (rmw_zenoh) keys of ``/joint_states`` and
``/tool_pose``, and armctl's requests (lease, trajectory, stream, jog, gripper, torque, stop). See
:mod:`armctl.remote.server`. Also runnable as ``python -m armctl.cli.serve_cmd CONFIG ...``.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from armctl.cli.common import add_config_argument, arm_from, print_json
from armctl.cli.numbers import BAUD, MARGIN, RATE, SPEED, Integer, Real
from armctl.errors import EXIT_INTERRUPTED, EXIT_OK, ArmctlError, UsageError

if TYPE_CHECKING:
    from armctl.remote.server import ServeOptions


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("serve", help="serve the arm over Zenoh (ROS 2 rmw_zenoh compatible) until Ctrl-C")
    add_serve_arguments(p)
    p.set_defaults(run=run_serve)


def add_serve_arguments(p: argparse.ArgumentParser) -> None:
    from armctl.remote.lease import DEFAULT_DEADMAN
    from armctl.remote.stream import DEFAULT_STREAM_DELAY
    from armctl.remote.transport import DEFAULT_ENDPOINT

    add_config_argument(p)
    p.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"Zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7448 (repeatable; default {DEFAULT_ENDPOINT}, or the "
        "--zenoh-config file's)",
    )
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="Zenoh endpoint to connect to, e.g. a ROS 2 rmw_zenohd router at tcp/127.0.0.1:7447 (repeatable)",
    )
    p.add_argument("--name", help="the name clients use for this arm (default: the config's arm name)")
    p.add_argument(
        "--domain", type=Integer(0, 232), default=0, metavar="N", help="ROS domain id of the topics (default 0)"
    )
    p.add_argument("--namespace", default="", metavar="NS", help="ROS namespace of the topics (default none)")
    p.add_argument(
        "--backend",
        choices=("sim", "dynamixel"),
        default="sim",
        help="sim (default): the MuJoCo twin in real time; dynamixel: servos (or sim-bus) on --port",
    )
    p.add_argument("--port", metavar="PORT", help="serial port of the servos (default: the config's [bus] port)")
    p.add_argument("--baud", type=BAUD, metavar="BPS", help=f"baud rate: {BAUD.describe()} (default: the config's)")
    p.add_argument("--rate", type=RATE, default=100.0, metavar="HZ", help="control and publish rate, Hz (default 100)")
    p.add_argument("--margin", type=MARGIN, default=0.0, metavar="DEG", help="keep commands this far inside the limits")
    p.add_argument("--speed", type=SPEED, default=1.0, metavar="K", help="fraction of the speed limits, (0, 1]")
    p.add_argument(
        "--deadman",
        type=Real(0, 60, "s", lo_open=True),
        default=DEFAULT_DEADMAN,
        metavar="S",
        help=f"a commanding client silent this long loses the lease and the arm brakes (default {DEFAULT_DEADMAN:g})",
    )
    p.add_argument(
        "--stream-delay",
        type=Real(0, 60, "s", lo_open=True),
        default=DEFAULT_STREAM_DELAY,
        metavar="S",
        help=f"streamed targets play this far behind their stamps, absorbing jitter (default {DEFAULT_STREAM_DELAY:g})",
    )
    p.add_argument("--zenoh-config", metavar="FILE", help="a Zenoh configuration file (JSON5): TLS, access control")
    p.add_argument("--json", action="store_true", help="print one JSON line when serving (name, keys, endpoints)")


def _options(args: argparse.Namespace, arm_name: str) -> ServeOptions:
    from armctl.remote import keys
    from armctl.remote.server import ServeOptions
    from armctl.remote.transport import DEFAULT_ENDPOINT

    if not args.rate > 0:
        raise UsageError(f"--rate must be positive, got {args.rate}")
    if not 0 < args.speed <= 1:
        raise UsageError(f"--speed must be in (0, 1], got {args.speed}")
    if not args.deadman > 0:
        raise UsageError(f"--deadman must be positive, got {args.deadman}")
    if not 0 <= args.stream_delay <= 1:
        raise UsageError(f"--stream-delay must be in [0, 1] s, got {args.stream_delay}")
    if not 0 <= args.domain <= 232:
        raise UsageError(f"--domain must be in [0, 232], got {args.domain}")
    try:
        keys.check_arm_name(args.name or arm_name)
        if args.namespace:
            keys.topic_name(args.namespace)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return ServeOptions(
        name=args.name,
        listen=tuple(args.listen or ([] if args.zenoh_config else [DEFAULT_ENDPOINT])),
        connect=tuple(args.connect),
        domain=args.domain,
        namespace=args.namespace,
        rate_hz=args.rate,
        margin=math.radians(args.margin),
        speed=args.speed,
        deadman=args.deadman,
        stream_delay=args.stream_delay,
        zenoh_config=args.zenoh_config,
        backend_kind=args.backend,
    )


def run_serve(args: argparse.Namespace) -> int:
    from armctl.motion.backend import make_backend
    from armctl.remote.server import ArmServer, prepare

    arm = arm_from(args)
    options = _options(args, arm.name)
    margin = math.radians(args.margin)
    if margin < 0 or np.any(arm.upper - arm.lower <= 2 * margin):
        raise UsageError(f"--margin must be non-negative and leave every joint some range, got {args.margin} deg")
    if args.backend == "sim":
        if args.port:
            raise UsageError("--port is for --backend dynamixel (the sim backend runs the twin in-process)")
        backend = make_backend(arm, "sim", realtime=True)
    else:
        port = args.port or arm.bus.port
        if not port:
            raise UsageError("--backend dynamixel needs --port (or [bus] port in the config)")
        backend = make_backend(arm, "dynamixel", port=port, baudrate=args.baud or arm.bus.baudrate)

    def stop(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    server = None
    try:
        prepare(arm)
        backend.connect()
        server = ArmServer(arm, backend, options)
        server.start()
        endpoints = ", ".join(server.options.listen + server.options.connect) or f"the endpoints in {args.zenoh_config}"
        if args.json:
            print_json(
                {
                    "name": server.name,
                    "arm": arm.name,
                    "backend": args.backend,
                    "listen": list(server.options.listen),
                    "connect": list(server.options.connect),
                    "joint_states_key": server.joint_states_key,
                    "tool_pose_key": server.tool_pose_key,
                }
            )
            sys.stdout.flush()
        print(
            f"armctl serve: {arm.name} ({args.backend}) served as {server.name!r} on {endpoints}; "
            f"state on {server.joint_states_topic} at {args.rate:g} Hz; Ctrl-C to stop",
            file=sys.stderr,
            flush=True,
        )
        while not server.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        for sig in previous:  # a second signal must not cut the braking and the hand-over short
            signal.signal(sig, signal.SIG_IGN)
        try:
            if server is not None:
                server.close()
            backend.close()
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
    fault = server.served.fault if server is not None and server.served is not None else None
    if fault is not None:
        raise fault
    print("armctl serve: stopped; the arm holds where it was", file=sys.stderr)
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """``armctl serve`` on its own (``python -m armctl.cli.serve_cmd CONFIG ...``), with the CLI's exit codes."""
    from armctl.cli import _Parser

    parser = _Parser(prog="armctl serve", description="Serve one arm over Zenoh.")
    add_serve_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run_serve(args)
    except ArmctlError as exc:
        print(f"armctl serve: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
