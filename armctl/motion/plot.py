"""Plots of a trajectory: joint angles over time, and the tool path in 3-D (matplotlib, the ``plot`` extra)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from armctl.text import joint_scale

if TYPE_CHECKING:
    from armctl.model.arm import Arm
    from armctl.motion.trajectory import Trajectory

__all__ = ["ReplayMarks", "plot_trajectory"]


@dataclass(frozen=True)
class ReplayMarks:
    """What replay would do to the plotted file, to be marked on it: ``outside`` — (sample index, joint index)
    pairs beyond a limit (replay clamps them, or refuses the file when ``refusal`` says so); ``slowed`` — the
    stretches (start, end) s replay re-times; ``note``: one line saying it all (the conditioning summary, or why
    replay refuses the file)."""

    outside: Sequence[tuple[int, int]] = ()
    slowed: Sequence[tuple[float, float]] = ()
    note: str = ""
    refusal: bool = False


def plot_trajectory(
    arm: Arm,
    trajectory: Trajectory,
    path: str | Path,
    *,
    title: str | None = None,
    compare: Trajectory | None = None,
    labels: tuple[str, str] = ("path", "compared"),
    nets: Sequence[tuple[NDArray[np.float64], NDArray[np.float64]]] = (),
    marks: ReplayMarks | None = None,
) -> Path:
    """Write a PNG with the joint angles (deg; prismatic joints in mm on an axis of their own) against time (s) and the tool path (mm) in 3-D; returns its path.

    ``compare``: a second trajectory of the same arm (e.g. an edited copy), drawn with it: its joints dashed,
    its tool path in a second colour; ``labels`` name the two. ``nets``: control nets ``(rest, moved)``, each
    (a, b, c, 3) m (a lattice's or grid's control points), drawn in the 3-D panel: rest dotted, moved solid.
    ``marks``: what replay would change or refuse (:class:`ReplayMarks`): samples beyond a limit as red crosses,
    re-timed stretches shaded, the note under the title (red for a refusal).
    """
    import matplotlib

    matplotlib.use("Agg")  # files only, never a window
    import matplotlib.pyplot as plt

    path = Path(path)
    tool = arm.fk(trajectory.q)[:, :3, 3] * 1000.0
    other = None if compare is None else arm.fk(compare.q)[:, :3, 3] * 1000.0
    fig = plt.figure(figsize=(12, 5), dpi=100)
    ax = fig.add_subplot(1, 2, 1)
    gripper = trajectory.gripper is not None and arm.gripper is not None
    angles = not arm.prismatic.all() or gripper  # anything in degrees: a revolute joint, the gripper
    # the panel's own y axis is in deg; prismatic joints get a mm axis of their own (the right one, or the only one)
    axes = {False: ax, True: (ax.twinx() if angles else ax) if arm.has_prismatic else ax}
    colours = iter(plt.rcParams["axes.prop_cycle"].by_key()["color"] * (arm.n + 1))
    for j, name in enumerate(arm.joint_names):
        on, slides = axes[bool(arm.prismatic[j])], bool(arm.prismatic[j])
        scale = joint_scale(slides)
        (line,) = on.plot(trajectory.t, trajectory.q[:, j] * scale, label=name, color=next(colours))
        if compare is not None:
            on.plot(compare.t, compare.q[:, j] * scale, "--", color=line.get_color())
    if gripper:
        assert trajectory.gripper is not None and arm.gripper is not None
        ax.plot(trajectory.t, np.degrees(trajectory.gripper), ":", label=arm.gripper.name, color=next(colours))
    if marks is not None:
        _draw_marks(axes, arm, trajectory, marks)
    ax.set_xlabel("time [s]")
    dashed = f" (dashed: {labels[1]})" if compare is not None else ""
    if angles:
        ax.set_ylabel("joint angle [deg]" + dashed)
    if arm.has_prismatic:
        axes[True].set_ylabel("joint position [mm]" + ("" if angles else dashed))
    ax.grid(True, alpha=0.3)
    if axes[True] is ax:
        ax.legend(fontsize="small", loc="best")
    else:  # one legend for both axes
        handles, names = ax.get_legend_handles_labels()
        more, more_names = axes[True].get_legend_handles_labels()
        axes[True].legend(handles + more, names + more_names, fontsize="small", loc="best")
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    ax3.plot(
        tool[:, 0],
        tool[:, 1],
        tool[:, 2],
        color="tab:orange",
        linewidth=2,
        label=labels[0] if compare is not None else None,
    )
    if other is not None:
        ax3.plot(other[:, 0], other[:, 1], other[:, 2], color="tab:blue", linewidth=2, label=labels[1])
    extent = [tool] + ([other] if other is not None else [])
    for n, (rest, moved) in enumerate(nets):
        _draw_net(ax3, np.asarray(rest) * 1000.0, ":", "0.6", None)
        _draw_net(ax3, np.asarray(moved) * 1000.0, "-", "tab:purple", "control points" if n == 0 else None)
        extent.append(np.asarray(moved).reshape(-1, 3) * 1000.0)
    ax3.scatter(*tool[0], color="tab:green", label="start")
    ax3.scatter(*tool[-1], color="tab:red", label="end")
    ax3.set_xlabel("x [mm]")
    ax3.set_ylabel("y [mm]")
    ax3.set_zlabel("z [mm]")
    ax3.legend(fontsize="small")
    every = np.vstack(extent)
    span = max(float(np.ptp(every, axis=0).max()), 1.0) / 2
    centre = (every.max(axis=0) + every.min(axis=0)) / 2
    for setter, c in zip((ax3.set_xlim, ax3.set_ylim, ax3.set_zlim), centre):
        setter(c - span, c + span)  # equal scale on every axis: a straight line looks straight
    heading = title or f"{arm.name}: {len(trajectory)} samples, {trajectory.duration:.2f} s"
    if marks is not None and marks.note:
        prefix = "replay would refuse it: " if marks.refusal else "replay: "
        fig.text(
            0.5,
            0.005,
            prefix + marks.note,
            ha="center",
            va="bottom",
            fontsize="small",
            color="tab:red" if marks.refusal else "0.3",
            wrap=True,
        )
    fig.suptitle(heading)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _draw_marks(axes: dict[bool, Any], arm: Arm, trajectory: Trajectory, marks: ReplayMarks) -> None:
    """Replay's changes on the joint panel (``axes``: its deg axis at False, its mm axis at True): shaded
    re-timed stretches, red crosses on samples beyond a limit (on the axis of that joint's unit)."""
    for n, (start, end) in enumerate(marks.slowed):
        axes[False].axvspan(start, end, color="tab:orange", alpha=0.15, label="re-timed" if n == 0 else None)
    if marks.outside:
        i, j = np.asarray(marks.outside, dtype=int).T
        label: str | None = "beyond a limit" + (" (refused)" if marks.refusal else " (clamped)")
        for slides in (False, True):
            pick = arm.prismatic[j] == slides
            if pick.any():
                y = trajectory.q[i[pick], j[pick]] * joint_scale(slides)
                axes[slides].plot(trajectory.t[i[pick]], y, "x", color="tab:red", markersize=5, label=label)
                label = None


def _draw_net(ax: object, P: NDArray[np.float64], style: str, color: str, label: str | None) -> None:
    """A control net (a, b, c, 3) mm: its points, and the lines joining neighbours along each index."""
    for axis in range(3):
        lines = np.moveaxis(P, axis, 2).reshape(-1, P.shape[axis], 3)
        if lines.shape[1] < 2:
            continue
        for line in lines:
            ax.plot(line[:, 0], line[:, 1], line[:, 2], style, color=color, linewidth=0.8)  # type: ignore[attr-defined]
    flat = P.reshape(-1, 3)
    ax.scatter(flat[:, 0], flat[:, 1], flat[:, 2], color=color, s=8, label=label)  # type: ignore[attr-defined]
