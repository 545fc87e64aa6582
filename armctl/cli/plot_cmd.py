"""``armctl plot CONFIG FILE -o traj.png``: a trajectory file's joint angles over time and its tool path.

``--compare OTHER.csv`` draws a second trajectory with it (e.g. the output of ``armctl warp`` or ``deform``);
``--lattice FILE.toml`` draws a deformation file's control points (a grid is laid around FILE's tool path).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from armctl.cli.common import add_config_argument, arm_from, output_path
from armctl.errors import MissingDependencyError

if TYPE_CHECKING:
    from armctl.model.arm import Arm
    from armctl.motion.plot import ReplayMarks
    from armctl.motion.trajectory import Trajectory


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("plot", help="plot a trajectory file: joint angles over time and the tool path in 3-D")
    add_config_argument(p)
    p.add_argument("file", metavar="FILE", help="trajectory file (CSV)")
    p.add_argument("-o", "--out", default="traj.png", metavar="PNG", help="picture to write (default traj.png)")
    p.add_argument(
        "--compare",
        metavar="OTHER.csv",
        help="a second trajectory file to draw with it (its joints dashed), e.g. a warped copy",
    )
    p.add_argument(
        "--lattice",
        action="append",
        default=[],
        metavar="FILE.toml",
        help="draw a deformation file's control points (repeatable)",
    )
    p.set_defaults(run=run_plot)


def run_plot(args: argparse.Namespace) -> int:
    import math

    from armctl.motion.trajectory_file import read_trajectory

    arm = arm_from(args)
    output_path(args.out, "-o")
    trajectory = read_trajectory(args.file, arm, limit_tolerance=math.inf)  # any readable file is drawn
    compare = read_trajectory(args.compare, arm, limit_tolerance=math.inf) if args.compare else None
    nets = []
    if args.lattice:
        from armctl.edit.deformation_file import load_deformation

        points = arm.fk(trajectory.q)[:, :3, 3]
        for name in args.lattice:
            nets.extend(load_deformation(name).control_nets(points))
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise MissingDependencyError("plotting needs matplotlib: pip install 'armctl[plot]'") from None
    from armctl.motion.plot import plot_trajectory

    marks = _replay_marks(arm, trajectory, args.file)
    title = f"{arm.name}: {args.file}" + (f" vs {args.compare}" if compare is not None else "")
    labels = (Path(args.file).name, Path(args.compare).name if args.compare else "compared")
    written = plot_trajectory(
        arm, trajectory, args.out, title=title, compare=compare, labels=labels, nets=nets, marks=marks
    )
    print(written)
    if marks.note:
        print(f"{args.file}: " + ("replay would refuse it: " if marks.refusal else "replay: ") + marks.note)
    return 0


def _replay_marks(arm: Arm, trajectory: Trajectory, source: str) -> ReplayMarks:
    """What replay (default flags) would change in ``trajectory`` or why it would refuse it, to mark on the plot."""
    import numpy as np

    from armctl.errors import TrajectoryError
    from armctl.motion.conditioning import condition
    from armctl.motion.plot import ReplayMarks
    from armctl.motion.trajectory_file import LIMIT_TOLERANCE
    from armctl.text import fmt_joint, fmt_joint_range

    outside = [(int(i), int(j)) for i, j in np.argwhere((trajectory.q < arm.lower) | (trajectory.q > arm.upper))]
    slack = LIMIT_TOLERANCE * arm.per_radian  # as the reader's: 2 deg, 2 mm on a prismatic joint
    beyond = (trajectory.q < arm.lower - slack) | (trajectory.q > arm.upper + slack)
    if np.any(beyond):
        i, j = map(int, np.argwhere(beyond)[0])
        note = (
            f"{arm.joint_names[j]} = {fmt_joint(trajectory.q[i, j], arm.prismatic[j])} at t = {trajectory.t[i]:.2f} s "
            f"is beyond its limits {fmt_joint_range(arm.lower[j], arm.upper[j], arm.prismatic[j])}"
        )
        return ReplayMarks(outside, (), note, refusal=True)
    try:
        conditioned = condition(arm, trajectory, source=source)
    except TrajectoryError as exc:
        return ReplayMarks(outside, (), str(exc).removeprefix(f"{source}: "), refusal=True)
    slowed = () if conditioned.retiming is None else tuple((r.start, r.end) for r in conditioned.retiming.slowed)
    return ReplayMarks(outside, slowed, conditioned.summary())
