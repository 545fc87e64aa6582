"""``armctl go CONFIG POSE`` and ``armctl go CONFIG --q DEG…``: a joint-space move to a named pose or to joint angles.

The pose names are the arm description's ``[poses]`` plus ``home`` (:mod:`armctl.model.poses`). The move is a
synchronised quintic (:func:`armctl.motion.planning.joint_move`) from the measured joints, planned in full and
checked before anything moves, then streamed through the safety gate like every motion (the same flags as
``jog``: ``--backend``, ``--rate``, ``--speed``, ``--margin``, ``--record``, ``--json``).
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from armctl.cli.common import add_config_argument, arm_from, joint_angles_deg, print_json
from armctl.cli.numbers import JOG_DURATION, JOINT_ANGLE
from armctl.cli.session import ProgressBar, add_motion_options, describe_pose, motion_session, pose_json
from armctl.errors import PlanningError, UsageError
from armctl.model.arm import Arm
from armctl.model.poses import named_pose, pose_names

if TYPE_CHECKING:
    from armctl.motion.controller import Controller
    from armctl.motion.trajectory import Trajectory

__all__ = ["register", "run_go", "REACHED_JOINTS"]

REACHED_JOINTS = math.radians(0.5)  # rad: a go arrived when every joint ends this close to the goal


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("go", help="move in joint space to a named pose (home, sleep, ready...) or to --q angles")
    add_config_argument(p)
    p.add_argument("pose", nargs="?", metavar="POSE", help="a pose name: home or one of the config's [poses]")
    p.add_argument("--q", nargs="+", type=JOINT_ANGLE, metavar="DEG", help="joint angles instead of a pose name, deg")
    p.add_argument(
        "--duration",
        type=JOG_DURATION,
        metavar="S",
        help=f"move duration, {JOG_DURATION.describe()} (default: from the limits)",
    )
    add_motion_options(p)
    p.set_defaults(run=run_go)


def _goal(args: argparse.Namespace, arm: Arm) -> tuple[str, NDArray[np.float64]]:
    """The goal's label (the pose name, or "joints") and its joints (n,) rad, checked against the limits."""
    if args.pose is not None and args.q is not None:
        raise UsageError("give a pose name or --q DEG..., not both")
    if args.pose is None and args.q is None:
        raise UsageError(f"give a pose name ({', '.join(pose_names(arm))}) or joint angles (--q DEG...)")
    if args.pose is not None:
        return args.pose, named_pose(arm, args.pose)
    q = joint_angles_deg(arm, args.q, "--q")
    outside = np.flatnonzero((q < arm.lower - 1e-9) | (q > arm.upper + 1e-9))
    if outside.size:
        j = int(outside[0])
        raise UsageError(
            f"--q: {arm.joint_names[j]} at {math.degrees(q[j]):g} deg is outside its limits "
            f"[{math.degrees(arm.lower[j]):g}, {math.degrees(arm.upper[j]):g}] deg"
        )
    return "joints", q


def _plan(controller: Controller, q_goal: NDArray[np.float64], duration: float | None) -> Trajectory:
    """The joint move from the measured joints; a ``--duration`` shorter than the limits allow is a UsageError
    naming the flag."""
    from armctl.motion.planning import joint_move

    def plan(seconds: float | None) -> Trajectory:
        arm, q = controller.plan_arm, controller.q
        return joint_move(arm, q, q_goal, dt=controller.dt, speed=controller.speed, duration=seconds)

    try:
        return plan(duration)
    except PlanningError as failed:
        if duration is not None:
            shortest = plan(None).duration
            if shortest > duration:
                raise UsageError(
                    f"--duration {duration:g} s is shorter than the {shortest:.2f} s the limits allow"
                ) from failed
        raise


def run_go(args: argparse.Namespace) -> int:
    arm = arm_from(args)
    label, q_goal = _goal(args, arm)
    speed = args.speed
    with motion_session(args, arm, record_to=args.record, controller_speed=speed) as controller:
        # planned in full before anything moves: a PlanningError (exit 1) leaves the arm where it was
        plan = _plan(controller, q_goal, args.duration)
        with ProgressBar(f"go {label}") as bar:
            controller.follow(plan, progress=bar)  # Ctrl-C: the arm brakes and holds, Interrupted (exit 130)
        q = controller.q
    miss = np.abs(q - q_goal)
    success = bool(miss.max() <= REACHED_JOINTS)
    if args.json:
        print_json(
            {
                **pose_json(arm, q),
                "pose": args.pose,
                "goal_q_deg": np.degrees(q_goal).tolist(),
                "end_error_deg": math.degrees(float(miss.max())),
                "success": success,
                "ok": success,
                "duration_s": plan.duration,
            }
        )
    else:
        print(describe_pose(arm, q))
        where = f"pose {label}" if args.pose is not None else "the joint goal"
        print(f"at {where}: largest joint error {math.degrees(float(miss.max())):.2f} deg after {plan.duration:.2f} s")
    if not success:
        j = int(np.argmax(miss))
        print(
            f"armctl go: the arm stopped short: {arm.joint_names[j]} ended {math.degrees(miss[j]):.1f} deg from "
            f"the goal (tolerance {math.degrees(REACHED_JOINTS):.1f} deg)",
            file=sys.stderr,
        )
        return 1
    return 0
