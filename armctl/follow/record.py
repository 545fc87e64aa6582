"""``armctl follow --record FILE``: three trajectory files per pair, each an ordinary armctl trajectory file
(:mod:`armctl.motion.trajectory_file`) that ``armctl replay``/``plot`` and :func:`armctl.read_trajectory` read:

* ``FILE``: the follower's measured joints (and gripper) per tick, on the follower's arm;
* ``FILE`` with ``.leader`` before its suffix (``run.leader.csv``): the leader's joints as read, on the leader's
  arm; a tick without a reading (a retried read) has no row;
* ``FILE`` with ``.command`` (``run.command.csv``): the joints commanded to the follower (what its gate sent).

All three share one clock, ``t`` = s since the follow started, so rows of one tick carry the same ``t``. With
several pairs each pair's files take its name before the suffix: ``run.left.csv``, ``run.left.leader.csv``…
"""

from __future__ import annotations

from pathlib import Path

from numpy.typing import NDArray

from armctl.model.arm import Arm
from armctl.motion.trajectory_file import TrajectoryWriter

__all__ = ["PairRecorder", "record_paths"]


def record_paths(path: str | Path, pair: str | None) -> tuple[Path, Path, Path]:
    """(measured, leader, command) paths for ``path`` and a pair name (None: the only pair)."""
    path = Path(path)
    stem = path.stem if pair is None else f"{path.stem}.{pair}"
    suffix = path.suffix or ".csv"
    measured, leader, command = (path.with_name(f"{stem}{extra}{suffix}") for extra in ("", ".leader", ".command"))
    return measured, leader, command


class PairRecorder:
    """The three live writers of one pair (files created at the first tick, every row flushed)."""

    def __init__(
        self, path: str | Path, leader: Arm, follower: Arm, *, pair: str | None, rate_hz: float, force: bool
    ) -> None:
        measured, lead, command = record_paths(path, pair)
        self.paths = (measured, lead, command)
        self.measured = TrajectoryWriter(measured, follower, rate_hz=rate_hz, with_gripper=True, force=force)
        self.leader = TrajectoryWriter(lead, leader, rate_hz=rate_hz, force=force)
        self.command = TrajectoryWriter(command, follower, rate_hz=rate_hz, force=force)

    def write(
        self,
        t: float,
        leader_q: NDArray | None,
        measured: NDArray,
        gripper: float | None,
        command: NDArray,
    ) -> None:
        """One tick's rows (the leader's only when it was read this tick)."""
        self.measured.write(t, measured, gripper)
        if leader_q is not None:
            self.leader.write(t, leader_q)
        self.command.write(t, command)

    def close(self) -> None:
        for writer in (self.measured, self.leader, self.command):
            writer.close()
