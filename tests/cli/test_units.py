"""One length unit on the command line: a bare number keeps its flag's documented unit (m for positions and jog
steps, mm for ``warp --by``), an explicit unit (``20mm``, ``2cm``, ``0.02m``) always wins, and every length
reaches the library in metres."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from armctl import cli
from armctl.cli.numbers import DISPLACEMENT_MM, POSITION, Length
from armctl.motion.trajectory import Trajectory
from armctl.motion.trajectory_file import read_trajectory, write_trajectory
from tests.helpers import config, load


@pytest.mark.parametrize(
    ("check", "text", "metres"),
    [
        (POSITION, "0.3", 0.3),
        (POSITION, "300mm", 0.3),
        (POSITION, "30cm", 0.3),
        (POSITION, "0.3m", 0.3),
        (POSITION, " 300 mm ", 0.3),
        (POSITION, "-5mm", -0.005),
        (POSITION, "1e-3m", 0.001),
        (POSITION, "+.5", 0.5),
        (DISPLACEMENT_MM, "20", 0.02),
        (DISPLACEMENT_MM, "20mm", 0.02),
        (DISPLACEMENT_MM, "2cm", 0.02),
        (DISPLACEMENT_MM, "0.02m", 0.02),
        (DISPLACEMENT_MM, "-1.5", -0.0015),
    ],
)
def test_a_length_is_read_in_its_unit(check: Length, text: str, metres: float) -> None:
    assert check(text) == pytest.approx(metres, rel=1e-12)


@pytest.mark.parametrize(
    "text", ["", "mm", "20 furlongs", "20in", "20mmm", "2 0", "0x10", "1_0", "nan", "inf", "-inf", "11m", "-10001mm"]
)
def test_anything_else_is_refused_naming_the_units(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match=r"length|within"):
        POSITION(text)


def test_the_help_says_each_lengths_unit(capsys: pytest.CaptureFixture[str]) -> None:
    for command, flag, unit in (("jog", "--dx", "m, or with a unit"), ("warp", "--by", "mm, or with a unit")):
        with pytest.raises(SystemExit):
            cli.main([command, "--help"])
        help_text = " ".join(capsys.readouterr().out.split())
        assert flag in help_text and unit in help_text, help_text


def _jog(capsys: pytest.CaptureFixture[str], *flags: str) -> dict[str, object]:
    assert cli.main(["jog", config("wx250s"), *flags, "--path", "joint", "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert isinstance(obj, dict)
    return obj


def test_jog_reads_a_suffixed_step_as_its_bare_equivalent(capsys: pytest.CaptureFixture[str]) -> None:
    bare = _jog(capsys, "--dz", "-0.02")
    for flags in (["--dz", "-20mm"], ["--dz", "-2cm"], ["--dz=-0.02m"]):
        suffixed = _jog(capsys, *flags)
        assert np.allclose(suffixed["xyz"], bare["xyz"], atol=1e-6), (flags, suffixed["xyz"], bare["xyz"])
    home = load("wx250s").fk(load("wx250s").home)[:3, 3]
    assert np.asarray(bare["xyz"])[2] == pytest.approx(home[2] - 0.02, abs=1e-3)  # 2 cm down, not 2 m or 0.02 mm


def test_warp_by_mm_and_by_a_suffixed_length_write_the_same_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arm = load("wx250s")
    src = tmp_path / "a.csv"
    t = np.arange(101) / 100.0
    q = np.radians([20.0, -10.0, 15.0, 10.0, 20.0, 5.0]) + np.outer(
        np.sin(np.pi * t) ** 2, np.radians([2, 1, -1, 0, 1, 0])
    )
    write_trajectory(src, arm, Trajectory(t, q), rate_hz=100.0)
    outputs = []
    for k, by in enumerate((["0", "0", "2"], ["0mm", "0cm", "0.2cm"], ["0", "0", "0.002m"])):
        out = tmp_path / f"w{k}.csv"
        argv = [
            "warp",
            config("wx250s"),
            str(src),
            "--sample",
            "50",
            "--by",
            *by,
            "--neighbours",
            "40",
            "--retime",
            "-o",
            str(out),
            "--json",
        ]
        assert cli.main(argv) == 0
        report = json.loads(capsys.readouterr().out)
        assert report["by_m"] == pytest.approx([0.0, 0.0, 0.002])
        assert report["max_change_m"] == pytest.approx(0.002, rel=1e-3)
        outputs.append(read_trajectory(out, arm).q)
    assert all(np.array_equal(outputs[0], other) for other in outputs[1:])


def test_ik_reads_millimetres_as_metres(capsys: pytest.CaptureFixture[str]) -> None:
    answers = []
    for xyz in (["0.3", "0.1", "0.25"], ["300mm", "100mm", "250mm"]):
        assert cli.main(["ik", config("wx250s"), "--xyz", *xyz, "--json"]) == 0
        answers.append(json.loads(capsys.readouterr().out)["q_deg"])
    assert answers[0] == answers[1]
