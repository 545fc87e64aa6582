"""``armctl bench``: kinematics (default), simulation (``--sim``), bus (``--bus``) and control-loop (``--loop``)
benchmarks, printed as tables, or as one JSON object with ``--json``. Numbers are medians; ratios are against
a peer measured in the same run."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from armctl.cli.common import print_json
from armctl.cli.numbers import SEED, Integer
from armctl.errors import UsageError
from armctl.text import table

if TYPE_CHECKING:
    from armctl.model.arm import Arm

TARGETS = Integer(1, 1_000_000)


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("bench", help="measure FK/IK speed and success, the twin, the bus and the control loop")
    p.add_argument(
        "configs", nargs="*", metavar="CONFIG", help="arm descriptions (default: every file in ./hardware_configs)"
    )
    p.add_argument("--sim", action="store_true", help="the twin: real-time factor and tick cost")
    p.add_argument("--bus", action="store_true", help="the Dynamixel backend on the virtual bus at 1 Mbps")
    p.add_argument("--loop", action="store_true", help="controller tick cost on the twin and the virtual bus")
    p.add_argument("--timing", action="store_true", help="plans against the time-optimal timing; re-timing of edits")
    p.add_argument("--remote", action="store_true", help="armctl serve over Zenoh on loopback: round trip, rates")
    p.add_argument(
        "--follow", action="store_true", help="leader → follower (wx250s → vx300s) on virtual buses: one and two pairs"
    )
    p.add_argument("--kinematics", action="store_true", help="FK/IK (the default when no section is named)")
    p.add_argument(
        "--targets",
        type=TARGETS,
        default=1000,
        metavar="N",
        help=f"IK targets per arm, {TARGETS.describe()} (default 1000)",
    )
    p.add_argument("--seed", type=SEED, default=0, help=f"random seed, {SEED.describe()} (default 0)")
    p.add_argument("--no-peer", action="store_true", help="skip the Robotics Toolbox comparison")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=run_bench)


def _configs(args: argparse.Namespace) -> list[Path]:
    if args.configs:
        return [Path(c) for c in args.configs]
    found = sorted(Path("hardware_configs").glob("*.toml"))
    if not found:
        raise UsageError("no CONFIG given and no ./hardware_configs/*.toml here")
    return found


def _follow_arms() -> tuple[Arm, Arm]:
    """The ALOHA pair the follow benchmark runs: a wx250s leader, a vx300s follower (the shipped descriptions)."""
    from armctl.model.arm_file import load_arm

    root = Path(__file__).resolve().parents[2] / "hardware_configs"
    where = root if (root / "wx250s.toml").is_file() else Path("hardware_configs")
    return load_arm(where / "wx250s.toml"), load_arm(where / "vx300s.toml")


def run_bench(args: argparse.Namespace) -> int:
    from armctl.model.arm_file import load_arm

    configs = _configs(args)
    arms = [load_arm(c) for c in configs]  # every config is validated before anything is timed
    kinematics = args.kinematics or not (args.sim or args.bus or args.loop or args.timing or args.remote or args.follow)
    report: dict[str, object] = {}
    text: list[str] = []
    if kinematics:
        from armctl.bench.kinematics import format_report, run_kinematics_bench

        report["kinematics"] = run_kinematics_bench(
            [str(c) for c in configs], n_targets=args.targets, seed=args.seed, peer=not args.no_peer
        )
        text.append(format_report(report["kinematics"]))  # type: ignore[arg-type]
    if args.timing:
        from armctl.bench.timing import benchmark_timing, format_timing

        timing_rows = [benchmark_timing(arm, 60, args.seed) for arm in arms]
        report["timing"] = timing_rows
        text.append(format_timing(timing_rows))
    if args.remote:
        from armctl.bench.remote import benchmark_remote, format_remote

        remote_rows = [benchmark_remote(str(c)) for c in configs]
        report["remote"] = remote_rows
        text.append(format_remote(remote_rows))
    if args.follow:
        from armctl.bench.follow import benchmark_follow, format_follow

        leader, follower = _follow_arms()
        follow_rows = [benchmark_follow(leader, follower, pairs=k) for k in (1, 2)]
        report["follow"] = follow_rows
        text.append(format_follow(follow_rows))
    if args.sim:
        from armctl.bench.twin import benchmark_sim

        rows = [benchmark_sim(arm, seed=args.seed) for arm in arms]
        report["sim"] = rows
        text.append(
            "twin (MuJoCo, one core): real-time factor = simulated s per wall s\n"
            + table(
                ["arm", "dofs", "timestep [s]", "real-time factor", "tick [us]", "tick p90 [us]", "loop RTF"],
                [
                    [
                        r["arm"],
                        r["dofs"],
                        r["timestep"],
                        r["real_time_factor"],
                        r["tick_us"],
                        r["tick_p90_us"],
                        r["loop_real_time_factor"],
                    ]
                    for r in rows
                ],
            )
        )
    if args.bus:
        from armctl.bench.bus import benchmark_bus, format_bus

        # the reference case first: six XM430-W350 on one bus (154 bytes per cycle, 1.54 ms at 1 Mbps)
        rows = [benchmark_bus(None)] + [benchmark_bus(arm) for arm in arms if any(j.servo for j in arm.joints)]
        report["bus"] = rows
        text.append(format_bus(rows))
    if args.loop:
        from armctl.bench.loop import benchmark_loop, loop_backends

        rows = [benchmark_loop(arm, factory, label=label) for arm in arms for label, factory in loop_backends(arm)]
        report["loop"] = rows
        text.append(
            "control loop: one tick = plan sample + IK step + gate + command + read (wait excluded)\n"
            + table(
                [
                    "arm",
                    "backend",
                    "median [us]",
                    "p99 [us]",
                    "plan+IK [us]",
                    "gate [us]",
                    "command [us]",
                    "read [us]",
                    "max rate [Hz]",
                ],
                [
                    [
                        r["arm"],
                        r["backend"],
                        r["tick_median_us"],
                        r["tick_p99_us"],
                        r["plan_ik_us"],
                        r["gate_us"],
                        r["command_us"],
                        r["read_us"],
                        r["max_rate_hz"],
                    ]
                    for r in rows
                ],
            )
        )
    if args.json:
        print_json(report)
    else:
        print("\n\n".join(text))
    return 0
