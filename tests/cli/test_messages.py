"""The one error line: each error's own exit code, and a library hint rendered as the flag that acts on it."""

from __future__ import annotations

import argparse

import pytest

from armctl import cli
from armctl.cli import kinematics_cmds
from armctl.cli.messages import error_line, render_hint
from armctl.errors import (
    ArmctlError,
    BackendError,
    ConfigError,
    DeformError,
    Interrupted,
    PlanningError,
    TrajectoryError,
    UsageError,
)
from tests.helpers import config


@pytest.mark.parametrize(
    ("command", "error", "line"),
    [
        (
            "jog",
            PlanningError("the line leaves the workspace at sample 12", hint="plan in joint space"),
            "armctl jog: error: the line leaves the workspace at sample 12 (try --path joint)",
        ),
        (
            "replay",
            TrajectoryError("a.csv: too fast: waist at 200 deg/s", hint="retime the trajectory (2.1× slower)"),
            "armctl replay: error: a.csv: too fast: waist at 200 deg/s (try --retime)",
        ),
        (
            "warp",
            PlanningError("the gate would limit elbow", hint="Retiming would slow it until the gate passes it"),
            "armctl warp: error: the gate would limit elbow (try --retime)",
        ),
        (
            "jog",
            BackendError("elbow (servo 3): overload", servo_id=3, hint="reboot the servo once the cause is gone"),
            "armctl jog: error: elbow (servo 3): overload (clear it with `armctl reboot arm.toml --id 3`)",
        ),
        (
            "record",
            BackendError("no serial port for wx250s", hint="name the serial port"),
            "armctl record: error: no serial port for wx250s (give --port)",
        ),
    ],
)
def test_a_known_hint_becomes_the_flag(command: str, error: ArmctlError, line: str) -> None:
    assert error_line(command, error, argparse.Namespace(config="arm.toml")) == line


def test_a_hint_without_a_flag_in_this_command_is_printed_as_it_is() -> None:
    # teleop has no --path: the advice stays in words; an unknown hint too
    error = PlanningError("no straight line to there", hint="plan in joint space")
    assert error_line("teleop", error) == "armctl teleop: error: no straight line to there (plan in joint space)"
    odd = ConfigError("arm.toml", "joints[1].upper", "must exceed lower")
    odd.hint = "compare with the vendor's drawing"
    assert error_line("info", odd) == (
        "armctl info: error: arm.toml: joints[1].upper: must exceed lower (compare with the vendor's drawing)"
    )
    assert render_hint("jog", PlanningError("x")) is None  # no hint, nothing added
    assert error_line("jog", PlanningError("x", hint="  ")) == "armctl jog: error: x"


def test_the_line_is_one_line_and_interrupted_reads_interrupted() -> None:
    assert error_line("replay", Interrupted(None)) == "armctl replay: interrupted"
    assert error_line("warp", DeformError("bad lattice:\n  divisions must be ≥ 1\n")) == (
        "armctl warp: error: bad lattice:; divisions must be ≥ 1"
    )


@pytest.mark.parametrize(
    ("error", "code"),
    [
        (UsageError("bad flag"), 2),
        (ConfigError("a.toml", "name", "missing"), 2),
        (TrajectoryError("a.csv: line 3: not a number"), 2),
        (DeformError("degenerate lattice"), 2),
        (PlanningError("unreachable", hint="plan in joint space"), 1),
        (BackendError("servo 3 does not answer", servo_id=3), 1),
        (Interrupted(None), 130),
        (KeyboardInterrupt(), 130),
    ],
)
def test_main_prints_one_line_and_exits_with_the_errors_own_code(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], error: BaseException, code: int
) -> None:
    def fail(args: argparse.Namespace) -> int:
        raise error

    monkeypatch.setattr(kinematics_cmds, "run_info", fail)
    assert cli.main(["info", config("wx250s")]) == code
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("armctl info: "), captured.err
    assert ("interrupted" if code == 130 else "error: ") in lines[0]
    if isinstance(error, PlanningError):
        assert lines[0].endswith("(plan in joint space)")  # info has no --path: the hint as it is
