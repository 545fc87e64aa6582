"""``armctl render --q``: each joint in its own unit, as ``go --q`` reads it (deg; mm for a prismatic joint, or a
length with a unit)."""

from __future__ import annotations

from pathlib import Path

import pytest

from armctl import cli
from tests.helpers import ROOT, assert_clean_error, config, run_armctl

RAIL = config("linear_rail")
RIG = str(ROOT / "hardware_configs" / "rigs" / "wx250s_on_rail.toml")


def _error(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    """The one stderr line of an in-process ``armctl render`` refused with exit 2 (nothing rendered)."""
    assert cli.main(["render", *argv]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


def test_render_reads_a_prismatic_joint_in_mm(tmp_path: Path) -> None:
    """The rail's carriage at 520 mm (of 0–1000 mm) renders; read as degrees it was 9 rad, outside its limits."""
    out = tmp_path / "rail.png"
    result = run_armctl("render", RAIL, "--q", "520", "-o", str(out), "--size", "64", "48")
    if result.returncode != 0 and "cannot render" in result.stderr:
        pytest.skip(f"no OpenGL context here: {result.stderr.strip()}")
    assert result.returncode == 0, result.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert_clean_error(run_armctl("render", RAIL, "--q", "1001", "-o", str(out)), 2, "outside the joint limits")


def test_render_of_a_rig_reads_each_joint_in_its_unit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The rig's rail at 520 mm passes the limits check (the refusal names the wrist rotate's 500 deg, not the
    carriage); a count mismatch lists each joint's unit; a length is a prismatic joint's only."""
    monkeypatch.setenv("MUJOCO_GL", "egl")  # render sets it if unset: keep this process's environment as it was
    out = str(tmp_path / "rig.png")
    line = _error(capsys, RIG, "--q", "520", "0", "0", "0", "0", "0", "500", "-o", out)
    assert line.endswith("--q is outside the joint limits at arm/wrist_rotate (see armctl info)"), line
    line = _error(capsys, RIG, "--q", "1200", "0", "0", "0", "0", "0", "0", "-o", out)
    assert "outside the joint limits at rail/carriage" in line, line
    line = _error(capsys, RIG, "--q", "520", "0", "-o", out)
    assert "--q needs 7 values (rail/carriage [mm], arm/waist [deg]," in line, line
    line = _error(capsys, RIG, "--q", "0.52m", "10mm", "0", "0", "0", "0", "0", "-o", out)
    assert line.endswith("--q: arm/waist is revolute: give degrees, not a length (0.01 m)"), line
    assert not Path(out).exists()
