"""``armctl go|replay|plot`` on arms with prismatic joints (in-process, on the twin): ``--q`` takes mm, ``--json``
gives joints in SI with ``q_units`` (as ``ik --json``), people read mm. Revolute arms' output is pinned by
tests/cli/test_go.py, test_jobs.py and test_messages.py."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from armctl import cli
from armctl.motion.trajectory import Trajectory
from armctl.motion.trajectory_file import write_trajectory
from tests.helpers import config, load

RAIL = config("linear_rail")  # carriage 0 … 1000 mm, home 500 mm, 40 mm/s


def test_go_takes_mm_and_answers_in_si_with_units(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["go", RAIL, "--q", "52cm", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["q_units"] == ["m"] and data["goal_q"] == [0.52] and data["success"]
    assert not {"q_deg", "goal_q_deg", "end_error_deg"} & set(data)
    assert data["q"][0] == pytest.approx(0.52, abs=0.0005)  # reached: within 0.5 mm (0.5 deg ≙ 0.5 mm)
    assert len(data["end_error"]) == 1 and data["end_error"][0] == pytest.approx(abs(data["q"][0] - 0.52), abs=1e-12)
    assert data["xyz"][0] == pytest.approx(data["q"][0], abs=1e-12)  # the carriage slides along world x


def test_go_shows_a_slide_in_mm(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["go", RAIL, "--q", "510"]) == 0
    out = capsys.readouterr().out.splitlines()
    joints = next(line for line in out if line.startswith("joints:"))
    assert joints.endswith(" mm") and float(joints.split()[1]) == pytest.approx(510.0, abs=0.5)
    assert "deg" not in joints
    error = next(line for line in out if "largest joint error" in line)
    assert " mm after " in error and "deg" not in error


def test_go_past_a_slides_limit_names_it_in_mm(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["go", RAIL, "--q", "1200"]) == 2
    assert capsys.readouterr().err.strip() == (
        "armctl go: error: --q: carriage at 1200 mm is outside its limits [0, 1000] mm"
    )


def test_replay_answers_in_si_with_units(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rail = load("linear_rail")
    t = np.linspace(0.0, 1.0, 101)
    q = 0.5 + 0.01 * (1 - np.cos(math.pi * t)) / 2  # 500 → 510 mm, gently (at most 16 mm/s)
    path = write_trajectory(tmp_path / "rail.csv", rail, Trajectory(t, q[:, None]), rate_hz=100)
    assert cli.main(["replay", RAIL, str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["success"] and data["q_units"] == ["m"] and "end_error_deg" not in data
    assert data["q"][0] == pytest.approx(0.51, abs=0.0005)
    assert data["end_error"][0] == pytest.approx(abs(data["q"][0] - 0.51), abs=1e-9)


def test_plot_names_a_slide_beyond_its_limit_in_mm(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("matplotlib")
    rail = load("linear_rail")
    t = np.linspace(0.0, 1.0, 11)
    q = np.linspace(0.95, 1.01, 11)  # ends 10 mm past the rail's end: beyond the reader's 2 mm
    path = write_trajectory(tmp_path / "past.csv", rail, Trajectory(t, q[:, None]), rate_hz=10)
    assert cli.main(["plot", RAIL, str(path), "-o", str(tmp_path / "past.png")]) == 0
    note = capsys.readouterr().out.splitlines()[-1]
    first = int(np.argmax(q > 1.002))
    assert note == (
        f"{path}: replay would refuse it: carriage = {q[first] * 1000:.2f} mm at t = {t[first]:.2f} s is beyond its "
        "limits [0.00, 1000.00] mm"
    )


def test_plot_lets_a_slide_1_mm_past_its_limit_through_as_the_reader_does(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("matplotlib")
    rail = load("linear_rail")
    t = np.linspace(0.0, 2.0, 21)
    q = np.linspace(0.98, 1.001, 21)  # 1 mm past: within the reader's 2 mm, so replay clamps it
    path = write_trajectory(tmp_path / "hair.csv", rail, Trajectory(t, q[:, None]), rate_hz=10)
    assert cli.main(["plot", RAIL, str(path), "-o", str(tmp_path / "hair.png")]) == 0
    out = capsys.readouterr().out
    assert "refuse" not in out and "clamped" in out, out
