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


# The hints as the library words them (armctl.motion.planning.JOINT_PATH_HINT, armctl.motion.trajectory.RETIME_HINT,
# armctl.dynamixel.hints.Hint), and a rewording of each: the key phrase is what counts.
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
            TrajectoryError(
                "a.csv: too fast: waist at 200 deg/s", hint="re-time it: slow it uniformly until it fits the limits"
            ),
            "armctl replay: error: a.csv: too fast: waist at 200 deg/s (try --retime)",
        ),
        (
            "warp",
            PlanningError("the gate would limit elbow", hint="Retiming would slow it until the gate passes it"),
            "armctl warp: error: the gate would limit elbow (try --retime)",
        ),
        (
            "jog",
            BackendError(
                "elbow (servo 3): overload",
                servo_id=3,
                hint="reboot the servo once the cause of the fault is removed, then connect again",
            ),
            "armctl jog: error: elbow (servo 3): overload (clear it with `armctl reboot arm.toml --id 3`)",
        ),
        (
            "replay",
            BackendError(
                "servo 2 has the wrong operating mode",
                hint="support the arm, turn its torque off (a reboot does) and connect again",
            ),
            "armctl replay: error: servo 2 has the wrong operating mode (support the arm, turn its torque off with "
            "`armctl reboot arm.toml --force`, and connect again)",
        ),
        (
            "record",
            BackendError(
                "no serial port for wx250s", hint="name the serial port, or set [bus] port in the arm description"
            ),
            "armctl record: error: no serial port for wx250s (give --port, or set [bus] port in the config)",
        ),
        (
            "jog",
            BackendError(
                "cannot open /dev/ttyUSB7: no such port",
                hint="check that the USB adapter is plugged in and name its port",
            ),
            "armctl jog: error: cannot open /dev/ttyUSB7: no such port (is the USB adapter plugged in? check --port)",
        ),
        (
            "gripper",
            BackendError(
                "calibration does not match the arm: servo 4 is another model", hint="calibrate the arm again"
            ),
            "armctl gripper: error: calibration does not match the arm: servo 4 is another model "
            "(run `armctl calibrate arm.toml`)",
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
