"""One commanding client at a time, and the dead-man that drops a client gone silent.

A client takes the lease (a random token) to command; everyone else may watch. The holder proves it is still
there with every request and with heartbeats; silent for longer than ``deadman`` s, it loses the lease — the
server then brakes the arm within the acceleration limits and holds it (:mod:`armctl.remote.control`) — and
the next client may take it. Thread-safe; the clock is injectable so the logic is tested without waiting.
"""

from __future__ import annotations

import secrets
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from armctl.errors import RemoteError

__all__ = ["DEFAULT_DEADMAN", "Lease", "LeaseState"]

DEFAULT_DEADMAN = 0.2  # s of silence after which the commanding client is dropped


@dataclass(frozen=True)
class LeaseState:
    """Who holds the lease (None: nobody) and how long they have been silent (s)."""

    holder: str | None
    silent_for: float


class Lease:
    """The command lease of one served arm; ``deadman`` s of silence ends it; ``clock`` returns seconds."""

    def __init__(self, deadman: float = DEFAULT_DEADMAN, clock: Callable[[], float] = time.monotonic) -> None:
        if not deadman > 0:
            raise ValueError(f"the dead-man time must be positive, got {deadman} s")
        self.deadman = float(deadman)
        self._clock = clock
        self._lock = threading.Lock()
        self._token: str | None = None
        self._holder: str | None = None
        self._seen = 0.0
        self._expired: deque[str] = deque(maxlen=16)  # tokens the dead-man ended, to say so when they return

    def _live(self, now: float) -> bool:
        return self._token is not None and now - self._seen <= self.deadman

    def acquire(self, client: str) -> str:
        """A new token for ``client``; RemoteError (kind ``lease``) while another live client holds it."""
        with self._lock:
            now = self._clock()
            if self._live(now):
                raise RemoteError(f"the arm is commanded by {self._holder!r}; watch, or wait", kind="lease")
            self._token, self._holder, self._seen = secrets.token_hex(16), client, now
            return self._token

    def release(self, token: str | None) -> bool:
        """Give the lease up; False if ``token`` did not hold it."""
        with self._lock:
            if token is not None and token == self._token:
                self._token = self._holder = None
                return True
            return False

    def touch(self, token: str | None) -> bool:
        """The holder is alive (a heartbeat or a request); False (nothing changes) for any other token or a
        lease the dead-man has already ended."""
        with self._lock:
            now = self._clock()
            if token is not None and token == self._token and self._live(now):
                self._seen = now
                return True
            return False

    def check(self, token: str | None) -> None:
        """Touch, or RemoteError (kind ``lease``) saying why ``token`` may not command."""
        with self._lock:
            now = self._clock()
            live = self._live(now)
            if live and token is not None and token == self._token:
                self._seen = now
                return
            if token is not None and (token in self._expired or token == self._token):
                raise RemoteError(
                    f"the lease expired (silent for more than {self.deadman * 1000:.0f} ms): the arm braked and "
                    "holds; take the lease again",
                    kind="lease",
                )
            if live:
                raise RemoteError(f"the arm is commanded by {self._holder!r}; take the lease first", kind="lease")
            raise RemoteError("no lease: take the lease before commanding the arm", kind="lease")

    def expire_if_silent(self) -> str | None:
        """If the holder has been silent longer than the dead-man time, end its lease and return its name."""
        with self._lock:
            if self._token is not None and not self._live(self._clock()):
                holder = self._holder
                self._expired.append(self._token)
                self._token = self._holder = None
                return holder
            return None

    def state(self) -> LeaseState:
        with self._lock:
            silent = self._clock() - self._seen if self._token is not None else 0.0
            return LeaseState(self._holder, silent)
