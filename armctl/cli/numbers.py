"""Numbers on the command line: argparse ``type=`` checks every command shares, so a flag's value is refused at
parse time (exit 2, one line naming the flag, the unit and the range) before anything loads, plans or connects.

* :class:`Real` — a finite float within a stated range and unit (``--rate`` 1–1000 Hz, ``--speed``…).
* :class:`Integer` — an integer within a range (``--id`` 0–252, ``--neighbours``…).
* :class:`Length` — a length: a bare number in the flag's documented unit (m for positions, mm for ``warp
  --by``), or any number with an explicit unit, ``20mm``, ``2cm``, ``0.02m`` (the suffix always wins);
  returned in metres (SI).
* :class:`BaudRate` — one of the standard Dynamixel baud rates.
* :class:`JointValue` — a joint position: a bare number in the joint's own unit (deg, or mm for a prismatic
  joint), or a length with a unit (``250mm``, ``0.25m``), returned as a :class:`LengthValue` (m) for the command
  to accept on a prismatic joint only.

Each check carries its bounds (``lo``, ``hi``) so that the tests can walk the parser and try every numeric option
with hostile values (NaN, ±inf, 0, −1, 1e-300, 1e308).
"""

from __future__ import annotations

import argparse
import math
import re
from dataclasses import dataclass

from armctl.dynamixel.control_table_data import BAUD_RATES

__all__ = [
    "Real",
    "Integer",
    "Length",
    "BaudRate",
    "JointValue",
    "LengthValue",
    "JOINT_VALUE",
    "RATE",
    "SPEED",
    "PLAYBACK_SPEED",
    "MARGIN",
    "ANGLE",
    "JOINT_ANGLE",
    "POSITION",
    "DISPLACEMENT",
    "DISPLACEMENT_MM",
    "SERVO_ID",
    "SEED",
    "BAUD",
    "JOG_DURATION",
    "RECORD_DURATION",
    "LENGTH_UNITS",
    "MAX_LENGTH_M",
]

#: Units a length may be given in, and their size in metres.
LENGTH_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
#: No arm armctl drives reaches farther than this (m): a position or displacement beyond it is a typo.
MAX_LENGTH_M = 10.0
_QUOTE = 40  # characters of the user's text quoted back in an error
_NUMBER = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_LENGTH = re.compile(rf"\s*({_NUMBER})\s*({'|'.join(LENGTH_UNITS)})?\s*")


def _quoted(text: str) -> str:
    return repr(text if len(text) <= _QUOTE else text[:_QUOTE] + "…")


def _fmt(value: float) -> str:
    return f"{value:g}"


