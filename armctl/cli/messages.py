"""How an error reads on the command line: one stderr line, its library hint rendered as the flag that acts on it.

Library errors carry neutral advice in :attr:`~armctl.errors.ArmctlError.hint` ("plan in joint space", "re-time
it", "reboot the servo"); they never quote CLI flags. :func:`error_line` turns a hint into the command line's own
terms when it matches one of the :data:`HINT_RULES` (by a key phrase, case-insensitively, so that the library may
word the rest freely) and the command has that flag; any other hint is printed as it is.
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Callable
from dataclasses import dataclass

from armctl.errors import ArmctlError, Interrupted

__all__ = ["HintRule", "HINT_RULES", "MAX_MESSAGE", "render_hint", "error_message", "error_line", "failure_object"]

MAX_MESSAGE = 2000  # characters of an error message printed: a message quoting a huge input stays a bounded line


@dataclass(frozen=True)
class HintRule:
    """A kind of advice: its key ``phrase`` (a regular expression, matched case-insensitively anywhere in the
    hint), the commands that have the flag (None: every command), and the advice in CLI terms."""

    phrase: str
    commands: frozenset[str] | None
    render: Callable[[argparse.Namespace, ArmctlError], str]


def _config(args: argparse.Namespace) -> str:
    return getattr(args, "config", None) or "CONFIG"


def _reboot(args: argparse.Namespace, exc: ArmctlError) -> str:
    servo_id = getattr(exc, "servo_id", None)
    return f"clear it with `armctl reboot {_config(args)} --id {servo_id if servo_id is not None else 'N'}`"


_WITH_PORT = frozenset({"jog", "record", "replay", "gripper", "teleop", "reboot", "calibrate"})

#: First match wins: the more specific advice comes first ("turn its torque off (a reboot does)" is not "reboot").
HINT_RULES: tuple[HintRule, ...] = (
    HintRule(r"joint[- ]space", frozenset({"jog"}), lambda args, exc: "try --path joint"),
    HintRule(r"\bre-?tim", frozenset({"replay", "warp", "deform"}), lambda args, exc: "try --retime"),
    HintRule(
        r"torque off",
        None,
        lambda args, exc: (
            f"support the arm, turn its torque off with `armctl reboot {_config(args)} --force`, and connect again"
        ),
    ),
    HintRule(r"\breboot", None, _reboot),
    HintRule(r"\badapter", _WITH_PORT | {"scan"}, lambda args, exc: "is the USB adapter plugged in? check --port"),
    HintRule(r"serial port", _WITH_PORT, lambda args, exc: "give --port, or set [bus] port in the config"),
    HintRule(r"\bcalibrat", None, lambda args, exc: f"run `armctl calibrate {_config(args)}`"),
)


def render_hint(command: str, exc: ArmctlError, args: argparse.Namespace | None = None) -> str | None:
    """``exc.hint`` in the terms of ``command`` (the flag to use), the hint as it is when no flag fits, or None."""
    hint = exc.hint.strip() if exc.hint else ""
    if not hint:
        return None
    namespace = args if args is not None else argparse.Namespace()
    for rule in HINT_RULES:
        if (rule.commands is None or command in rule.commands) and re.search(rule.phrase, hint, re.IGNORECASE):
            return rule.render(namespace, exc)
    return hint


def error_message(exc: BaseException) -> str:
    """``exc``'s message on one line (its lines joined by "; "), cut to :data:`MAX_MESSAGE` characters."""
    message = "; ".join(part.strip() for part in str(exc).splitlines() if part.strip()) or type(exc).__name__
    return message if len(message) <= MAX_MESSAGE else message[: MAX_MESSAGE - 1] + "…"


def error_line(command: str, exc: ArmctlError, args: argparse.Namespace | None = None) -> str:
    """The one line printed for ``exc``: ``armctl CMD: interrupted``, or ``armctl CMD: error: MESSAGE (HINT)``."""
    if isinstance(exc, Interrupted):
        return f"armctl {command}: interrupted"
    hint = render_hint(command, exc, args)
    return f"armctl {command}: error: {error_message(exc)}" + (f" ({hint})" if hint else "")


def failure_object(error: str, exit_code: int, hint: str | None = None) -> dict[str, object]:
    """What ``--json`` prints on failure (when the command printed no object of its own):
    ``{"ok": false, "error": MESSAGE, "exit_code": N, "hint": HINT or null}``."""
    return {"ok": False, "error": error, "exit_code": exit_code, "hint": hint}
