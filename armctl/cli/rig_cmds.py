"""``armctl info|fk|ik RIG``: a rig file's frames, arms and leader → follower pairs, every frame's pose, IK for
several tool goals."""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from armctl.cli.common import print_json
from armctl.cli.numbers import ANGLE, POSITION, LengthValue
from armctl.errors import UsageError
from armctl.rig.ik import solve_rig
from armctl.rig.kinematics import fk_frames
from armctl.rig.rig_file import is_rig_file, load_rig
from armctl.rig.tree import JointRule, Pair, Rig
from armctl.text import fmt_deg, fmt_joint, joints_json, table
from armctl.transforms import pose, rpy_from_matrix

__all__ = ["is_rig_file", "run_rig_info", "run_rig_fk", "run_rig_ik"]


def _xyz_rpy(T: np.ndarray) -> tuple[list[float], list[float]]:
    return T[:3, 3].tolist(), np.degrees(rpy_from_matrix(T[:3, :3])).tolist()


def _pair_rules(rig: Rig, pair: Pair) -> list[JointRule | None]:
    """Every follower joint's rule, in the follower's joint order: its ``[pair.map.JOINT]`` or, without one, the
    leader joint of the same name (None: the leader has no such joint, a map ``armctl follow`` refuses)."""
    leader = next(a.arm for a in rig.arms if a.name == pair.leader)
    follower = next(a.arm for a in rig.arms if a.name == pair.follower)
    named = {r.follower: r for r in pair.rules}
    rules: list[JointRule | None] = []
    for joint in follower.joint_names:
        rule = named.get(joint) or JointRule(joint, joint)
        rules.append(rule if rule.leader in leader.joint_names else None)
    return rules


def _pair_grippers(rig: Rig, pair: Pair) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """The leader's and follower's gripper ranges ``(closed, open)`` rad the pair maps onto each other (the
    ``[pair.gripper]`` ones, else each arm's own), or None when either arm has no gripper."""
    leader = next(a.arm for a in rig.arms if a.name == pair.leader).gripper
    follower = next(a.arm for a in rig.arms if a.name == pair.follower).gripper
    if leader is None or follower is None:
        return None
    return (
        pair.leader_gripper or (leader.closed, leader.open),
        pair.follower_gripper or (follower.closed, follower.open),
    )


def _pair_json(rig: Rig, pair: Pair) -> dict[str, object]:
    grippers = _pair_grippers(rig, pair)
    return {
        "name": pair.name,
        "leader": pair.leader,
        "follower": pair.follower,
        "map": {
            joint: None
            if rule is None
            else {
                "leader": rule.leader,
                "sign": rule.sign,
                "scale": rule.scale,
                "offset_deg": math.degrees(rule.offset),
            }
            for joint, rule in zip(_follower_joints(rig, pair), _pair_rules(rig, pair))
        },
        "gripper": None
        if grippers is None
        else {
            "leader_deg": [math.degrees(v) for v in grippers[0]],
            "follower_deg": [math.degrees(v) for v in grippers[1]],
        },
    }


def _follower_joints(rig: Rig, pair: Pair) -> tuple[str, ...]:
    return next(a.arm for a in rig.arms if a.name == pair.follower).joint_names


def _print_pair(rig: Rig, pair: Pair) -> None:
    """One pair: a heading line, a table of the follower's joints (q_f = sign · scale · q_l + offset) and the
    gripper ranges mapped onto each other."""
    named = "" if pair.name == pair.follower else f" {pair.name}"
    print(f"\npair{named}: {pair.leader} → {pair.follower}")
    rows = [
        [joint, "(none: follow refuses this map)", "-", "-", "-"]
        if rule is None
        else [joint, rule.leader, f"{rule.sign:+.0f}", f"{rule.scale:g}", f"{math.degrees(rule.offset):.2f}"]
        for joint, rule in zip(_follower_joints(rig, pair), _pair_rules(rig, pair))
    ]
    print(table(["follower joint", "leader joint", "sign", "scale", "offset [deg]"], rows, align="llrrr"))
    grippers = _pair_grippers(rig, pair)
    if grippers is None:
        print("gripper: not mapped (an arm has none)")
    else:
        (lc, lo), (fc, fo) = (np.degrees(g) for g in grippers)
        print(
            f"gripper [closed, open] [deg]: leader [{lc:.2f}, {lo:.2f}] → follower [{fc:.2f}, {fo:.2f}]"
            + ("" if pair.leader_gripper or pair.follower_gripper else " (the arms' own)")
        )


def run_rig_info(args: argparse.Namespace) -> int:
    rig = load_rig(args.config)
    nodes = [("frame", f.name, "-", f.parent, f.mount) for f in rig.frames]
    nodes += [("arm", a.name, a.arm.name, a.parent, a.mount) for a in rig.arms]
    if args.json:
        print_json(
            {
                "name": rig.name,
                "n": rig.n,
                "joints": list(rig.joint_names),
                "frames": [
                    {"name": f.name, "parent": f.parent, "xyz_m": _xyz_rpy(f.mount)[0], "rpy_deg": _xyz_rpy(f.mount)[1]}
                    for f in rig.frames
                ],
                "arms": [
                    {
                        "name": a.name,
                        "arm": a.arm.name,
                        "file": str(a.file),
                        "n": a.arm.n,
                        "parent": a.parent,
                        "xyz_m": _xyz_rpy(a.mount)[0],
                        "rpy_deg": _xyz_rpy(a.mount)[1],
                    }
                    for a in rig.arms
                ],
                "pairs": [_pair_json(rig, p) for p in rig.pairs],
            }
        )
        return 0
    print(f"{rig.name}: {rig.description}" if rig.description else rig.name)
    print(f"{len(rig.frames)} frames, {len(rig.arms)} arms, {rig.n} joints")
    rows = [
        [kind, name, what, parent, " ".join(f"{v:.3f}" for v in T[:3, 3]), fmt_deg(rpy_from_matrix(T[:3, :3]))]
        for kind, name, what, parent, T in nodes
    ]
    print(table(["kind", "name", "arm", "parent", "xyz [m]", "rpy [deg]"], rows, align="llllrr"))
    for p in rig.pairs:
        _print_pair(rig, p)
    return 0


