"""``armctl warp`` and ``armctl deform``: edit a trajectory file by deforming its tool path, re-solve, write.

Both read a trajectory file, compute its tool path (FK), change the path, re-solve IK sample by sample (no
branch flips), check the result as ``armctl replay`` would (speed and acceleration limits, and a dry run of the
safety gate) and write a new trajectory file — through a temporary file renamed into place, so a failure never
leaves a partial file and an existing output stays as it was. Nothing is written when a sample is unreachable
(exit 1, the samples listed). Human output in mm; ``--json`` prints one object (SI: m, s).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from armctl.cli.common import add_config_argument, add_json_flag, arm_from, print_json
from armctl.cli.numbers import DISPLACEMENT_MM, RATE, Integer, Real
from armctl.errors import UsageError
from armctl.model.arm import Arm

if TYPE_CHECKING:
    from armctl.deform import PlaneFit
    from armctl.edit.notices import EndMove
    from armctl.edit.path_edit import Edit
    from armctl.motion.trajectory import Trajectory


SAMPLE = Integer(0, 10**9)
TIME = Real(-1e9, 1e9, "s")
NEIGHBOURS = Integer(0, 1_000_000)
FALLOFF = Real(-100.0, 100.0)
TAPER = Real(0.01, 100.0)
TWIST = Real(-36000.0, 36000.0, "deg/m")


class _Step(argparse.Action):
    """Appends ``(kind, value)`` to ``namespace.steps``: the deformation steps in command-line order."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        steps = list(getattr(namespace, self.dest, None) or [])
        steps.append((self.const, values))
        setattr(namespace, self.dest, steps)


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("warp", help="drag one sample of a trajectory's tool path; its neighbours follow")
    add_config_argument(p)
    p.add_argument("file", metavar="TRAJ", help="trajectory file (CSV) for this arm")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--sample", type=SAMPLE, metavar="I", help="the sample to drag (0 = the first)")
    where.add_argument("--at", type=TIME, metavar="T", help="drag the sample nearest time T, s")
    p.add_argument(
        "--by",
        nargs=3,
        type=DISPLACEMENT_MM,
        required=True,
        metavar=("DX", "DY", "DZ"),
        help=f"displacement of the dragged sample (base axes): mm, or with a unit (2cm, 0.02m); "
        f"{DISPLACEMENT_MM.describe()}",
    )
    p.add_argument(
        "--neighbours",
        type=NEIGHBOURS,
        default=10,
        metavar="N",
        help=f"samples on each side that follow, with a falloff, {NEIGHBOURS.describe()} (default 10)",
    )
    p.add_argument(
        "--falloff",
        type=FALLOFF,
        default=0.0,
        metavar="K",
        help=f"falloff shape, {FALLOFF.describe()}: 0 (default) smooth, > 0 flatter near the sample, < 0 a sharper peak",
    )
    _add_output_options(p, orientation=False)
    p.set_defaults(run=run_warp)

    p = commands.add_parser("deform", help="deform a trajectory's tool path with lattices, a taper or a twist")
    add_config_argument(p)
    p.add_argument("file", metavar="TRAJ", help="trajectory file (CSV) for this arm")
    p.add_argument(
        "--lattice",
        dest="steps",
        action=_Step,
        const="lattice",
        metavar="FILE.toml",
        help="a deformation file ([lattice] or [grid]); repeat to apply several in order",
    )
    p.add_argument(
        "--taper",
        dest="steps",
        action=_Step,
        const="taper",
        type=TAPER,
        metavar="FACTOR",
        help=f"taper ({TAPER.describe()}) about the vertical axis through the path's centroid: scale 1 at the path's lowest "
        "point to FACTOR at its highest",
    )
    p.add_argument(
        "--twist",
        dest="steps",
        action=_Step,
        const="twist",
        type=TWIST,
        metavar="DEG_PER_M",
        help=f"twist ({TWIST.describe()}) about the vertical axis through the path's centroid, deg per m above its lowest point",
    )
    _add_output_options(p, orientation=True)
    p.set_defaults(run=run_deform, steps=[])


