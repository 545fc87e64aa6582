"""How a command fails: ``--json`` prints a JSON object on failure too (every command that takes it), a bug is one
``internal error`` line (never a traceback), a plan refused because of ``--duration`` or ``--rate`` names the
flag (not a singularity), and nothing leaks: no RuntimeWarning on stderr, no ``MUJOCO_LOG.TXT`` in the cwd."""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest

from armctl import cli
from armctl.cli import kinematics_cmds
from armctl.cli.common import print_json
from armctl.errors import ArmctlError
from armctl.twin.mjcf import load_model
from tests.helpers import assert_clean_error, config, load, run_armctl, stderr_lines

NO_PORT = "/dev/armctl-test-no-such-port"
GOAL = ("--to", "0.30", "0.10", "0.25")  # the README's goal, from home


def _failing(tmp: Path) -> dict[str, list[str]]:
    """A command line that fails (before or after connecting) for every command that takes --json."""
    missing, csv, out = str(tmp / "missing.toml"), str(tmp / "missing.csv"), str(tmp / "out.csv")
    return {
        "info": [missing],
        "fk": [missing],
        "ik": [missing, "--xyz", "0.3", "0", "0.2"],
        "jog": [config("wx250s"), "--to", "3", "0", "0"],  # unreachable: exit 1 after connecting
        "record": [missing, "--out", out],
        "replay": [config("wx250s"), csv],
        "gripper": [missing, "open"],
        "go": [config("wx250s"), "nap"],  # no such pose
        "torque": [config("wx250s"), "on", "--port", NO_PORT],  # exit 1 connecting
        "teleop": [config("wx250s")],  # stdin is not a terminal
        "warp": [config("wx250s"), csv, "--sample", "0", "--by", "0", "0", "1", "-o", out],
        "deform": [config("wx250s"), csv, "--taper", "2", "-o", out],
        "scan": ["--port", NO_PORT],
        "bench": [missing],
        "serve": [missing],
        "follow": [missing, config("vx300s")],
    }


