"""``armctl plot CONFIG FILE -o traj.png``: a trajectory file's joint angles over time and its tool path.

``--compare OTHER.csv`` draws a second trajectory with it (e.g. the output of ``armctl warp`` or ``deform``);
``--lattice FILE.toml`` draws a deformation file's control points (a grid is laid around FILE's tool path).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from armctl.cli.common import add_config_argument, arm_from, output_path
from armctl.errors import MissingDependencyError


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
    from armctl.motion.trajectory_file import read_trajectory

    arm = arm_from(args)
    output_path(args.out, "-o")
    trajectory = read_trajectory(args.file, arm)
    compare = read_trajectory(args.compare, arm) if args.compare else None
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

    title = f"{arm.name}: {args.file}" + (f" vs {args.compare}" if compare is not None else "")
    labels = (Path(args.file).name, Path(args.compare).name if args.compare else "compared")
    print(plot_trajectory(arm, trajectory, args.out, title=title, compare=compare, labels=labels, nets=nets))
    return 0
