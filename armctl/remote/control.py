"""The served arm's control loop: one thread owns the backend, its Controller and the one SafetyGate.

Requests from the network become :class:`Job` objects (a jog, a trajectory, the gripper, torque, stop) or
targets of a :class:`~armctl.remote.stream.TargetStream`; the control thread runs them one at a time through the
same :class:`~armctl.motion.controller.Controller` methods the CLI uses (plans checked in full before the first
command, every command through the gate), and between them holds the arm, ticking at the control rate. After
every tick the measured state goes to ``publish``. Stop and the dead-man (the lease holder silent longer than
the lease's dead-man time) end whatever moves: the arm brakes as fast as the acceleration limits allow
(:meth:`Controller.stop`) and holds. Nothing here knows about Zenoh.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.errors import BackendError, PlanningError, RemoteError
from armctl.motion.backend import Backend
from armctl.motion.controller import Controller
from armctl.motion.gate import GatedCommand
from armctl.remote.jobs import RUNNERS
from armctl.remote.lease import Lease
from armctl.remote.requests import StreamTarget
from armctl.remote.stream import DEFAULT_STREAM_DELAY, TargetStream
from armctl.text import fmt_joint, joint_scale
from armctl.transforms import rpy_from_matrix

__all__ = ["STREAM_START_TOLERANCE", "Job", "Replier", "ServedArm", "StateSample", "TickStats"]

# a stream's first target must be this close (rad, every joint; a prismatic joint as many mm as this is degrees,
# Arm.per_radian) to where the arm is commanded: a stream tracks, it does not travel (a trajectory or a jog
# approaches a far pose within the limits)
STREAM_START_TOLERANCE = math.radians(2.0)


@dataclass(frozen=True)
class StateSample:
    """The arm after one tick: wall-clock stamp (ns since the epoch), joints (n,) rad, gripper rad or None,
    tool pose (4, 4), the backend's clock (s), and whether it is moving (commanded velocity non-zero)."""

    stamp_ns: int
    q: NDArray[np.float64]
    gripper: float | None
    pose: NDArray[np.float64]
    t: float
    moving: bool


class Replier(Protocol):
    """Where a job's replies go: ``accepted`` once it starts, then exactly one ``finish``."""

    def accepted(self, body: dict[str, Any]) -> None: ...

    def finish(self, status: str, body: dict[str, Any]) -> None: ...


@dataclass
class Job:
    """One request for the control thread: ``kind`` names it; ``request`` is its decoded body."""

    kind: str  # "jog" | "trajectory" | "gripper" | "torque"
    request: Any
    reply: Replier


@dataclass
class TickStats:
    """What sampling and publishing the state adds to each tick (s): wall-clock time (which a busy machine
    inflates) and the control thread's own CPU time; the first 100 000 ticks are kept."""

    wall: list[float] = field(default_factory=list)
    cpu: list[float] = field(default_factory=list)

    def add(self, wall: float, cpu: float) -> None:
        if len(self.wall) < 100_000:
            self.wall.append(wall)
            self.cpu.append(cpu)


class _Aborted(Exception):
    """Raised from a tick inside a job when a stop or the dead-man ends it."""


class _ServedController(Controller):
    """A Controller whose every tick reports to the served arm (publish, dead-man, abort)."""

    after_tick: Callable[[GatedCommand], None] | None = None

    def tick(self, q_desired: ArrayLike, gripper: float | None = None) -> GatedCommand:
        command = super().tick(q_desired, gripper)
        if self.after_tick is not None:
            self.after_tick(command)
        return command


