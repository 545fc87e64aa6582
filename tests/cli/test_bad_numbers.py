"""Every numeric option of every command, given NaN, ±inf, 0, −1, 1e-300 or 1e308: exit 2 with one stderr line
naming the option — or, where the value is legitimately valid (0 for ``--margin``), a clean run — never a
traceback, never a hang.

The table is generated from ``build_parser()`` itself, so an option added later cannot escape it: every typed
option must use one of :mod:`armctl.cli.numbers`'s checks, and is tried with every hostile value. The cases run
``armctl.cli.main`` in-process (each under a timeout); a handful also run through the installed command.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
from collections.abc import Iterator

import numpy as np
import pytest

from armctl import cli
from armctl.cli import numbers
from armctl.motion.trajectory import Trajectory
from armctl.motion.trajectory_file import write_trajectory
from tests.helpers import assert_clean_error, config, load, run_armctl, stderr_lines

HOSTILE = ("nan", "inf", "-inf", "0", "-1", "1e-300", "1e308")
NEVER_VALID = frozenset({"nan", "inf", "-inf", "1e308"})  # no option of any command takes these
TIMEOUT = 120  # s, for one in-process case on a loaded machine
NO_PORT = "/dev/armctl-test-no-such-port"
CHECKS = (numbers.Real, numbers.Integer, numbers.Length, numbers.BaudRate)

# A minimal command line for each command ("{traj}", "{out}" filled in per test). An option under test replaces
# the base's own value of it; CONFLICTS lists base options that exclude a tested one.
BASE: dict[str, list[str]] = {
    "info": [config("wx250s")],
    "fk": [config("wx250s")],
    "ik": [config("wx250s"), "--xyz", "0.3", "0.1", "0.25"],
    "jog": [config("wx250s"), "--dz", "0.01"],
    "record": [config("wx250s"), "--out", "{out}", "--duration", "0.05"],
    "replay": [config("wx250s"), "{traj}"],
    "gripper": [config("wx250s"), "open"],
    "go": [config("wx250s"), "--q", "10", "0", "0", "0", "20", "0"],
    "torque": [config("open_manipulator_x"), "on", "--port", NO_PORT],
    "teleop": [config("wx250s")],
    "warp": [config("wx250s"), "{traj}", "--sample", "5", "--by", "0", "0", "1", "-o", "{out}"],
    "deform": [config("wx250s"), "{traj}", "--taper", "1", "-o", "{out}"],
    "plot": [config("wx250s"), "{traj}", "-o", "{out}"],
    "twin export": [config("wx250s"), "--sim-root", "{out}"],
    "render": [config("wx250s"), "-o", "{out}"],
    "sim-bus": [config("open_manipulator_x")],
    "scan": ["--port", NO_PORT],
    "reboot": [config("open_manipulator_x"), "--port", NO_PORT],
    "calibrate": [config("open_manipulator_x"), "--port", NO_PORT, "--yes"],
    "bench": [config("planar_2link"), "--no-peer", "--targets", "1"],
    "serve": [config("wx250s")],  # (a server: parsed only)
    "follow": [config("wx250s"), config("vx300s"), "--leader-port", NO_PORT, "--backend", "sim", "--duration", "1"],
}
CONFLICTS = {("warp", "--at"): "--sample"}
# Commands that are quick and safe to run in full when a hostile value is legitimately valid; the others (a
# server, a picture needing OpenGL) are only parsed.
RUNNABLE = frozenset(BASE) - {"sim-bus", "serve", "render", "twin export"}


def _commands(parser: argparse.ArgumentParser, prefix: str = "") -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """(``"jog"``, its parser), (``"twin export"``, ...): every command that runs, its words and parser."""
    groups = [action for action in parser._actions if isinstance(action, argparse._SubParsersAction)]
    for group in groups:
        for name, sub in group.choices.items():
            yield from _commands(sub, f"{prefix}{name} ")
    if prefix and not groups:
        yield prefix.strip(), parser


def _typed_options() -> list[tuple[str, argparse.Action]]:
    return [
        (command, action)
        for command, parser in _commands(cli.build_parser())
        for action in parser._actions
        if action.type is not None
    ]


OPTIONS = _typed_options()


def test_the_table_covers_every_command_and_every_typed_option_uses_a_shared_check() -> None:
    commands = {command for command, _ in _commands(cli.build_parser())}
    assert commands - set(BASE) == set(), "give each new command a minimal command line in BASE"
    assert len(OPTIONS) >= 40
    for command, action in OPTIONS:
        assert isinstance(action.type, CHECKS), f"{command} {action.option_strings}: use armctl.cli.numbers"
        assert action.option_strings, f"{command}: a typed positional argument escapes this table"


def _argv(command: str, action: argparse.Action, value: str, tmp: dict[str, str]) -> list[str]:
    base = [word.format(**tmp) for word in BASE.get(command, [config("wx250s")])]
    dropped = {action.option_strings[0], CONFLICTS.get((command, action.option_strings[0]))}
    kept: list[str] = []
    skipping = False
    for word in base:
        if word.startswith("-") and not word.lstrip("-").replace(".", "").isdigit():
            skipping = word in dropped
        if not skipping:
            kept.append(word)
    count = action.nargs if isinstance(action.nargs, int) else 1
    return [*command.split(), *kept, action.option_strings[0], *[value] * count]


class _Hang(BaseException):
    pass


@contextlib.contextmanager
def _deadline(seconds: int) -> Iterator[None]:
    def expire(signum: int, frame: object) -> None:
        raise _Hang(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """A short valid wx250s trajectory (1 s, clear of the wrist singularity) and a folder for outputs."""
    folder = tmp_path_factory.mktemp("bad_numbers")
    t = np.arange(101) / 100.0
    centre = np.radians([20.0, -10.0, 15.0, 10.0, 20.0, 5.0])
    q = centre + np.outer(np.sin(np.pi * t) ** 2, np.radians([2.0, 1.0, -1.0, 0.0, 1.0, 0.0]))
    write_trajectory(folder / "traj.csv", load("wx250s"), Trajectory(t, q), rate_hz=100.0)
    return {"traj": str(folder / "traj.csv"), "out": str(folder / "out.csv")}


def _accepts(action: argparse.Action, value: str) -> bool:
    try:
        action.type(value)  # type: ignore[misc]
    except argparse.ArgumentTypeError:
        return False
    return True


@pytest.mark.parametrize("value", HOSTILE)
@pytest.mark.parametrize(
    ("command", "action"), OPTIONS, ids=[f"{command}{action.option_strings[0]}" for command, action in OPTIONS]
)
def test_a_hostile_number_is_one_clean_line(
    command: str, action: argparse.Action, value: str, files: dict[str, str], capsys: pytest.CaptureFixture[str]
) -> None:
    valid = _accepts(action, value)
    assert not (valid and value in NEVER_VALID), f"{command} {action.option_strings[0]} accepts {value}"
    if valid and command not in RUNNABLE:
        return  # parsed fine; running it would serve forever or need OpenGL
    argv = _argv(command, action, value, files)
    with _deadline(TIMEOUT):
        code = cli.main(argv)
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and "internal error" not in captured.err, captured.err
    lines = stderr_lines(captured.err)
    if not valid:
        assert code == 2, (argv, captured.err)
        assert len(lines) == 1 and action.option_strings[0] in lines[0], captured.err
        assert len(lines[0]) < 300, lines[0]
    else:  # legitimately valid: whatever the command then does, it ends cleanly
        assert code in (0, 1, 2), (argv, code, captured.err)
        assert code == 0 or len(lines) == 1, (argv, captured.err)


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e308", "200", "wide"])
def test_a_hostile_gripper_angle_is_one_clean_line(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["gripper", config("wx250s"), value]) == 2
    lines = stderr_lines(capsys.readouterr().err)
    assert len(lines) == 1 and "gripper" in lines[0], lines


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (("jog", config("wx250s"), "--to", "nan", "0", "0"), "--to"),
        (("jog", config("wx250s"), "--to", "0.3", "0.1", "0.25", "--rate", "1e9"), "--rate"),
        (
            ("jog", config("wx250s"), "--dz", "0.01", "--backend", "dynamixel", "--port", NO_PORT, "--baud", "1e12"),
            "--baud",
        ),
        (("replay", config("wx250s"), "{traj}", "--speed", "inf"), "--speed"),
        (("warp", config("wx250s"), "{traj}", "--sample", "1", "--by", "1e308", "0", "0", "-o", "{out}"), "--by"),
    ],
    ids=["jog-to-nan", "jog-rate-1e9", "jog-baud-1e12", "replay-speed-inf", "warp-by-1e308"],
)
def test_the_installed_command_refuses_them_too(args: tuple[str, ...], flag: str, files: dict[str, str]) -> None:
    result = run_armctl(*(word.format(**files) for word in args), timeout=60)
    assert_clean_error(result, 2, f"argument {flag}:")
