"""The follow loop: N leader → follower pairs on one clock (ALOHA's bimanual teleoperation is two).

Each tick: read every leader (:meth:`PairLink.sense`), send every follower its smoothed, gated command
(:meth:`PairLink.send`), let one period pass — simulated backends are stepped by ``dt``; when any backend is
real the loop sleeps to its own deadline (a late tick runs at once, never a catch-up burst) — then read every
follower back (:meth:`PairLink.measure`). With real buses (one per arm) each arm's transactions run on a thread
of their own, so that the buses work at the same time: every leader read and the previous tick's follower
read-backs at once, then every command at once; only the I/O runs there, the bookkeeping stays on the loop's
thread. The clock is the loop's: ``t`` s since the start, ticks × ``dt`` when every backend is simulated, else
the wall clock (monotonic).

Endings: the ``duration`` or Ctrl-C (a normal end: every follower brakes to rest and holds, the report says
so); a lost leader (:class:`~armctl.errors.LeaderLost`: every follower brakes and holds, then it is raised
with the report); a follower fault stops that follower only, and once no follower is left running the loop
ends with :class:`~armctl.errors.FollowerFault` (also raised at the end of a run in which one failed).
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field

from armctl.errors import BackendError, FollowerFault, LeaderLost, ParameterError
from armctl.follow.pair import PairLink, PairReport, Phase

__all__ = ["FollowLoop", "FollowReport", "BRAKE_TIMEOUT"]

BRAKE_TIMEOUT = 5.0  # s of loop time to bring every follower to rest


@dataclass
class FollowReport:
    """What a follow run did: ``duration`` s of loop time, ``ticks``, ``late_ticks`` (a real-time tick that
    started after its deadline), ``interrupted`` (ended by Ctrl-C), and one :class:`PairReport` per pair."""

    pairs: list[PairReport] = field(default_factory=list)
    duration: float = 0.0
    ticks: int = 0
    late_ticks: int = 0
    interrupted: bool = False


class FollowLoop:
    """Drives ``pairs`` (:class:`PairLink`, all at the same ``dt``) on one clock."""

    def __init__(self, pairs: Sequence[PairLink]) -> None:
        if not pairs:
            raise ParameterError("follow needs at least one pair")
        dts = {p.dt for p in pairs}
        if len(dts) != 1:
            raise ParameterError(f"every pair must run at the same period, got {sorted(dts)}")
        self.pairs = list(pairs)
        self.dt = dts.pop()
        self.report = FollowReport([p.report for p in pairs])
        self._realtime = any(not (p.leader_simulated and p.follower_simulated) for p in pairs)
        self._deadline: float | None = None
        self._start = time.monotonic()
        self.t = 0.0
        self._pool: ThreadPoolExecutor | None = None
        self._pending: float | None = None  # overlapped loop: the end time of the tick whose read-back is owed

    def run(self, duration: float | None = None, on_tick: Callable[[FollowLoop], None] | None = None) -> FollowReport:
        """Follow for ``duration`` s of loop time (None: until Ctrl-C); ``on_tick`` is called after each tick."""
        gc.collect()
        self._start = time.monotonic()
        gc.freeze()  # what exists now is never scanned again: collections during the loop stay short
        if self._realtime:  # real buses: each arm's transactions on a thread of its own, overlapping
            self._pool = ThreadPoolExecutor(2 * len(self.pairs), thread_name_prefix="follow")
        try:
            while duration is None or self.t < duration - 1e-9:
                if not any(p.active for p in self.pairs):
                    break
                self.tick()
                if on_tick is not None:
                    on_tick(self)
            self._finish_tick()
        except KeyboardInterrupt:
            self.report.interrupted = True
            self.brake()
        except LeaderLost as exc:
            self.brake()
            exc.report = self.report
            raise
        else:
            self.brake()
        finally:
            gc.unfreeze()  # the smoothers (ruckig, C++) must be collectable once the caller drops them
            if self._pool is not None:
                self._pool.shutdown(wait=True)
                self._pool = None
        faults = [p for p in self.pairs if p.fault is not None]
        if faults:
            error = FollowerFault(
                "follower fault: "
                + "; ".join(f"pair {p.name}: follower {p.follower.arm.name} stopped: {p.fault}" for p in faults)
            )
            error.report = self.report
            raise error
        return self.report

    def tick(self) -> None:
        """One period for every active pair."""
        live = [p for p in self.pairs if p.active]
        if self._pool is None:
            for p in live:
                p.sense(self.now)
            for p in live:
                if p.active:
                    p.send()
            self._wait(live)
            self._advance()
            self.report.ticks += 1
            self.report.duration = self.t
            for p in live:
                if p.active:
                    p.measure(self.t)
            return
        # overlapped: the last tick's follower read-backs and this tick's leader reads at once (other buses)
        pending = self._pending
        jobs: list[Callable[[], None]] = [p.read_leader for p in live]
        if pending is not None:
            jobs += [p.read_follower for p in live]
        self._all(jobs)
        if pending is not None:
            for p in live:
                p.take_follower(pending)
        live = [p for p in live if p.active]
        for p in live:
            p.take_leader(self.now)
        self._all([p.send for p in live])
        self._wait(live)
        self._advance()
        self.report.ticks += 1
        self.report.duration = self.t
        self._pending = self.t

    def _finish_tick(self) -> None:
        """Take the follower read-backs the overlapped loop still owes for its last tick."""
        if self._pending is None:
            return
        live = [p for p in self.pairs if p.active]
        self._all([p.read_follower for p in live])
        for p in live:
            p.take_follower(self._pending)
        self._pending = None

    def _all(self, jobs: Sequence[Callable[[], None]]) -> None:
        """Run ``jobs`` on the pool at once; every one has finished when this returns, even on Ctrl-C (nothing
        touches an arm while the loop brakes). The jobs keep their own errors (see PairLink.read_*)."""
        assert self._pool is not None
        futures: list[Future[None]] = [self._pool.submit(job) for job in jobs]
        try:
            wait(futures)
        except KeyboardInterrupt:
            wait(futures)
            raise
        for f in futures:
            f.result()

    def brake(self) -> None:
        """Bring every follower still driven to rest within its limits and hold (at most :data:`BRAKE_TIMEOUT`)."""
        braking = [p for p in self.pairs if p.phase in (Phase.APPROACH, Phase.TRACK)]
        for _ in range(int(BRAKE_TIMEOUT / self.dt)):
            if not braking:
                break
            sent = list(braking)
            braking = [p for p in braking if not p.brake_tick()]
            self._wait(sent)
            self._advance()
            for p in sent:
                p.record_brake(self.t)
        for p in self.pairs:
            if p.phase in (Phase.APPROACH, Phase.TRACK):
                p.phase = Phase.STOPPED
        self.report.duration = self.t

    def now(self) -> float:
        """The loop's clock, s since the start: the wall clock when any backend is real, else ``t``."""
        return time.monotonic() - self._start if self._realtime else self.t

    def _advance(self) -> None:
        self.t = time.monotonic() - self._start if self._realtime else self.t + self.dt

    def _wait(self, pairs: Sequence[PairLink]) -> None:
        """Let one period pass: step every simulated backend; sleep to the deadline when any is real."""
        for p in pairs:
            for backend, simulated in ((p.follower, p.follower_simulated), (p.leader, p.leader_simulated)):
                if simulated:
                    try:
                        backend.wait(self.dt)
                    except BackendError as exc:  # a leader's is seen at its next read
                        if backend is p.follower:
                            p.faulted(exc)
        if not self._realtime:
            return
        now = time.monotonic()
        deadline = now + self.dt if self._deadline is None else self._deadline + self.dt
        if deadline < now:  # late: run at once, and start counting from here (no catch-up burst)
            self.report.late_ticks += 1
            deadline = now
        else:
            time.sleep(deadline - now)
        self._deadline = deadline
