"""``armctl info``, ``armctl fk``, ``armctl ik``: the arm description and its kinematics, no hardware."""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np

from armctl.cli.common import add_config_argument, add_json_flag, arm_from, joint_values, print_json
from armctl.cli.numbers import ANGLE, JOINT_VALUE, POSITION, SEED
from armctl.cli.rig_cmds import is_rig_file, run_rig_fk, run_rig_ik, run_rig_info
from armctl.errors import UsageError
from armctl.model.arm import Arm
from armctl.model.poses import named_pose, pose_names
from armctl.text import fmt_deg, fmt_joint, joints_json, table
from armctl.transforms import pose, rpy_from_matrix


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("info", help="show an arm's DH table, limits and servos")
    add_config_argument(p)
    add_json_flag(p)
    p.set_defaults(run=run_info)

    p = commands.add_parser("fk", help="forward kinematics: tool pose at given joint angles")
    add_config_argument(p)
    p.add_argument(
        "--q",
        nargs="+",
        type=JOINT_VALUE,
        metavar="DEG",
        help=f"joint angles, {JOINT_VALUE.describe()} (default: home)",
    )
    add_json_flag(p)
    p.set_defaults(run=run_fk)

    p = commands.add_parser("ik", help="inverse kinematics: joint angles for a tool pose")
    add_config_argument(p)
    p.add_argument(
        "--xyz",
        nargs=3,
        type=POSITION,
        metavar=("X", "Y", "Z"),
        help=f"position: m, or with a unit (300mm, 30cm, 0.3m); {POSITION.describe()}",
    )
    p.add_argument(
        "--rpy",
        nargs=3,
        type=ANGLE,
        metavar=("R", "P", "Y"),
        help=f"roll pitch yaw about the fixed x, y, z axes, {ANGLE.describe()} (omit for position only)",
    )
    p.add_argument(
        "--q0",
        nargs="+",
        type=JOINT_VALUE,
        metavar="DEG",
        help=f"start angles, {JOINT_VALUE.describe()} (default: home)",
    )
    p.add_argument(
        "--goal",
        nargs="+",
        action="append",
        metavar="ARM X Y Z [R P Y]",
        help="a rig's goal for one arm's tool (m, deg; without R P Y position only); repeat for each arm",
    )
    p.add_argument("--seed", type=SEED, default=0, help=f"seed of the random restarts, {SEED.describe()} (default 0)")
    add_json_flag(p)
    p.set_defaults(run=run_ik)


def _show_q(arm: Arm, q: np.ndarray, digits: int = 2) -> str:
    """Joint values as people read them: degrees; an arm with a prismatic joint says each value's unit."""
    if not arm.has_prismatic:
        return fmt_deg(q, digits)
    return " ".join(fmt_joint(v, j.prismatic, f".{digits}f") for v, j in zip(q, arm.joints))


def _calibration_info(arm: Arm) -> dict[str, Any] | None:
    """The calibration file next to the config (what a Dynamixel connect loads) and its offsets from the config's
    zero ticks, in degrees at the servo shaft; None when there is none."""
    from armctl.dynamixel.calibration import load_calibration, zero_offsets
    from armctl.dynamixel.servo_map import ServoMap

    found = load_calibration(arm)
    if found is None:
        return None
    calibration, path = found
    try:
        nominal = ServoMap.from_arm(arm)
    except ValueError:  # an arm without servos: nothing to compare with
        nominal = None
    offsets = zero_offsets(nominal, calibration.zero_ticks) if nominal is not None else {}
    servos = [
        {
            "id": s.id,
            "joint": s.joint,
            "role": s.role,
            "config_zero_tick": nominal.channel(s.id).zero_tick if nominal is not None and s.id in nominal else None,
            "zero_tick": s.zero_tick,
            "offset_deg": math.degrees(offsets[s.id]) if s.id in offsets else None,
        }
        for s in calibration.servos
    ]
    return {"file": str(path), "recorded": calibration.recorded, "servos": servos}