@dataclass(frozen=True)
class Real:
    """A finite float in ``[lo, hi]`` (``lo_open``/``hi_open``: the bound itself excluded), in ``unit``."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    hi_open: bool = False

    @property
    def __name__(self) -> str:  # what argparse calls the type in its own messages
        return "number"

    def describe(self) -> str:
        """The range as the help and the errors say it, e.g. ``1 to 1000 Hz`` or ``> 0 and ≤ 1``."""
        unit = f" {self.unit}" if self.unit else ""
        if self.lo_open or self.hi_open:
            left = f"> {_fmt(self.lo)}" if self.lo_open else f"≥ {_fmt(self.lo)}"
            right = f"< {_fmt(self.hi)}" if self.hi_open else f"≤ {_fmt(self.hi)}"
            return f"{left} and {right}{unit}"
        return f"{_fmt(self.lo)} to {_fmt(self.hi)}{unit}"

    def accepts(self, value: float) -> bool:
        """Whether ``value`` (in ``unit``) is within the range (NaN never is)."""
        above = value > self.lo if self.lo_open else value >= self.lo
        below = value < self.hi if self.hi_open else value <= self.hi
        return math.isfinite(value) and above and below

    def __call__(self, text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {_quoted(text)}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be a finite number ({self.describe()}), got {_quoted(text)}")
        if not self.accepts(value):
            raise argparse.ArgumentTypeError(f"must be {self.describe()}, got {_quoted(text)}")
        return value


@dataclass(frozen=True)
class Integer:
    """An integer in ``[lo, hi]`` (``unit`` for the messages)."""

    lo: int
    hi: int
    unit: str = ""

    @property
    def __name__(self) -> str:
        return "integer"

    def describe(self) -> str:
        return f"an integer {self.lo} to {self.hi}" + (f" {self.unit}" if self.unit else "")

    def __call__(self, text: str) -> int:
        stripped = text.strip()
        if not re.fullmatch(r"[-+]?\d{1,30}", stripped):
            raise argparse.ArgumentTypeError(f"must be {self.describe()}, got {_quoted(text)}")
        value = int(stripped)
        if not self.lo <= value <= self.hi:
            raise argparse.ArgumentTypeError(f"must be {self.describe()}, got {_quoted(text)}")
        return value


@dataclass(frozen=True)
class Length:
    """A length, returned in metres: a bare number is in ``bare`` (``"m"`` or ``"mm"``: the flag's documented
    unit), a suffixed one (``20mm``, ``2cm``, ``0.3m``) in its own unit; ``|value| ≤ max_m`` (``signed=False``:
    ≥ 0)."""

    bare: str = "m"
    max_m: float = MAX_LENGTH_M
    signed: bool = True

    @property
    def __name__(self) -> str:
        return "length"

    @property
    def lo(self) -> float:
        return -self.max_m if self.signed else 0.0

    @property
    def hi(self) -> float:
        return self.max_m

    def describe(self) -> str:
        scale = LENGTH_UNITS[self.bare]
        bound = f"{_fmt(self.max_m / scale)} {self.bare}"
        return f"{'±' if self.signed else '0 to '}{bound}"

    def __call__(self, text: str) -> float:
        match = _LENGTH.fullmatch(text)
        if match is None and text.strip().lower().lstrip("+-") in ("nan", "inf", "infinity"):
            raise argparse.ArgumentTypeError(f"must be a finite length within {self.describe()}, got {_quoted(text)}")
        if match is None:
            raise argparse.ArgumentTypeError(
                f"expected a length (a number in {self.bare}, or with a unit: 20mm, 2cm, 0.02m), got {_quoted(text)}"
            )
        number, unit = float(match.group(1)), match.group(2) or self.bare
        metres = number * LENGTH_UNITS[unit]
        if not math.isfinite(metres) or not self.lo <= metres <= self.hi:
            raise argparse.ArgumentTypeError(f"must be within {self.describe()}, got {_quoted(text)}")
        return metres


@dataclass(frozen=True)
class BaudRate:
    """One of the standard Dynamixel baud rates (the values an X-series Baud Rate register selects), bps."""

    rates: tuple[int, ...] = tuple(sorted(BAUD_RATES.values()))

    @property
    def __name__(self) -> str:
        return "baud rate"

    @property
    def lo(self) -> int:
        return self.rates[0]

    @property
    def hi(self) -> int:
        return self.rates[-1]

    def describe(self) -> str:
        return "a standard Dynamixel baud rate (" + ", ".join(map(str, self.rates)) + " bps)"

    def __call__(self, text: str) -> int:
        stripped = text.strip()
        if not re.fullmatch(r"\d{1,12}", stripped) or int(stripped) not in self.rates:
            raise argparse.ArgumentTypeError(f"must be {self.describe()}, got {_quoted(text)}")
        return int(stripped)


class LengthValue(float):
    """A joint value typed with a length unit, in metres (a bare number is a plain float)."""


@dataclass(frozen=True)
class JointValue(Real):
    """A joint position for ``fk``/``ik``: a bare number in ``[lo, hi]`` of the joint's own unit (deg, or mm for a
    prismatic joint: the command converts), or a length with a unit within ±``max_m``, returned as a
    :class:`LengthValue` in m (the command refuses it on a revolute joint)."""

    max_m: float = MAX_LENGTH_M

    def __call__(self, text: str) -> float:
        match = _LENGTH.fullmatch(text)
        if match is None or match.group(2) is None:
            return super().__call__(text)
        metres = float(match.group(1)) * LENGTH_UNITS[match.group(2)]
        if not (math.isfinite(metres) and abs(metres) <= self.max_m):
            raise argparse.ArgumentTypeError(f"must be a length within ±{_fmt(self.max_m)} m, got {_quoted(text)}")
        return LengthValue(metres)


# The checks the commands share. A new numeric flag picks one of these (or states its own range).
RATE = Real(1.0, 1000.0, "Hz")  # the gate's step guarantees assume the servos interpolate between ticks
SPEED = Real(0.01, 1.0)
PLAYBACK_SPEED = Real(0.01, 10.0)
MARGIN = Real(0.0, 90.0, "deg")  # also checked against each joint's range by the gate's own rule
ANGLE = Real(-360.0, 360.0, "deg")  # an orientation or a relative turn
JOINT_ANGLE = Real(-3600.0, 3600.0, "deg")  # ten turns: beyond any joint's range, short of absurd
# fk/ik --q: deg, or mm for a prismatic joint (as its limits in the file), or a length with a unit
JOINT_VALUE = JointValue(-3600.0, 3600.0, "deg (mm for a prismatic joint; or a length: 250mm)")
POSITION = Length("m")
DISPLACEMENT = Length("m")
DISPLACEMENT_MM = Length("mm")
SERVO_ID = Integer(0, 252)  # Protocol 2.0: 253 is reserved, 254 is broadcast
SEED = Integer(0, 2**32 - 1)
BAUD = BaudRate()
JOG_DURATION = Real(0.0, 600.0, "s", lo_open=True)  # a plan is sampled in full: duration × rate samples
RECORD_DURATION = Real(0.0, 86400.0, "s", lo_open=True)  # a day: written as it goes, nothing held in memory
