"""``armctl follow``: leader → follower teleoperation (:mod:`armctl.follow`).

``armctl follow RIG [--pair NAME]`` runs the rig's ``[[pair]]`` entries (every pair at once on one clock, or the
one named), each arm on its config's ``[bus]`` port unless ``--port ARM=PORT`` says otherwise;
``armctl follow LEADER.toml FOLLOWER.toml --leader-port P --port Q [--map FILE]`` runs one pair. The leaders'
torque is off (they are moved by hand); the followers approach the leaders' pose slowly, report it, then track.
Ctrl-C (or ``--duration``) is the normal end: every follower brakes and holds, exit 0 with a summary. A lost
leader exits 1 (``LeaderLost``), a follower fault 1 (``FollowerFault``), both after the summary.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from armctl.cli.common import add_json_flag, print_json
from armctl.cli.numbers import BAUD, RATE, RECORD_DURATION
from armctl.cli.stop_signals import stop_signal_received
from armctl.errors import FollowerFault, Interrupted, LeaderLost, UsageError

if TYPE_CHECKING:
    from armctl.follow.loop import FollowLoop, FollowReport
    from armctl.follow.mapping import JointMap
    from armctl.model.arm import Arm
    from armctl.motion.backend import Backend

__all__ = ["register", "run_follow"]


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("follow", help="leader → follower teleoperation (a rig's pairs, or two arm files)")
    p.add_argument("config", metavar="RIG|LEADER", help="a rig file with [[pair]] entries, or the leader's arm file")
    p.add_argument("follower", metavar="FOLLOWER", nargs="?", help="the follower's arm file (with a LEADER file)")
    p.add_argument("--pair", metavar="NAME", help="run only this pair of the rig (default: every pair at once)")
    p.add_argument("--leader-port", metavar="PORT", help="the leader's serial port (two-file form)")
    p.add_argument(
        "--port",
        metavar="PORT|ARM=PORT",
        action="append",
        default=[],
        help="the follower's serial port (two-file form); with a rig, ARM=PORT for any arm (repeatable)",
    )
    p.add_argument("--baud", type=BAUD, metavar="BPS", help=f"baud rate of every bus, {BAUD.describe()}")
    p.add_argument("--map", metavar="FILE", help="two-file form: a TOML file whose [follow] table maps the joints")
    p.add_argument(
        "--backend",
        choices=("dynamixel", "sim"),
        default="dynamixel",
        help="the followers: dynamixel (default, servos) or sim (the twin, in this process)",
    )
    p.add_argument("--rate", type=RATE, default=100.0, metavar="HZ", help=f"loop rate, {RATE.describe()} (default 100)")
    p.add_argument(
        "--duration",
        type=RECORD_DURATION,
        metavar="S",
        help=f"stop after this long, {RECORD_DURATION.describe()} (default: until Ctrl-C)",
    )
    p.add_argument("--record", metavar="FILE", help="write leader, follower measured and commanded joints per tick")
    p.add_argument("--force", action="store_true", help="overwrite existing --record files")
    add_json_flag(p)
    p.set_defaults(run=run_follow)


class _Spec:
    """One pair to run: its name, arms, map and ports."""

    def __init__(
        self, name: str, leader: Arm, follower: Arm, joint_map: JointMap, lport: str | None, fport: str | None
    ):
        self.name, self.leader, self.follower, self.map = name, leader, follower, joint_map
        self.leader_port, self.follower_port = lport, fport


def _ports(values: list[str]) -> dict[str, str]:
    ports = {}
    for value in values:
        arm, sep, port = value.partition("=")
        if not sep or not arm or not port:
            raise UsageError(f"--port {value!r}: with a rig, give ARM=PORT")
        ports[arm] = port
    return ports


def _specs(args: argparse.Namespace) -> list[_Spec]:
    from armctl.follow.mapping import build_map, load_follow_table
    from armctl.model.arm_file import load_arm
    from armctl.rig.rig_file import is_rig_file, load_rig

    if args.follower is None:
        if not is_rig_file(args.config):
            raise UsageError("give a rig file with [[pair]] entries, or LEADER.toml FOLLOWER.toml")
        if args.leader_port or args.map:
            raise UsageError("--leader-port and --map are for the two-file form; a rig names its pairs and ports")
        rig = load_rig(args.config)
        pairs = [p for p in rig.pairs if args.pair in (None, p.name)]
        if not rig.pairs:
            raise UsageError(f"rig {rig.name} has no [[pair]]")
        if not pairs:
            raise UsageError(
                f"rig {rig.name} has no pair {args.pair!r} (pairs: {', '.join(p.name for p in rig.pairs)})"
            )
        ports = _ports(args.port)
        unknown = sorted(set(ports) - set(rig.arm_names))
        if unknown:
            raise UsageError(f"--port {unknown[0]}=…: no arm of that name in rig {rig.name}")
        leaders = [p.leader for p in pairs]
        twice = sorted({x for x in leaders if leaders.count(x) > 1})
        if twice:
            raise UsageError(f"arm {twice[0]} leads two pairs: run them one at a time (--pair NAME)")
        specs = []
        for k, p in enumerate(rig.pairs):
            if p not in pairs:
                continue
            leader, follower = rig.arm(p.leader).arm, rig.arm(p.follower).arm
            jmap = build_map(
                leader, follower, p.rules, p.leader_gripper, p.follower_gripper, where=args.config, key=f"pair[{k}].map"
            )
            specs.append(_Spec(p.name, leader, follower, jmap, ports.get(p.leader), ports.get(p.follower)))
        return specs
    if args.pair:
        raise UsageError("--pair is for a rig file")
    leader, follower = load_arm(args.config), load_arm(args.follower)
    if len(args.port) > 1:
        raise UsageError("--port once in the two-file form (the follower's)")
    jmap = load_follow_table(args.map, leader, follower) if args.map else build_map(leader, follower)
    return [_Spec(follower.name, leader, follower, jmap, args.leader_port, args.port[0] if args.port else None)]


def _bus_ports(args: argparse.Namespace, specs: list[_Spec]) -> list[tuple[str, str | None]]:
    """(leader port, follower port or None on --backend sim) per pair: the flags', else each config's [bus] port;
    a missing port, or two arms on one port, is a UsageError before anything connects."""
    ports: list[tuple[str, str | None]] = []
    users: dict[str, str] = {}
    for s in specs:
        lport = s.leader_port or s.leader.bus.port
        if not lport:
            raise UsageError(f"no port for the leader {s.leader.name}: give --leader-port (or [bus] port)")
        fport = None if args.backend == "sim" else s.follower_port or s.follower.bus.port
        if args.backend != "sim" and not fport:
            raise UsageError(f"no port for the follower {s.follower.name}: give --port (or [bus] port)")
        for who, port in ((f"the leader of pair {s.name}", lport), (f"the follower of pair {s.name}", fport)):
            if port is None:
                continue
            if port in users:
                raise UsageError(f"{users[port]} and {who} are both on {port}: give each arm its own port")
            users[port] = who
        ports.append((lport, fport))
    return ports


@contextlib.contextmanager
def _connected(
    args: argparse.Namespace, specs: list[_Spec], ports: list[tuple[str, str | None]]
) -> Iterator[list[tuple[Backend, Backend]]]:
    """Every leader (torque off) and follower connected, closed at the end whatever happens."""
    from armctl.dynamixel.backend import CloseAction, DynamixelBackend
    from armctl.motion.backend import make_backend

    with contextlib.ExitStack() as stack:
        backends: list[tuple[Backend, Backend]] = []
        for s, (lport, fport) in zip(specs, ports):
            leader = DynamixelBackend(
                s.leader, port=lport, baudrate=args.baud, torque=False, on_close=CloseAction.TORQUE_OFF, watchdog=None
            )
            if fport is None:
                follower = make_backend(s.follower, "sim")
            else:
                follower = make_backend(s.follower, "dynamixel", port=fport, baudrate=args.baud)
            stack.enter_context(leader)
            stack.enter_context(follower)
            backends.append((leader, follower))
        yield backends


def run_follow(args: argparse.Namespace) -> int:
    from armctl.follow.loop import FollowLoop
    from armctl.follow.pair import PairLink
    from armctl.follow.record import PairRecorder

    specs = _specs(args)
    ports = _bus_ports(args, specs)
    dt = 1.0 / args.rate
    many = len(specs) > 1
    with contextlib.ExitStack() as files:
        recorders: list[PairRecorder | None] = []
        for s in specs:  # the outputs are checked before anything connects (created at the first tick)
            recorder = None
            if args.record:
                recorder = PairRecorder(
                    args.record,
                    s.leader,
                    s.follower,
                    pair=s.name if many else None,
                    rate_hz=args.rate,
                    force=args.force,
                )
                files.callback(recorder.close)
            recorders.append(recorder)
        backends = files.enter_context(_connected(args, specs, ports))
        links = [
            PairLink(s.name, leader, follower, s.map, dt, follower_simulated=args.backend == "sim", recorder=recorder)
            for s, (leader, follower), recorder in zip(specs, backends, recorders)
        ]
        loop = FollowLoop(links)
        announced: set[str] = set()

        def on_tick(loop: FollowLoop) -> None:
            for p in loop.pairs:
                if p.report.approach_s is not None and p.name not in announced:
                    announced.add(p.name)
                    if not args.json:
                        print(
                            f"pair {p.name}: follower at the leader's pose after {p.report.approach_s:.2f} s",
                            flush=True,
                        )

        try:
            report = loop.run(args.duration, on_tick)
        except (LeaderLost, FollowerFault) as exc:
            _summary(args, loop, exc.report, str(exc))  # type: ignore[arg-type]
            raise
        _summary(args, loop, report, None)
    if stop_signal_received():  # SIGTERM/SIGHUP: braked and holding, as for Ctrl-C, but no normal end
        raise Interrupted(message="stopped by a signal")
    return 0


def _summary(args: argparse.Namespace, loop: FollowLoop, report: FollowReport, error: str | None) -> None:
    rows: list[dict[str, Any]] = []
    for p in report.pairs:
        rows.append(
            {
                "pair": p.name,
                "ticks": p.ticks,
                "approach_s": p.approach_s,
                "clamped_ticks": p.clamped_ticks,
                "gate_limited_ticks": p.limited_ticks,
                "leader_retries": p.leader_retries,
                "max_tracking_error_deg": [round(math.degrees(e), 3) for e in p.max_error],
                "fault": p.fault,
            }
        )
    if args.json:
        out: dict[str, Any] = {"ok": error is None, "duration_s": report.duration, "ticks": report.ticks}
        out.update({"late_ticks": report.late_ticks, "interrupted": report.interrupted, "pairs": rows})
        if error is not None:
            out.update({"error": error, "exit_code": 1, "hint": None})
        print_json(out)
        return
    how = "stopped (Ctrl-C)" if report.interrupted else "ended"
    print(f"follow {how} after {report.duration:.2f} s, {report.ticks} ticks ({report.late_ticks} late)")
    for r in rows:
        worst = max(r["max_tracking_error_deg"], default=0.0)
        approach = (
            "never at the leader's pose"
            if r["approach_s"] is None
            else f"at the leader's pose after {r['approach_s']:.2f} s"
        )
        print(
            f"  pair {r['pair']}: {r['ticks']} commands, {approach}, largest tracking error {worst:.2f} deg, "
            f"{r['clamped_ticks']} targets clamped into the limits, {r['gate_limited_ticks']} commands limited by the "
            f"gate, {r['leader_retries']} leader reads retried" + (f"; FAULT: {r['fault']}" if r["fault"] else "")
        )
    if args.record:
        from armctl.follow.record import record_paths

        many = len(report.pairs) > 1
        for r in rows:
            paths = record_paths(args.record, r["pair"] if many else None)
            print(f"  recorded {', '.join(str(p) for p in paths)}")
    sys.stdout.flush()