def run_info(args: argparse.Namespace) -> int:
    if is_rig_file(args.config):
        return run_rig_info(args)
    arm = arm_from(args)
    calibration = _calibration_info(arm)
    poses = {name: (named_pose(arm, name) * arm.display_scale).tolist() for name in pose_names(arm)}
    if args.json:
        print_json(
            {
                "name": arm.name,
                "dh": arm.convention.value,
                "n": arm.n,
                "joints": [
                    {
                        "name": j.name,
                        "a_m": j.a,
                        "alpha_deg": math.degrees(j.alpha),
                        "d_m": j.d,
                        "theta_offset_deg": math.degrees(j.theta_offset),
                        **(
                            {
                                "type": "prismatic",
                                "lower_mm": j.lower * 1000.0,
                                "upper_mm": j.upper * 1000.0,
                                "max_velocity_mm_s": j.max_velocity * 1000.0,
                                "lead_mm": None if j.servo is None or j.servo.lead is None else j.servo.lead * 1000.0,
                            }
                            if j.prismatic
                            else {
                                "lower_deg": math.degrees(j.lower),
                                "upper_deg": math.degrees(j.upper),
                                "max_velocity_deg_s": math.degrees(j.max_velocity),
                            }
                        ),
                        "servo": None if j.servo is None else {"ids": list(j.servo.ids), "model": j.servo.model.name},
                    }
                    for j in arm.joints
                ],
                "poses_deg": poses,
                "calibration": calibration,
            }
        )
        return 0
    print(f"{arm.name}: {arm.description}" if arm.description else arm.name)
    print(
        f"{arm.n} joints, {arm.convention.value} DH ({'Rx(α)·Tx(a)·Rz(θ)·Tz(d)' if arm.convention.value == 'modified' else 'Rz(θ)·Tz(d)·Tx(a)·Rx(α)'})"
    )
    rows = []
    for i, j in enumerate(arm.joints, 1):
        servo = "-" if j.servo is None else f"{'+'.join(map(str, j.servo.ids))} {j.servo.model.name}"
        if j.servo is not None and j.servo.lead is not None:
            servo += f", lead {j.servo.lead * 1000.0:g} mm"
        rows.append(
            [
                i,
                j.name,
                j.a,
                math.degrees(j.alpha),
                j.d,
                math.degrees(j.theta_offset),
                j.lower * j.to_display,
                j.upper * j.to_display,
                j.max_velocity * j.to_display,
                j.home * j.to_display,
                servo,
            ]
        )
        if arm.has_prismatic:  # which unit each row's values are in
            rows[-1].insert(2, j.unit)
    headers = ["#", "joint", "a [m]", "alpha [deg]", "d [m]", "theta0 [deg]"]
    if arm.has_prismatic:  # a prismatic joint's d is its offset at q = 0; its values in mm, mm/s
        headers[2:2] = ["unit"]
        headers += ["lower", "upper", "vmax [/s]", "home", "servo (id model)"]
        align = "rllrrrrrrrrl"
    else:
        headers += ["lower [deg]", "upper [deg]", "vmax [deg/s]", "home [deg]", "servo (id model)"]
        align = "rlrrrrrrrrl"
    print(table(headers, rows, align=align))
    tool_xyz, tool_rpy = arm.tool[:3, 3], rpy_from_matrix(arm.tool[:3, :3])
    print(f"tool: xyz {np.round(tool_xyz, 6).tolist()} m, rpy {fmt_deg(tool_rpy)} deg")
    if arm.gripper is not None:
        g = arm.gripper
        print(
            f"gripper: {g.name}, open {math.degrees(g.open):.2f} deg, closed {math.degrees(g.closed):.2f} deg"
            + ("" if g.servo is None else f", servo {g.servo.id} {g.servo.model.name}")
        )
    for name in poses:
        if arm.has_prismatic:
            print(f"pose {name}: {_show_q(arm, named_pose(arm, name))}")
        else:
            print(f"pose {name} [deg]: {fmt_deg(named_pose(arm, name))}")
    if calibration is None:
        print("calibration: none (the config's zero ticks)")
    else:
        print(f"calibration: {calibration['file']} (recorded {calibration['recorded'] or 'at an unknown time'})")
        print(
            table(
                ["id", "joint", "role", "config zero tick", "calibrated", "offset [deg]"],
                [
                    [s["id"], s["joint"], s["role"], s["config_zero_tick"], s["zero_tick"], s["offset_deg"]]
                    for s in calibration["servos"]
                ],
                align="rllrrr",
            )
        )
    if arm.source:
        print(f"source: {arm.source}")
    return 0


def run_fk(args: argparse.Namespace) -> int:
    if is_rig_file(args.config):
        return run_rig_fk(args)
    arm = arm_from(args)
    q = joint_values(arm, args.q, "--q")
    T = arm.fk(q)
    xyz, rpy = T[:3, 3], rpy_from_matrix(T[:3, :3])
    if args.json:
        print_json({"xyz": xyz.tolist(), "rpy_deg": np.degrees(rpy).tolist(), "matrix": T.tolist()})
        return 0
    print(f"q:         {_show_q(arm, q)}" if arm.has_prismatic else f"q [deg]:   {fmt_deg(q)}")
    print(f"xyz [m]:   {' '.join(f'{v:.6f}' for v in xyz)}")
    print(f"rpy [deg]: {fmt_deg(rpy, 3)}")
    print("pose:\n" + "\n".join("  " + " ".join(f"{v:10.6f}" for v in row) for row in T))
    return 0


def run_ik(args: argparse.Namespace) -> int:
    if is_rig_file(args.config):
        return run_rig_ik(args)
    if args.xyz is None or args.goal:
        raise UsageError("an arm needs --xyz X Y Z (--goal is for rigs)")
    arm = arm_from(args)
    q0 = joint_values(arm, args.q0, "--q0")
    rpy = np.radians(args.rpy) if args.rpy is not None else np.zeros(3)
    goal = pose(args.xyz, rpy)
    if not np.all(np.isfinite(goal)):
        raise UsageError("--xyz and --rpy must be finite numbers")
    # with --rpy the whole pose is the goal (an arm with fewer than 6 joints reaches it only where it can);
    # without it the orientation is free
    mask = np.ones(6) if args.rpy is not None else np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    r = arm.ik(goal, q0=q0, mask=mask, seed=args.seed)
    if args.json:
        print_json(
            {
                "success": r.success,
                "status": r.status.value,
                **joints_json(r.q, arm.prismatic),
                "pos_err_m": r.pos_err,
                "rot_err_deg": math.degrees(r.rot_err),
                "iterations": r.iterations,
                "searches": r.searches,
            }
        )
    else:
        print(f"status:  {r.status.value} after {r.iterations} iterations, {r.searches} search(es)")
        print(f"q:       {_show_q(arm, r.q, 3)}" if arm.has_prismatic else f"q [deg]: {fmt_deg(r.q, 3)}")
        print(
            f"error:   {r.pos_err * 1000:.4f} mm, {math.degrees(r.rot_err):.4f} deg"
            + ("" if args.rpy is not None else " (orientation free)")
        )
    if not r.success:
        import sys

        print(
            f"armctl ik: goal not reached ({r.status.value}): closest point is {r.pos_err * 1000:.1f} mm "
            f"and {math.degrees(r.rot_err):.1f} deg away",
            file=sys.stderr,
        )
        return 1
    return 0
