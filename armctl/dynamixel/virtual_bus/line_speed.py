"""The baud rate a client set on the virtual bus's pseudo-terminal, so that the bus answers only at its own.

A pty carries bytes without a bit rate, but the termios speed a client sets on it is stored, and Linux reads it
back through either end (pyserial, and so ``dynamixel_sdk``'s ``PortHandler``, sets every rate it is asked for:
standard ones through ``B<rate>`` constants, others as ``BOTHER`` with the number, both visible as numbers through
``TCGETS2``). The bus compares that with its own rate and ignores what was sent at another one, as a servo that
cannot decode bytes at the wrong rate stays silent (ROBOTIS e-Manual, X-series "Baud Rate": the servo
communicates at the rate its register selects). Where ``TCGETS2`` does not exist, the standard speed constants
are decoded; a speed that cannot be read is taken as matching (no emulation rather than a dead bus).
"""

from __future__ import annotations

import fcntl
import struct
import sys
import termios

__all__ = ["line_speed", "set_line_speed"]

# Linux asm-generic ioctls and struct termios2 (4 tcflag_t, c_line, 19 cc_t, c_ispeed, c_ospeed): as pyserial
_TCGETS2, _TCSETS2, _BOTHER, _CBAUD = 0x802C542A, 0x402C542B, 0o010000, 0o010017
_TERMIOS2 = struct.Struct("4I1B19B2I")
_LINUX = sys.platform.startswith("linux")
_SPEEDS = {getattr(termios, name): int(name[1:]) for name in dir(termios) if name[:1] == "B" and name[1:].isdigit()}


def line_speed(fd: int) -> int | None:
    """The output speed (bit/s) set on the terminal ``fd``, or None when it cannot be read."""
    try:
        if _LINUX:
            return int(_TERMIOS2.unpack(fcntl.ioctl(fd, _TCGETS2, bytes(_TERMIOS2.size)))[-1])
        return _SPEEDS.get(termios.tcgetattr(fd)[5])
    except (OSError, termios.error):
        return None


def set_line_speed(fd: int, rate: int) -> None:
    """Set terminal ``fd``'s input and output speed to ``rate`` bit/s (best effort: a failure leaves it as it was)."""
    try:
        if _LINUX:
            fields = list(_TERMIOS2.unpack(fcntl.ioctl(fd, _TCGETS2, bytes(_TERMIOS2.size))))
            fields[2] = (fields[2] & ~_CBAUD) | _BOTHER  # c_cflag: the speed is the number below
            fields[-2] = fields[-1] = int(rate)
            fcntl.ioctl(fd, _TCSETS2, _TERMIOS2.pack(*fields))
            return
        code = next((c for c, r in _SPEEDS.items() if r == rate), None)
        if code is not None:
            attrs = termios.tcgetattr(fd)
            attrs[4] = attrs[5] = code
            termios.tcsetattr(fd, termios.TCSANOW, attrs)
    except (OSError, termios.error):
        pass
