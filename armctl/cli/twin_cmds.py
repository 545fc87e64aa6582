"""``armctl twin export`` and ``armctl render``: the MuJoCo twin's files and pictures."""

from __future__ import annotations

import argparse
import math
import os

from armctl.cli.common import add_config_argument, arm_from, joint_angles_deg, output_path
from armctl.cli.numbers import JOINT_ANGLE, Integer
from armctl.errors import UsageError

PIXELS = Integer(16, 8192, "pixels")


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("twin", help="the MuJoCo twin: export its model and scene to sim/")
    twin = p.add_subparsers(dest="twin_command", metavar="ACTION", required=True)
    e = twin.add_parser(
        "export", help="write sim/<stem>/<stem>.xml and sim/<stem>/scene.xml, <stem> the config file's name"
    )
    add_config_argument(e)
    e.add_argument("--sim-root", default="sim", metavar="DIR", help="folder of the scenes (default ./sim)")
    e.set_defaults(run=run_export)

    p = commands.add_parser("render", help="an offscreen picture (PNG) of the arm in a pose")
    add_config_argument(p)
    p.add_argument(
        "--q",
        nargs="+",
        type=JOINT_ANGLE,
        metavar="DEG",
        help=f"joint angles, {JOINT_ANGLE.describe()} (default: home)",
    )
    p.add_argument("--gripper", type=JOINT_ANGLE, metavar="DEG", help="gripper servo angle in degrees (default: open)")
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
    from armctl.twin.mjcf import export_twin

    arm_from(args)  # validate first: a malformed config is a config error, not a half-written scene
    for path in export_twin(args.config, sim_root=args.sim_root):
        print(path)
    return 0


def run_render(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen on machines without a display
    arm = arm_from(args)
    q = joint_angles_deg(arm, args.q, "--q")
    if not arm.within_limits(q):
        raise UsageError("--q is outside the joint limits (see armctl info)")
    width, height = args.size
    output_path(args.out, "-o")
    from armctl.errors import BackendError
    from armctl.twin.render import render

    gripper = None if args.gripper is None else math.radians(args.gripper)
    try:
        render(arm, q, args.out, width=width, height=height, gripper=gripper)
    except BackendError:
        raise
    except Exception as exc:  # no OpenGL context on this machine: say so in one line
        raise BackendError(
            f"cannot render offscreen ({type(exc).__name__}: {exc}); set MUJOCO_GL=egl or osmesa"
        ) from None
    print(args.out)
    return 0
