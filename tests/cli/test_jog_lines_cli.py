"""`armctl jog` on the issue-12 rows: the README's job as a straight line from the singular home, lines that
unfold, goals in the arm's task (`--pitch`), and goals in the table or the base refused before anything moves."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.helpers import assert_clean_error, config, run_armctl


def test_the_readme_job_runs_without_a_joint_path_and_names_its_unfold() -> None:
    result = run_armctl("jog", config("wx250s"), "--to", "0.30", "0.10", "0.25", "--rpy", "0", "30", "0", "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["success"] and np.linalg.norm(np.array(data["xyz"]) - [0.30, 0.10, 0.25]) < 1e-3
    assert data["line_deviation_mm"] <= 1.0 and any("unfolded" in note for note in data["notes"])


@pytest.mark.parametrize(
    ("name", "flags"),
    [("wx250s", ["--dyaw", "30"]), ("planar_2link", ["--dx", "-0.3"])],
    ids=["wx250s-yaw", "planar-retract"],
)
def test_lines_from_singular_homes_run(name: str, flags: list[str]) -> None:
    result = run_armctl("jog", config(name), *flags)
    assert result.returncode == 0, result.stderr
    assert "note: unfolded at" in result.stdout


def test_the_om_x_takes_a_pitch_and_reports_the_yaw_it_cannot_choose() -> None:
    result = run_armctl("jog", config("open_manipulator_x"), "--to", "0.2", "0.05", "0.15", "--rpy", "0", "30", "0.003")
    assert result.returncode == 0, result.stderr
    assert "yaw follows the position" in result.stdout and "unreachable" not in result.stderr
    result = run_armctl("jog", config("open_manipulator_x"), "--to", "0.2", "0.05", "0.15", "--pitch", "30", "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["rpy_deg"][1] == pytest.approx(30.0, abs=0.1)


@pytest.mark.parametrize(
    ("xyz", "words"),
    [(["0.3", "0.1", "-0.05"], ["into the table"]), (["0", "0", "0.05"], ["keep-out around the base"])],
    ids=["under-the-table", "inside-the-base"],
)
def test_goals_in_the_table_or_the_base_are_refused_naming_the_first_sample(xyz: list[str], words: list[str]) -> None:
    result = run_armctl("jog", config("wx250s"), "--to", *xyz)
    assert_clean_error(result, 1, "leaves the workspace at sample", *words)