def _add_output_options(p: argparse.ArgumentParser, *, orientation: bool) -> None:
    p.add_argument("-o", "--out", required=True, metavar="OUT.csv", help="trajectory file to write (CSV)")
    if orientation:
        p.add_argument(
            "--orientation",
            choices=("rotate", "keep"),
            default="rotate",
            help="rotate (default): the tool turns with the deformation; keep: as recorded "
            "(no effect on arms with fewer than 6 joints: they are solved position-only)",
        )
    p.add_argument(
        "--retime",
        action="store_true",
        help="slow a result that is too fast for the joint limits instead of refusing it",
    )
    p.add_argument(
        "--rate",
        type=RATE,
        metavar="HZ",
        help=f"control rate it will be replayed at, {RATE.describe()} (default: the file's sample rate)",
    )
    add_json_flag(p)


# ------------------------------------------------------------------------------------------- commands


def _load(args: argparse.Namespace) -> tuple[Arm, Trajectory]:
    from armctl.motion.conditioning import clamp_into_limits
    from armctl.motion.trajectory_file import read_trajectory

    arm = arm_from(args)
    # a measured file a hair beyond a limit is clamped into it; its speeds are judged on the edited result
    trajectory = clamp_into_limits(arm, read_trajectory(args.file, arm), source=args.file).trajectory
    return arm, trajectory


def run_warp(args: argparse.Namespace) -> int:
    from armctl.edit.path_edit import warp_edit

    arm, trajectory = _load(args)
    if args.sample is not None:
        if not 0 <= args.sample < len(trajectory):
            raise UsageError(
                f"--sample must be in 0..{len(trajectory) - 1} ({args.file} has {len(trajectory)} "
                f"samples), got {args.sample}"
            )
        index = args.sample
    else:
        if not (math.isfinite(args.at) and trajectory.t[0] - 1e-9 <= args.at <= trajectory.t[-1] + 1e-9):
            raise UsageError(
                f"--at must be a time within {args.file}'s [{trajectory.t[0]:g}, {trajectory.t[-1]:g}] s, got {args.at}"
            )
        index = int(np.argmin(np.abs(trajectory.t - args.at)))
    delta = np.asarray(args.by, dtype=float)  # m (the flag takes mm, or any length with its unit)
    edit = warp_edit(index, delta, args.neighbours, args.falloff)
    extra = {"sample": index, "sample_t_s": float(trajectory.t[index]), "by_m": delta.tolist()}
    what = (
        f"warping sample {index} (t = {trajectory.t[index]:.3f} s) by "
        f"({', '.join(f'{v * 1000:g}' for v in delta)}) mm, {args.neighbours} neighbours on each side"
    )
    return _finish(args, arm, trajectory, edit, "keep", what, extra)


def run_deform(args: argparse.Namespace) -> int:
    from armctl.edit.deformation_file import load_deformation
    from armctl.edit.path_edit import sequence, taper_edit, twist_edit

    if not args.steps:
        raise UsageError("give at least one --lattice FILE.toml, --taper FACTOR or --twist DEG_PER_M")
    steps: list[Edit] = []
    names: list[str] = []
    for kind, value in args.steps:
        if kind == "lattice":
            steps.append(load_deformation(value))  # every file is checked before the trajectory is touched
            names.append(Path(value).name)
        elif kind == "taper":
            steps.append(taper_edit(value))
            names.append(f"taper {value:g}")
        else:
            steps.append(twist_edit(math.radians(value)))
            names.append(f"twist {value:g} deg/m")
    arm, trajectory = _load(args)
    return _finish(
        args,
        arm,
        trajectory,
        sequence(*steps),
        args.orientation,
        f"deforming by {', '.join(names)}",
        {"steps": names, "orientation": args.orientation},
        steps=(steps, names),
    )


