"""SIGTERM and SIGHUP handled like Ctrl-C: what ``systemctl stop``, ``docker stop`` and a closed terminal send.

:func:`stop_signals` installs a handler that raises :class:`Terminated` — a :class:`KeyboardInterrupt` — in the
main thread, where Ctrl-C would raise. Everything that already stops cleanly on Ctrl-C therefore does so on
these too: the :class:`~armctl.motion.controller.Controller` brakes within the limits and holds
(:class:`~armctl.errors.Interrupted`), a recording keeps every sample, an edited file's temporary file is
removed, the teleop terminal is restored. :func:`stopped` gives the one line and the exit code: 128 + the
signal's number (143 for SIGTERM, 129 for SIGHUP), 130 for Ctrl-C.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

from armctl.errors import EXIT_INTERRUPTED

__all__ = ["STOP_SIGNALS", "Terminated", "stop_signal_received", "stop_signals", "stopped"]

#: The signals handled like Ctrl-C, and the word the one line ends with.
STOP_SIGNALS: dict[signal.Signals, str] = {signal.SIGTERM: "terminated", signal.SIGHUP: "hung up"}


#: The ``received`` lists of the :func:`stop_signals` blocks in force, innermost last.
_ACTIVE: list[list[int]] = []


class Terminated(KeyboardInterrupt):
    """A stop signal (``signum``) raised where Ctrl-C would be."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@contextlib.contextmanager
def stop_signals() -> Iterator[list[int]]:
    """Within the block, SIGTERM and SIGHUP raise :class:`Terminated` in the main thread (the first one only: a
    second signal while the arm brakes lets the braking finish). Yields the list of the signals received. A signal
    the parent set to be ignored (``nohup``) stays ignored; the previous handlers are restored on exit. Outside the
    main thread (no signal handlers there) it does nothing."""
    received: list[int] = []
    _ACTIVE.append(received)
    if threading.current_thread() is not threading.main_thread():
        try:
            yield received
        finally:
            _ACTIVE.remove(received)
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        if received:
            return
        received.append(signum)
        raise Terminated(signum)

    previous = {}
    for sig in STOP_SIGNALS:
        if signal.getsignal(sig) is not signal.SIG_IGN:
            previous[sig] = signal.signal(sig, handler)
    try:
        yield received
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
        _ACTIVE.remove(received)


def stop_signal_received() -> int | None:
    """The stop signal (SIGTERM, SIGHUP) received inside the innermost :func:`stop_signals` block, or None."""
    return _ACTIVE[-1][0] if _ACTIVE and _ACTIVE[-1] else None


def stopped(command: str, received: list[int]) -> tuple[str, int]:
    """The one line and exit code of a command stopped by Ctrl-C (``received`` empty) or by a stop signal."""
    if not received:
        return f"armctl {command}: interrupted", EXIT_INTERRUPTED
    signum = signal.Signals(received[0])
    return f"armctl {command}: {STOP_SIGNALS[signum]}", 128 + int(signum)