def _json_commands() -> set[str]:
    parser = cli.build_parser()
    (group,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return {name for name, sub in group.choices.items() if any("--json" in a.option_strings for a in sub._actions)}


def _one_object(stdout: str) -> dict[str, object]:
    lines = [line for line in stdout.splitlines() if line.strip()]
    assert len(lines) == 1, stdout
    obj = json.loads(lines[0])
    assert isinstance(obj, dict)
    return obj


def test_every_json_command_has_a_failing_case(tmp_path: Path) -> None:
    assert _json_commands() - set(_failing(tmp_path)) == set(), "give each new --json command a failing case"


@pytest.mark.parametrize("command", sorted(_json_commands()))
def test_json_prints_an_object_on_failure(command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = cli.main([command, *_failing(tmp_path)[command], "--json"])
    captured = capsys.readouterr()
    assert code in (1, 2), captured.err
    lines = stderr_lines(captured.err)
    assert len(lines) == 1 and lines[0].startswith(f"armctl {command}: "), captured.err
    obj = _one_object(captured.out)
    assert obj["ok"] is False and obj["exit_code"] == code and isinstance(obj["error"], str) and obj["error"]
    assert obj["error"] in lines[0]
    assert "hint" in obj


def test_json_on_an_unreachable_jog_names_the_closest_point() -> None:
    result = run_armctl("jog", config("wx250s"), "--to", "0.3", "0.1", "3", "--json")
    assert_clean_error(result, 1, "not reachable")
    obj = _one_object(result.stdout)
    assert obj["ok"] is False and obj["exit_code"] == 1 and "closest pose" in str(obj["error"])


def test_json_on_a_refused_flag(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["jog", config("wx250s"), *GOAL, "--rate", "nan", "--json"]) == 2
    captured = capsys.readouterr()
    obj = _one_object(captured.out)
    assert obj == {"ok": False, "error": obj["error"], "exit_code": 2, "hint": None}
    assert "--rate" in str(obj["error"]) and "1 to 1000 Hz" in str(obj["error"])
    assert len(stderr_lines(captured.err)) == 1


def test_a_command_that_printed_its_object_gets_no_second_one(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def half_done(args: argparse.Namespace) -> int:
        print_json({"samples": 3, "success": False})
        raise ArmctlError("the arm stopped")

    monkeypatch.setattr(kinematics_cmds, "run_info", half_done)
    assert cli.main(["info", config("wx250s"), "--json"]) == 1
    assert _one_object(capsys.readouterr().out) == {"samples": 3, "success": False}


@pytest.mark.parametrize("json_flag", [[], ["--json"]], ids=["text", "json"])
@pytest.mark.parametrize(
    "error", [ValueError("dt must be\npositive"), OverflowError("too big"), RecursionError("deep"), MemoryError()]
)
def test_a_bug_is_one_internal_error_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], error: Exception, json_flag: list[str]
) -> None:
    def bug(args: argparse.Namespace) -> int:
        raise error

    monkeypatch.setattr(kinematics_cmds, "run_info", bug)
    assert cli.main(["info", config("wx250s"), *json_flag]) == 1
    captured = capsys.readouterr()
    (line,) = stderr_lines(captured.err)
    assert line.startswith(f"armctl info: internal error: {type(error).__name__}"), line
    if isinstance(error, ValueError):
        assert line.endswith("dt must be; positive")
    if json_flag:
        obj = _one_object(captured.out)
        assert obj["ok"] is False and obj["exit_code"] == 1 and "internal error" in str(obj["error"])
    else:
        assert captured.out == ""


def test_a_stop_is_a_json_object_too(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    def ctrl_c(args: argparse.Namespace) -> int:
        raise KeyboardInterrupt

    monkeypatch.setattr(kinematics_cmds, "run_info", ctrl_c)
    assert cli.main(["info", config("wx250s"), "--json"]) == 130
    captured = capsys.readouterr()
    assert stderr_lines(captured.err) == ["armctl info: interrupted"]
    assert _one_object(captured.out) == {"ok": False, "error": "interrupted", "exit_code": 130, "hint": None}


# ------------------------------------------------------------------------ the flag, not a singularity


@pytest.mark.parametrize(
    ("flags", "words"),
    [
        (["--duration", "1e-9"], ["--duration 1e-09 s is shorter than the", "s the limits allow"]),
        (["--path", "joint", "--duration", "0.01"], ["--duration 0.01 s is shorter than the"]),
    ],
    ids=["line-duration", "joint-duration"],
)
def test_a_plan_refused_for_a_flag_names_the_flag(
    flags: list[str], words: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["jog", config("wx250s"), *GOAL, *flags]) == 2
    (line,) = stderr_lines(capsys.readouterr().err)
    assert "singularity" not in line, line
    for word in words:
        assert word in line, line


@pytest.mark.parametrize("rate", ["5", "1"])
def test_a_low_rate_plans_the_same_line(rate: str, capsys: pytest.CaptureFixture[str]) -> None:
    """The line is sampled finely and timed whatever the control rate (issue 12: a coarse --rate was once blamed
    on a singularity); the gate then streams it at that rate."""
    assert cli.main(["jog", config("wx250s"), *GOAL, "--rate", rate, "--json"]) == 0
    data = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert data["pos_err_m"] < 1e-3 and data["line_deviation_mm"] <= 1.0, data


def test_a_truly_unreachable_goal_keeps_the_planners_reason(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["jog", config("wx250s"), "--to", "3", "0", "0", "--rate", "5", "--duration", "1"]) == 1
    (line,) = stderr_lines(capsys.readouterr().err)
    assert "not reachable" in line and "--rate" not in line and "--duration" not in line, line


# ------------------------------------------------------------------------------------ nothing leaks


def test_numerics_under_errstate_print_no_warning(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def overflow(args: argparse.Namespace) -> int:
        huge = np.array([1e308])
        print(float((huge * 10.0)[0]), float((huge / 0.0)[0]), float((huge * 0.0 / 0.0)[0]))
        return 0

    monkeypatch.setattr(kinematics_cmds, "run_info", overflow)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert cli.main(["info", config("wx250s")]) == 0
    assert [w for w in caught if issubclass(w.category, RuntimeWarning)] == []
    assert capsys.readouterr().err == ""


def test_mujoco_keeps_its_log_out_of_the_cwd(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.chdir(tmp_path)
    model = load_model(load("planar_2link"))
    data = mujoco.MjData(model)
    data.qpos[:] = 1e300  # MuJoCo warns: bad QPOS
    mujoco.mj_step(model, data)
    assert data.warning[mujoco.mjtWarning.mjWARN_BADQPOS].number >= 1  # it did warn
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", [["render"], ["plot", "TRAJ"]], ids=["render", "plot"])
def test_a_missing_output_folder_is_a_usage_error(
    command: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "traj.csv").write_text("not read: the output is checked first\n")
    words = [word.replace("TRAJ", str(tmp_path / "traj.csv")) for word in command]
    assert cli.main([words[0], config("wx250s"), *words[1:], "-o", str(tmp_path / "no" / "x.png")]) == 2
    (line,) = stderr_lines(capsys.readouterr().err)
    assert "-o" in line and "does not exist" in line, line
