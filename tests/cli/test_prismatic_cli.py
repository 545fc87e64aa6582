"""``armctl info|fk|ik`` on arms with prismatic joints: values shown in mm, ``--q`` in mm (bare) or with a length
unit, a length refused on a revolute joint; arms without one print exactly as before (other tests pin that)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from armctl import cli
from tests.helpers import DATA, config

PLANAR = str(DATA / "planar_xy_theta.toml")


def test_info_shows_a_slide_in_mm_with_its_lead(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["info", config("linear_rail")]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.startswith("1  carriage"))
    assert row.split()[:3] == ["1", "carriage", "mm"] and "1000" in row and "lead 40 mm" in row
    assert "pose sleep: 0.00 mm" in out
    assert cli.main(["info", config("linear_rail"), "--json"]) == 0
    joint = json.loads(capsys.readouterr().out)["joints"][0]
    assert (joint["type"], joint["lower_mm"], joint["upper_mm"], joint["lead_mm"]) == ("prismatic", 0.0, 1000.0, 40.0)


@pytest.mark.parametrize("q", [["100", "20", "30"], ["0.1m", "2cm", "30"], ["10cm", "20mm", "30"]])
def test_fk_takes_mm_bare_or_a_length_with_its_unit(q: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["fk", PLANAR, "--q", *q, "--json"]) == 0
    xyz = json.loads(capsys.readouterr().out)["xyz"]
    # by hand: (x, y) + 0.2 (cos θ, sin θ) with x = 100 mm, y = 20 mm, θ = 30°
    expected = [0.1 + 0.2 * math.cos(math.radians(30)), 0.02 + 0.2 * math.sin(math.radians(30)), 0.0]
    np.testing.assert_allclose(xyz, expected, atol=1e-12)
    assert cli.main(["fk", PLANAR, "--q", *q]) == 0
    assert "q:         100.00 mm 20.00 mm 30.00 deg" in capsys.readouterr().out


def test_ik_answers_in_si_and_shows_mm(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["ik", PLANAR, "--xyz", "0.3", "0.1", "0", "--q0", "250mm", "0", "0", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["success"] and result["q_units"] == ["m", "m", "rad"] and "q_deg" not in result
    x, y, theta = result["q"]
    np.testing.assert_allclose([x + 0.2 * math.cos(theta), y + 0.2 * math.sin(theta)], [0.3, 0.1], atol=1e-6)
    assert cli.main(["ik", PLANAR, "--xyz", "0.3", "0.1", "0"]) == 0
    assert "mm" in next(line for line in capsys.readouterr().out.splitlines() if line.startswith("q:"))


@pytest.mark.parametrize(
    ("arm", "q", "words"),
    [
        (PLANAR, ["0", "0", "3cm"], "--q: theta is revolute: give degrees, not a length (0.03 m)"),
        (config("planar_2link"), ["1mm", "0"], "--q: a length is a prismatic joint's value; planar_2link has none"),
        (PLANAR, ["0", "0"], "--q needs 3 values (x [mm], y [mm], theta [deg]), got 2"),
        (PLANAR, ["0", "11m", "0"], "must be a length within ±10 m"),
    ],
)
def test_bad_joint_values_are_one_line_and_exit_2(arm: str, q: list[str], words: str, capsys) -> None:
    assert cli.main(["fk", arm, "--q", *q]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err


def test_a_rig_on_a_rail_takes_the_rail_in_mm_and_answers_in_si(capsys: pytest.CaptureFixture[str]) -> None:
    rig = config("rigs/wx250s_on_rail")
    assert cli.main(["fk", rig, "--q", "250", *["0"] * 6, "--json"]) == 0
    np.testing.assert_allclose(json.loads(capsys.readouterr().out)["rail/tool"]["xyz"], [0.25, 0.0, 0.09], atol=1e-12)
    assert cli.main(["fk", rig, "--q", "0.25m", *["0"] * 6, "--json"]) == 0
    np.testing.assert_allclose(json.loads(capsys.readouterr().out)["rail/tool"]["xyz"], [0.25, 0.0, 0.09], atol=1e-12)
    assert cli.main(["ik", rig, "--goal", "arm", "0.9", "0.3", "0.3", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["success"] and result["q_units"] == ["m"] + ["rad"] * 6
    assert 0.0 <= result["q"][0] <= 1.0
    assert cli.main(["fk", rig, "--q", "0", "1cm", *["0"] * 5]) == 2
    assert "arm/waist is revolute" in capsys.readouterr().err