def _finish(
    args: argparse.Namespace,
    arm: Arm,
    trajectory: Trajectory,
    edit: Edit,
    orientation: str,
    what: str,
    extra: dict[str, Any],
    steps: tuple[list[Edit], list[str]] | None = None,
) -> int:
    from armctl.edit.notices import assumed_planes, moved_ends
    from armctl.edit.path_edit import edit_trajectory, tool_poses
    from armctl.motion.trajectory_file import write_trajectory_atomic

    if not args.json:  # what is being done, said before the re-solve, which takes seconds on a long file
        print(what, flush=True)
    planes = () if steps is None else assumed_planes(steps[0], tool_poses(arm, trajectory), trajectory.t, orientation)
    for plane in planes:  # said before the re-solve too: it explains what follows
        _warn(args, _plane_line(steps[1][plane.step] if steps else "", plane.fit))
    # a deformation that does not fit this path (a taper of a flat one...) is a DeformError: bad input, exit 2
    result = edit_trajectory(
        arm,
        trajectory,
        edit,
        orientation=orientation,
        retime=args.retime,
        dt=None if args.rate is None else 1.0 / args.rate,
        source=f"{args.file} (edited)",
    )
    out = write_trajectory_atomic(args.out, arm, result.trajectory)
    new = result.trajectory
    ends = moved_ends(arm, trajectory, result)
    if ends:
        _warn(args, _ends_line(arm, ends))
    if args.json:
        rot = result.max_rotation_residual_rad
        print_json(
            {
                "file": str(out),
                "samples": len(new),
                "duration_s": new.duration,
                "max_change_m": result.max_change_m,
                "max_change_sample": result.max_change_index,
                "max_change_t_s": result.max_change_time,
                "max_residual_m": result.max_residual_m,
                "max_rotation_residual_deg": None if rot is None else math.degrees(rot),
                "retime_factor": result.retime_factor,
                "moved_ends": [
                    {
                        "end": e.end,
                        "sample": e.index,
                        "moved_m": e.moved_m,
                        "joint": e.joint_name,
                        f"joint_change_{arm.joints[e.joint].unit}": e.joint_change * arm.joints[e.joint].to_display,
                    }
                    for e in ends
                ],
                "assumed_planes": [
                    {
                        "step": steps[1][p.step] if steps else "",
                        "shape": p.fit.shape,
                        "length_m": p.fit.length_m,
                        "width_m": p.fit.width_m,
                        "rule": p.fit.rule,
                        "normal": p.fit.normal.tolist(),
                    }
                    for p in planes
                ],
                **extra,
            }
        )
        return 0
    print(
        f"largest change: {result.max_change_m * 1000:.2f} mm at sample {result.max_change_index} "
        f"(t = {result.max_change_time:.3f} s)"
    )
    residual = f"max IK residual: {result.max_residual_m * 1000:.4f} mm"
    if result.max_rotation_residual_rad is not None:
        residual += f", {math.degrees(result.max_rotation_residual_rad):.4f} deg"
    print(residual + ("" if arm.n >= 6 else " (position only: this arm has fewer than 6 joints)"))
    if result.retime_summary:
        print(f"re-timed to keep within the joint limits: {result.retime_summary}")
    print(f"wrote {len(new)} samples ({new.duration:.2f} s) to {out}")
    return 0


def _warn(args: argparse.Namespace, line: str) -> None:
    """One warning line on stderr: ``armctl CMD: warning: ...``."""
    print(f"armctl {args.command}: warning: {line}", file=sys.stderr, flush=True)


def _ends_line(arm: Arm, ends: tuple[EndMove, ...]) -> str:
    """The moved ends in one line: which, by how much (mm), the joint that changes most (deg or mm), what replay
    does."""
    parts = []
    for e in ends:
        joint = arm.joints[e.joint]
        change = f"{e.joint_name} {e.joint_change * joint.to_display:+.2f} {joint.unit}"
        parts.append(f"the {e.end} sample's tool point by {e.moved_m * 1000:.2f} mm ({change})")
    if ends[0].end == "first":
        after = "replay will first approach the moved start"
    else:
        after = "the path now ends elsewhere"
    return f"the edit moves {' and '.join(parts)}: {after}"


def _plane_line(step: str, fit: PlaneFit) -> str:
    """A grid laid on an assumed plane, in one line: why (the path's extents, mm) and what was assumed."""
    n = ", ".join(f"{v:.2f}" for v in fit.normal)
    if fit.shape == "point":
        what = f"the path is nearly a point ({fit.length_m * 1000:.2f} mm long)"
    else:
        what = f"the path is nearly a line ({fit.length_m * 1000:.1f} mm long, {fit.width_m * 1000:.2f} mm across)"
    if fit.rule == "best fit":
        how = "assumed its best-fit plane all the same (which that small spread sets)"
    else:
        how = "assumed the plane through it whose normal is nearest +z"
    return f"{step}: {what}, so its plane is ill-defined; {how}, normal ({n})"