class ServedArm:
    """Owns ``backend`` (connected) through one Controller; call :meth:`run` in its own thread.

    ``lease`` decides who commands (the caller checks it before :meth:`submit`/:meth:`push_target`; this class
    runs its dead-man); ``publish`` receives every :class:`StateSample`; ``stream_delay`` s is the stream's
    jitter buffer.
    """

    def __init__(
        self,
        backend: Backend,
        lease: Lease,
        publish: Callable[[StateSample], None],
        *,
        rate_hz: float = 100.0,
        margin: float = 0.0,
        speed: float = 1.0,
        stream_delay: float = DEFAULT_STREAM_DELAY,
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.controller = _ServedController(backend, rate_hz=rate_hz, margin=margin, speed=speed)
        self.controller.after_tick = self._after_tick
        self.arm = self.controller.arm
        self.lease = lease
        self._publish = publish
        self._log = log or (lambda line: print(line, file=sys.stderr))
        self.stream_delay = stream_delay
        self.stats = TickStats()
        self._lock = threading.Lock()
        self._job: Job | None = None  # queued or running
        self._running = False  # the control thread has taken self._job
        self._stop_replies: list[Replier] = []  # stop requests to answer once the arm is at rest
        self._stream: TargetStream | None = None
        self._abort: str | None = None  # why the running job must end
        self._brake = False  # a stream must brake to rest
        self._braking = False
        self.limp = False  # torque off: the loop reads and publishes, commands nothing
        self.hold = self.controller.q  # the joints (n,) rad held between motions
        self._commanded = self.controller.q
        self._shutdown = threading.Event()
        self.finished = threading.Event()  # run() has returned (a thread's join() is not trusted after a signal)
        self.fault: BackendError | None = None
        self.latest = self._sample(moving=False)

    # ------------------------------------------------------------------------------ from other threads

    def submit(self, job: Job) -> None:
        """Queue a job (the lease already checked); RemoteError ``busy`` while another runs or waits."""
        with self._lock:
            self._check_serving()
            if self._job is not None:
                raise RemoteError(f"busy: a {self._job.kind} is running; stop it or wait", kind="busy")
            elif self.limp and job.kind != "torque":
                raise RemoteError("torque is off: turn it on before moving the arm", kind="busy")
            self._job = job

    def push_target(self, target: StreamTarget) -> None:
        """Add a streamed target (the lease already checked); RemoteError if it cannot be taken."""
        with self._lock:
            self._check_serving()
            if self._job is not None:
                raise RemoteError(f"busy: a {self._job.kind} is running; stop it or wait", kind="busy")
            if self.limp:
                raise RemoteError("torque is off: turn it on before streaming", kind="busy")
            stream = self._stream
            if target.end:
                if stream is not None:
                    stream.end()
                return
            assert target.q is not None
            if stream is None or stream.ended:
                gap = np.abs(target.q - self._commanded)
                allowed = STREAM_START_TOLERANCE * self.arm.per_radian  # 2 deg; 2 mm on a prismatic joint
                if np.any(gap > allowed):
                    j = int(np.argmax(gap / self.arm.per_radian))
                    slides = self.arm.prismatic[j]
                    raise RemoteError(
                        f"a stream's first target must start where the arm is: {self.arm.joint_names[j]} is "
                        f"{fmt_joint(gap[j], slides, '.1f')} away (at most "
                        f"{allowed[j] * joint_scale(slides):.0f}); "
                        "move there with a trajectory or a jog first",
                        kind="bad_request",
                    )
                stream = TargetStream(self.arm.n, delay=self.stream_delay, dt=self.controller.dt)
                stream.push(target.t, target.q, target.gripper)
                self._stream = stream
                return
            stream.push(target.t, target.q, target.gripper)

    def stop(self, reason: str, reply: Replier | None = None) -> None:
        """End any motion now: the arm brakes within the acceleration limits and holds. ``reply`` is told
        ``accepted`` now and ``done`` (with the measured state) once the arm is at rest."""
        with self._lock:
            self._check_serving()
            self._stop_locked(reason)
            if reply is not None:
                reply.accepted({})
                self._stop_replies.append(reply)

    def shutdown(self) -> None:
        with self._lock:
            self._stop_locked("the server is shutting down")
        self._shutdown.set()

    def status(self) -> dict[str, Any]:
        """What the arm is doing (for the status query)."""
        with self._lock:
            job = self._job.kind if self._job is not None else None
            streaming = self._stream is not None and not self._stream.played_out
            limp = self.limp
        lease = self.lease.state()
        return {
            "busy": job,
            "streaming": streaming,
            "torque": not limp,
            "commanded_by": lease.holder,
            "deadman_s": self.lease.deadman,
            "moving": self.latest.moving,
        }

    def _check_serving(self) -> None:
        if self.fault is not None or self._shutdown.is_set():
            raise RemoteError(f"the arm is not being served: {self.fault or 'shutting down'}", kind="backend")

    def _stop_locked(self, reason: str) -> None:
        if self._stream is not None:
            self._stream = None
            self._brake = True
        if self._job is not None:
            if self._running:
                self._abort = reason
            else:
                self._job.reply.finish("stopped", {"reason": reason, **self._measured()})
                self._job = None

    # ---------------------------------------------------------------------------------- control thread

    def run(self) -> None:
        """The control loop, until :meth:`shutdown` or a backend fault (kept in :attr:`fault`); sets
        :attr:`finished` when it returns."""
        try:
            while not self._shutdown.is_set():
                self.step()
            self._come_to_rest()
        except BackendError as exc:
            self.fault = exc
            self._log(f"armctl serve: backend fault: {exc}")
            with self._lock:
                job, self._job = self._job, None
            if job is not None:
                job.reply.finish("failed", {"kind": "backend", "reason": str(exc)})
        finally:
            self.finished.set()

    def step(self) -> None:
        """One turn of the control loop: a job (run to its end), or one tick of the stream or of holding."""
        with self._lock:
            job = self._job
            self._running = job is not None
            brake, self._brake = self._brake, False
            stream = self._stream
            stops, self._stop_replies = self._stop_replies, []
        if stops:
            self._come_to_rest()
            for reply in stops:
                reply.finish("done", self._measured())
            return
        if job is not None:
            self._run_job(job)
            return
        if self.limp:
            self._limp_tick()
            return
        if brake:
            self._come_to_rest()
            return
        target = stream.next(self.controller.backend.now()) if stream is not None else None
        if target is None:
            self.controller.tick(self.hold)
            return
        q, gripper = target
        self.controller.tick(q, gripper)
        if stream is not None and stream.played_out:
            with self._lock:
                if self._stream is stream:
                    self._stream = None
            self.hold = q

    def _after_tick(self, command: GatedCommand) -> None:
        started, cpu = time.perf_counter(), time.thread_time()
        self._commanded = command.q
        self.latest = self._sample(moving=bool(np.any(self.controller.gate.velocity != 0.0)))
        self._publish(self.latest)
        self.stats.add(time.perf_counter() - started, time.thread_time() - cpu)
        self._check_deadman()
        if self._running and not self._braking and self._abort is not None:
            raise _Aborted(self._abort)

    def _check_deadman(self) -> None:
        holder = self.lease.expire_if_silent()
        if holder is not None:
            self._log(f"armctl serve: dead-man: {holder!r} silent for over {self.lease.deadman * 1000:.0f} ms")
            with self._lock:
                self._stop_locked(f"dead-man: the commanding client {holder!r} went silent")

    def _sample(self, *, moving: bool) -> StateSample:
        q = self.controller.q
        backend = self.controller.backend
        return StateSample(time.time_ns(), q, backend.read_gripper(), self.arm.fk(q), backend.measured_at, moving)

    def _limp_tick(self) -> None:
        """Torque off: no commands; read, publish, wait one period (as Controller.record does)."""
        backend = self.controller.backend
        self.controller.resync()
        self.latest = self._sample(moving=False)
        self._publish(self.latest)
        self._check_deadman()
        backend.wait(self.controller.dt)

    def _come_to_rest(self) -> None:
        """Brake to rest within the acceleration limits (if moving) and hold there."""
        self._braking = True
        try:
            if np.any(self.controller.gate.velocity != 0.0):
                self.controller.stop()
        finally:
            self._braking = False
        last = self.controller.gate.last
        self.hold = self.controller.q if last is None else last

    def _measured(self) -> dict[str, Any]:
        sample = self.latest
        return {
            "q": sample.q.tolist(),
            "gripper": sample.gripper,
            "xyz": sample.pose[:3, 3].tolist(),
            "rpy": rpy_from_matrix(sample.pose[:3, :3]).tolist(),
        }

    def _run_job(self, job: Job) -> None:
        with self._lock:
            self._stream = None
        status, body = "failed", {"kind": "internal", "reason": "the job did not finish"}
        try:
            self._come_to_rest()
            body = RUNNERS[job.kind](self, job)
            status = "done"
        except _Aborted as stop:
            self._come_to_rest()
            status, body = "stopped", {"kind": "stopped", "reason": str(stop)}
        except PlanningError as exc:
            status, body = "refused", {"kind": "planning", "reason": str(exc)}
        except RemoteError as exc:
            status, body = "refused", {"kind": exc.kind, "reason": str(exc)}
        except BackendError:
            raise
        except Exception as exc:  # a bug must not leave the arm moving, nor kill the server silently
            self._log(f"armctl serve: {job.kind} failed: {type(exc).__name__}: {exc}")
            self._come_to_rest()
            body = {"kind": "internal", "reason": f"{type(exc).__name__}: {exc}"}
        finally:
            with self._lock:
                self._running, self._abort, self._job = False, None, None
            if self.fault is None:
                self.hold = self.controller.gate.last if self.controller.gate.last is not None else self.hold
            job.reply.finish(status, {**body, **self._measured()})
