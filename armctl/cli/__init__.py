"""The ``armctl`` command: argument parsing, human output (degrees, tables), exit codes.

Exit codes: 0 ok; 1 a runtime failure (IK did not converge, a backend fault); 2 a usage or input error (bad
flags, malformed config or trajectory file); 130 interrupted (Ctrl-C). Every error is one line on stderr, never a
traceback: :func:`main` is the one place that maps an :class:`~armctl.errors.ArmctlError` to its line
(:func:`armctl.cli.messages.error_line`, its hint rendered as a flag) and its own ``exit_code``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import NoReturn

from armctl._version import __version__
from armctl.cli import (
    bench_cmd,
    bus_cmds,
    deform_cmds,
    go_cmd,
    kinematics_cmds,
    motion_cmds,
    plot_cmd,
    teleop_cmd,
    torque_cmd,
    twin_cmds,
)
from armctl.cli.messages import error_line
from armctl.errors import EXIT_OK, EXIT_USAGE, ArmctlError, Interrupted

# Each command group registers its subcommands; the order here is the order in `armctl --help`.
_GROUPS = (
    kinematics_cmds,
    motion_cmds,
    go_cmd,
    torque_cmd,
    deform_cmds,
    teleop_cmd,
    plot_cmd,
    twin_cmds,
    bus_cmds,
    bench_cmd,
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2 (argparse would print the whole usage)
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="armctl", description="Control serial-servo robot arms described by a DH table.")

    parser.add_argument("--version", action="version", version=f"armctl {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    commands.required = True
    for group in _GROUPS:
        group.register(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one armctl command; returns the exit code (each error's own :attr:`~armctl.errors.ArmctlError.exit_code`)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or EXIT_OK)
    except ArmctlError as exc:
        print(error_line(args.command, exc, args), file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:  # Ctrl-C outside a motion (while connecting, planning, editing...)
        print(error_line(args.command, Interrupted(), args), file=sys.stderr)
        return Interrupted.exit_code
    except BrokenPipeError:
        return EXIT_OK
