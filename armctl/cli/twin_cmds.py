"""``armctl twin export`` and ``armctl render``: the MuJoCo twin's files and pictures."""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from armctl.cli.common import add_config_argument, arm_from, joint_values, output_path
from armctl.cli.numbers import JOINT_ANGLE, JOINT_VALUE, Integer, LengthValue
from armctl.errors import UsageError

if TYPE_CHECKING:
    from armctl.rig.tree import Rig

PIXELS = Integer(16, 8192, "pixels")


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("twin", help="the MuJoCo twin: export its model and scene to sim/")
    twin = p.add_subparsers(dest="twin_command", metavar="ACTION", required=True)
    e = twin.add_parser(
        "export",
        help="write sim/<stem>/<stem>.xml and sim/<stem>/scene.xml, <stem> the config file's name "
        "(a rig file: one self-contained sim/<stem>/scene.xml)",
    )
    add_config_argument(e)
    e.add_argument("--sim-root", default="sim", metavar="DIR", help="folder of the scenes (default ./sim)")
    e.set_defaults(run=run_export)

    p = commands.add_parser("render", help="an offscreen picture (PNG) of the arm, or of a rig's scene, in a pose")
    add_config_argument(p)
    p.add_argument(
        "--q",
        nargs="+",
        type=JOINT_VALUE,
        metavar="DEG",
        help=f"joint angles, {JOINT_VALUE.describe()}, one per joint (a rig: all its joints in order; default: home)",
    )
    p.add_argument(
        "--gripper",
        type=JOINT_ANGLE,
        metavar="DEG",
        help="gripper servo angle in degrees, a rig: every gripper's (default: open)",
    )
    p.add_argument(
        "--camera",
        default="overview",
        metavar="NAME",
        help="the camera: overview (default), or a rig's fixed frame, looking along its +z axis",
    )
    p.add_argument("-o", "--out", default="pose.png", metavar="FILE", help="PNG to write (default pose.png)")
    p.add_argument(
        "--size",
        nargs=2,
        type=PIXELS,
        default=(640, 480),
        metavar=("W", "H"),
        help=f"{PIXELS.describe()} (default 640 480)",
    )
    p.set_defaults(run=run_render)


def run_export(args: argparse.Namespace) -> int:
    from armctl.rig.rig_file import is_rig_file

    if is_rig_file(args.config):  # a rig: one self-contained scene.xml, validated in full before it is written
        from armctl.twin.rig_scene import export_rig

        paths = export_rig(args.config, sim_root=args.sim_root)
    else:
        from armctl.twin.mjcf import export_twin

        arm_from(args)  # validate first: a malformed config is a config error, not a half-written scene
        paths = export_twin(args.config, sim_root=args.sim_root)
    for path in paths:
        print(path)
    return 0


def run_render(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen on machines without a display
    from armctl.rig.rig_file import is_rig_file, load_rig

    width, height = args.size
    gripper = None if args.gripper is None else math.radians(args.gripper)
    if is_rig_file(args.config):
        rig = load_rig(args.config)
        q = _rig_angles(rig, args.q)
        output_path(args.out, "-o")
        from armctl.twin.render import render_rig

        _offscreen(
            lambda: render_rig(rig, q, args.out, width=width, height=height, gripper=gripper, camera=args.camera)
        )
    else:
        arm = arm_from(args)
        q = joint_values(arm, args.q, "--q")  # deg, mm for a prismatic joint, as go --q
        if not arm.within_limits(q):
            raise UsageError("--q is outside the joint limits (see armctl info)")
        output_path(args.out, "-o")
        from armctl.twin.render import render

        _offscreen(lambda: render(arm, q, args.out, width=width, height=height, gripper=gripper, camera=args.camera))
    print(args.out)
    return 0


def _rig_angles(rig: Rig, values: list[float] | None) -> NDArray[np.float64]:
    """``--q`` for a rig: all its joints, each in its own unit (deg, mm for a prismatic joint, or a length with a
    unit: ``250mm``) → SI (N_total,), inside the limits; None → the rig's home."""
    if values is None:
        return np.array(rig.home)
    joints = [joint for rig_arm in rig.arms for joint in rig_arm.arm.joints]
    if len(values) != rig.n:
        if any(joint.prismatic for joint in joints):
            units = ", ".join(f"{name} [{joint.unit}]" for name, joint in zip(rig.joint_names, joints))
            raise UsageError(f"--q needs {rig.n} values ({units}), got {len(values)}")
        raise UsageError(f"--q needs {rig.n} angles in degrees ({', '.join(rig.joint_names)}), got {len(values)}")
    q = np.empty(rig.n)
    for i, (name, v, joint) in enumerate(zip(rig.joint_names, values, joints)):
        if isinstance(v, LengthValue) and not joint.prismatic:
            raise UsageError(f"--q: {name} is revolute: give degrees, not a length ({float(v):g} m)")
        if isinstance(v, LengthValue):
            q[i] = float(v)
        else:
            q[i] = float(v) / joint.to_display if joint.prismatic else math.radians(v)
    if not np.all(np.isfinite(q)):
        raise UsageError("--q: angles must be finite numbers")
    if not rig.within_limits(q):
        bad = [name for name, v, lo, hi in zip(rig.joint_names, q, rig.lower, rig.upper) if not lo <= v <= hi]
        more = f" and {len(bad) - 1} more" if len(bad) > 1 else ""
        raise UsageError(f"--q is outside the joint limits at {bad[0]}{more} (see armctl info)")
    return q


def _offscreen(draw: Callable[[], object]) -> None:
    """Draw the picture; an OpenGL failure becomes one line saying what to set."""
    from armctl.errors import ArmctlError, BackendError

    try:
        draw()
    except ArmctlError:
        raise
    except Exception as exc:  # no OpenGL context on this machine: say so in one line
        raise BackendError(
            f"cannot render offscreen ({type(exc).__name__}: {exc}); set MUJOCO_GL=egl or osmesa"
        ) from None
