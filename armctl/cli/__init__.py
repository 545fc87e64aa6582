"""The ``armctl`` command: argument parsing, human output (degrees, tables), exit codes.

Exit codes: 0 ok; 1 a runtime failure (IK did not converge, a backend fault); 2 a usage or input error (bad
flags, every number range-checked at parse time by :mod:`armctl.cli.numbers`; a malformed config or trajectory
file); 130 interrupted (Ctrl-C), 143 terminated (SIGTERM), 129 hung up (SIGHUP). Every error is one line on
stderr, never a traceback: :func:`main` is the one place that maps an :class:`~armctl.errors.ArmctlError` to its
line (:func:`armctl.cli.messages.error_line`, its hint rendered as a flag) and its own ``exit_code``, and with
``--json`` to a JSON object (:func:`armctl.cli.messages.failure_object`).
"""

from __future__ import annotations

import argparse
import contextlib
import re
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

import numpy as np

from armctl._version import __version__
from armctl.cli import (
    bench_cmd,
    bus_cmds,
    deform_cmds,
    follow_cmd,
    go_cmd,
    kinematics_cmds,
    motion_cmds,
    plot_cmd,
    serve_cmd,
    teleop_cmd,
    torque_cmd,
    twin_cmds,
)
from armctl.cli.common import json_printed, print_json, reset_json_printed
from armctl.cli.messages import error_line, error_message, failure_object, render_hint
from armctl.cli.stop_signals import stop_signals, stopped
from armctl.errors import EXIT_FAILURE, EXIT_OK, EXIT_USAGE, ArmctlError, Interrupted

# Each command group registers its subcommands; the order here is the order in `armctl --help`.
_GROUPS = (
    kinematics_cmds,
    motion_cmds,
    go_cmd,
    torque_cmd,
    deform_cmds,
    teleop_cmd,
    follow_cmd,
    plot_cmd,
    twin_cmds,
    bus_cmds,
    serve_cmd,
    bench_cmd,
)


class BadArguments(SystemExit):
    """argparse refused the command line (exit 2); its one line is already on stderr. ``prog``: the parser's
    (``armctl jog``), ``message``: argparse's reason (``argument --rate: must be 1 to 1000 Hz, got '0'``)."""

    def __init__(self, prog: str, message: str) -> None:
        super().__init__(EXIT_USAGE)
        self.prog, self.message = prog, message


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # "-5mm", "-1e-3", "-inf" are values, not flags (argparse's own pattern knows only "-1" and "-.5")
        self._negative_number_matcher = re.compile(r"^-(?:\.?\d|inf|nan)", re.IGNORECASE)

    def error(self, message: str) -> NoReturn:  # one line, exit 2 (argparse would print the whole usage)
        self._print_message(f"{self.prog}: error: {message} (see {self.prog} --help)\n", sys.stderr)
        raise BadArguments(self.prog, message)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="armctl", description="Control serial-servo robot arms described by a DH table.")

    parser.add_argument("--version", action="version", version=f"armctl {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    commands.required = True
    for group in _GROUPS:
        group.register(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one armctl command; returns the exit code (each error's own :attr:`~armctl.errors.ArmctlError.exit_code`).

    Every way out is one stderr line (and, with ``--json``, one JSON object on stdout if the command printed
    none): an :class:`~armctl.errors.ArmctlError`, Ctrl-C (130), SIGTERM (143) or SIGHUP (129) — both raised where
    Ctrl-C would be, so a motion brakes within the limits and holds, and files are cleaned up, exactly as for
    Ctrl-C — or, as a last resort, any other exception (``internal error``, exit 1). Numerics run under
    ``np.errstate``: no RuntimeWarning reaches stderr.
    """
    words = list(sys.argv[1:] if argv is None else argv)
    reset_json_printed()
    try:
        args = build_parser().parse_args(words)
    except BadArguments as refused:
        if any(word.startswith("--j") and "--json".startswith(word) for word in words):  # argparse takes "--js"
            print_json(failure_object(refused.message, EXIT_USAGE))
        return EXIT_USAGE
    command = str(args.command)
    with stop_signals() as received:
        try:
            with np.errstate(all="ignore"):
                return int(args.run(args) or EXIT_OK)
        except BrokenPipeError:
            return EXIT_OK
        except (ArmctlError, KeyboardInterrupt) as exc:
            if isinstance(exc, (KeyboardInterrupt, Interrupted)):
                line, code = stopped(command, received)
                error: dict[str, object] = failure_object(line.split(": ", 1)[1], code)
            else:
                line, code = error_line(command, exc, args), exc.exit_code
                error = failure_object(error_message(exc), code, render_hint(command, exc, args))
        except Exception as exc:  # a bug: still one line, never a traceback
            message = error_message(exc)
            line, code = f"armctl {command}: internal error: {type(exc).__name__}: {message}", EXIT_FAILURE
            error = failure_object(f"internal error: {type(exc).__name__}: {message}", code)
    with contextlib.suppress(OSError):  # SIGHUP: the terminal may be gone
        print(line, file=sys.stderr, flush=True)
        if getattr(args, "json", False) and not json_printed():
            print_json(error)
    return code