def _prismatic(rig: Rig) -> np.ndarray:
    """(N_total,) bool: which of the rig's joints are prismatic (their values in mm for people, m in the API)."""
    flags = np.zeros(rig.n, dtype=bool)
    for a in rig.arms:
        flags[rig.slices[a.name]] = a.arm.prismatic
    return flags


def _rig_q(rig: Rig, values: list[float] | None, flag: str) -> np.ndarray:
    if values is None:
        return np.array(rig.home)
    if len(values) != rig.n:
        raise UsageError(f"{flag} needs {rig.n} angles in degrees ({', '.join(rig.joint_names)}), got {len(values)}")
    slides = _prismatic(rig)
    for v, slide, name in zip(values, slides, rig.joint_names):
        if isinstance(v, LengthValue) and not slide:
            raise UsageError(f"{flag}: {name} is revolute: give degrees, not a length ({float(v):g} m)")
    # a prismatic joint: mm bare, m with a unit; the others deg
    q = np.array([float(v) if isinstance(v, LengthValue) else float(v) / 1000.0 for v in values])
    q = np.where(slides, q, np.radians(np.asarray(values, dtype=float)))
    if not np.all(np.isfinite(q)):
        raise UsageError(f"{flag}: angles must be finite numbers")
    return q


def run_rig_fk(args: argparse.Namespace) -> int:
    rig = load_rig(args.config)
    q = _rig_q(rig, args.q, "--q")
    frames = fk_frames(rig, q)
    if args.json:
        print_json(
            {
                name: {"xyz": _xyz_rpy(T)[0], "rpy_deg": _xyz_rpy(T)[1], "matrix": T.tolist()}
                for name, T in frames.items()
            }
        )
        return 0
    rows = [
        [name, " ".join(f"{v:.6f}" for v in T[:3, 3]), fmt_deg(rpy_from_matrix(T[:3, :3]), 3)]
        for name, T in frames.items()
    ]
    print(table(["frame", "xyz [m]", "rpy [deg]"], rows, align="lrr"))
    return 0


def _goals(rig: Rig, specs: list[list[str]]) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """``--goal ARM X Y Z [R P Y]`` (repeatable) → tool goals and task weights by arm name."""
    goals, weights = {}, {}
    for spec in specs:
        if len(spec) not in (4, 7) or spec[0] not in rig.arm_names:
            raise UsageError(
                f"--goal needs ARM X Y Z [R P Y] with ARM one of {', '.join(rig.arm_names)}; got {' '.join(spec)}"
            )
        xyz = [POSITION(v) for v in spec[1:4]]
        rpy = [math.radians(ANGLE(v)) for v in spec[4:7]] or [0.0, 0.0, 0.0]
        goals[spec[0]] = pose(xyz, rpy)
        weights[spec[0]] = np.ones(6) if len(spec) == 7 else np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    return goals, weights


def run_rig_ik(args: argparse.Namespace) -> int:
    rig = load_rig(args.config)
    if not args.goal:
        raise UsageError("a rig needs --goal ARM X Y Z [R P Y] (repeat it for each arm)")
    goals, weights = _goals(rig, args.goal)
    r = solve_rig(rig, goals, q0=_rig_q(rig, args.q0, "--q0"), weights=weights, seed=args.seed)
    if args.json:
        print_json(
            {
                "success": r.success,
                **joints_json(r.q, _prismatic(rig)),
                "joints": list(rig.joint_names),
                "pos_err_m": r.pos_err,
                "rot_err_deg": {k: math.degrees(v) for k, v in r.rot_err.items()},
                "iterations": r.iterations,
                "searches": r.searches,
            }
        )
    else:
        print(f"{'converged' if r.success else 'not reached'} after {r.iterations} iterations, {r.searches} search(es)")
        for rig_arm in rig.arms:
            q_arm, arm = r.q[rig.slices[rig_arm.name]], rig_arm.arm
            if arm.has_prismatic:
                print(
                    f"{rig_arm.name} q: "
                    + " ".join(fmt_joint(v, j.prismatic, ".3f") for v, j in zip(q_arm, arm.joints))
                )
            else:
                print(f"{rig_arm.name} q [deg]: {fmt_deg(q_arm, 3)}")
        for name in goals:
            print(f"{name} error: {r.pos_err[name] * 1000:.4f} mm, {math.degrees(r.rot_err[name]):.4f} deg")
    if not r.success:
        worst = max(goals, key=lambda n: r.pos_err[n])
        print(f"armctl ik: goal not reached: {worst} is {r.pos_err[worst] * 1000:.1f} mm away", file=sys.stderr)
        return 1
    return 0
