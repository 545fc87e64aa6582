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

from armctl.cli.common import add_config_argument, arm_from, joint_values, print_json
from armctl.cli.numbers import JOG_DURATION, JOINT_VALUE
from armctl.cli.session import ProgressBar, add_motion_options, describe_pose, motion_session, pose_json
from armctl.errors import PlanningError, UsageError
from armctl.model.arm import Arm
from armctl.model.poses import named_pose, pose_names
from armctl.text import fmt_joint, fmt_joint_range, joints_json

if TYPE_CHECKING:
    from armctl.motion.controller import Controller
    from armctl.motion.trajectory import Trajectory

__all__ = ["register", "run_go", "REACHED_JOINTS"]

REACHED_JOINTS = math.radians(0.5)  # rad: a go arrived when every joint ends this close to the goal


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("go", help="move in joint space to a named pose (home, sleep, ready...) or to --q angles")
    add_config_argument(p)
    p.add_argument("pose", nargs="?", metavar="POSE", help="a pose name: home or one of the config's [poses]")
    p.add_argument(
        "--q",
        nargs="+",
        type=JOINT_VALUE,
        metavar="DEG",
        help=f"joint angles instead of a pose name, {JOINT_VALUE.describe()}",
    )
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
    q = joint_values(arm, args.q, "--q")
    outside = np.flatnonzero((q < arm.lower - 1e-9) | (q > arm.upper + 1e-9))
    if outside.size:
        j = int(outside[0])
        raise UsageError(
            f"--q: {arm.joint_names[j]} at {fmt_joint(q[j], arm.prismatic[j], 'g')} is outside its limits "
            f"{fmt_joint_range(arm.lower[j], arm.upper[j], arm.prismatic[j], 'g')}"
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
    # the tolerance is an angle; a prismatic joint's is as many mm (1 mm counts as 1 deg, Arm.per_radian)
    success = bool((miss / arm.per_radian).max() <= REACHED_JOINTS)
    if args.json:
        # an arm with a prismatic joint: joints in SI with their units (q_units), the error per joint in them
        error = (
            {"end_error": miss.tolist()} if arm.has_prismatic else {"end_error_deg": math.degrees(float(miss.max()))}
        )
        print_json(
            {
                **pose_json(arm, q),
                "pose": args.pose,
                **joints_json(q_goal, arm.prismatic, "goal_q", units=False),
                **error,
                "success": success,
                "ok": success,
                "duration_s": plan.duration,
            }
        )
    else:
        print(describe_pose(arm, q))
        where = f"pose {label}" if args.pose is not None else "the joint goal"
        j = int(np.argmax(miss / arm.per_radian))
        print(f"at {where}: largest joint error {fmt_joint(miss[j], arm.prismatic[j])} after {plan.duration:.2f} s")
    if not success:
        j = int(np.argmax(miss / arm.per_radian))
        tolerance = REACHED_JOINTS * arm.per_radian[j]
        print(
            f"armctl go: the arm stopped short: {arm.joint_names[j]} ended {fmt_joint(miss[j], arm.prismatic[j], '.1f')} "
            f"from the goal (tolerance {fmt_joint(tolerance, arm.prismatic[j], '.1f')})",
            file=sys.stderr,
        )
        return 1
    return 0
