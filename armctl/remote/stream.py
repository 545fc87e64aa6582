"""Streamed joint targets, played on the arm's clock: a small jitter buffer between the network and the gate.

Targets arrive stamped with the sender's clock. The stream plays them ``delay`` s behind the first one, linearly
interpolated at each control tick, so network jitter smaller than the delay does not reach the arm. A stream
that arrives late is handled as the local controller handles late ticks: the last target holds (the gate brings
the arm to rest at it) and play resumes from there when targets come again — on the same path, later, never
skipping ahead — then catches up by playing at most :data:`~armctl.motion.controller.MAX_CATCH_UP` times as fast,
its rate changing by at most :data:`~armctl.motion.controller.CATCH_UP_RAMP` per tick, the gate keeping every
limit. The buffer is bounded: a sender running ahead of real time is refused, not queued without end.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from numpy.typing import NDArray

from armctl.errors import RemoteError
from armctl.motion.controller import CATCH_UP_RAMP, MAX_CATCH_UP

__all__ = ["DEFAULT_STREAM_DELAY", "TargetStream"]

DEFAULT_STREAM_DELAY = 0.03  # s behind the sender: absorbs this much network jitter
MAX_GAP = 60.0  # s between two targets' stamps; more is a new stream, not a gap


class TargetStream:
    """Targets (n,) rad with gripper angles, played ``delay`` s behind their stamps; ``dt`` is the control
    period (s), ``capacity`` the most targets held."""

    def __init__(self, n: int, *, delay: float = DEFAULT_STREAM_DELAY, dt: float = 0.01, capacity: int = 256) -> None:
        if not delay >= 0 or not dt > 0 or capacity < 2:
            raise ValueError(f"bad stream settings: delay {delay} s, dt {dt} s, capacity {capacity}")
        self.n, self.delay, self.dt, self.capacity = n, float(delay), float(dt), capacity
        self._samples: deque[tuple[float, NDArray[np.float64], float | None]] = deque()
        self._position = 0.0  # the sender's time being played (s)
        self._rate = 1.0
        self._last_now: float | None = None
        self.ended = False

    def __len__(self) -> int:
        return len(self._samples)

    @property
    def last_stamp(self) -> float | None:
        return self._samples[-1][0] if self._samples else None

    def push(self, t: float, q: NDArray[np.float64], gripper: float | None = None) -> None:
        """Add the target ``q`` (n,) rad stamped ``t`` s (sender's clock; strictly after the last)."""
        if self.ended:
            raise RemoteError("the stream has ended; start a new one", kind="bad_request")
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,) or not np.all(np.isfinite(q)):
            raise RemoteError(f"a streamed target has {self.n} finite joint angles", kind="bad_request")
        if self._samples:
            last = self._samples[-1][0]
            if not last < t <= last + MAX_GAP:
                raise RemoteError(
                    f"stream stamp {t:.6f} s must come after the last ({last:.6f} s), by at most {MAX_GAP:g} s",
                    kind="bad_request",
                )
        else:
            self._position = t - self.delay
        if len(self._samples) >= self.capacity:
            raise RemoteError(
                f"the stream is {len(self._samples)} targets ahead of the arm (it runs faster than real time)",
                kind="busy",
            )
        self._samples.append((float(t), q.copy(), gripper))

    def end(self) -> None:
        """No more targets: the stream plays out what it holds, then holds the last."""
        self.ended = True

    @property
    def played_out(self) -> bool:
        """Ended, and the last target reached."""
        return self.ended and (not self._samples or self._position >= self._samples[-1][0])

    def next(self, now: float) -> tuple[NDArray[np.float64], float | None] | None:
        """The target for the control tick at arm time ``now`` s (None before the first push)."""
        if not self._samples:
            return None
        elapsed = 0.0 if self._last_now is None else max(0.0, now - self._last_now)
        self._last_now = now
        last = self._samples[-1][0]
        # keep playing faster while more than the delay is buffered ahead (beyond a tick and one sender
        # period, which the buffer holds right after each target), ramping the rate
        period = last - self._samples[-2][0] if len(self._samples) >= 2 else 0.0
        ahead = last - self._position > self.delay + self.dt + period + 1e-9
        self._rate += min(max((MAX_CATCH_UP if ahead else 1.0) - self._rate, -CATCH_UP_RAMP), CATCH_UP_RAMP)
        self._position = min(self._position + self._rate * elapsed, last)  # late: hold the last, never skip
        while len(self._samples) >= 2 and self._samples[1][0] <= self._position:
            self._samples.popleft()
        t0, q0, g0 = self._samples[0]
        if len(self._samples) == 1 or self._position <= t0:
            return q0.copy(), g0
        t1, q1, g1 = self._samples[1]
        f = (self._position - t0) / (t1 - t0)
        gripper = g0 + f * (g1 - g0) if g0 is not None and g1 is not None else g0
        return q0 + f * (q1 - q0), gripper
