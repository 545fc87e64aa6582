"""The package root: what ``import armctl`` offers, what it costs, and the README's Python example built on it alone."""

from __future__ import annotations

import ast
import inspect
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import armctl
import armctl.errors
from tests.helpers import ROOT

HEAVY = ("mujoco", "numba", "serial", "dynamixel_sdk", "matplotlib")


def _readme_python_example() -> str:
    blocks = re.findall(r"^```python\n(.*?)^```$", (ROOT / "README.md").read_text(encoding="utf-8"), re.S | re.M)
    assert len(blocks) == 1, f"README.md should hold one Python example, found {len(blocks)}"
    return blocks[0]


def test_import_armctl_imports_no_heavy_dependency() -> None:
    code = f"import sys, armctl; print([m for m in {HEAVY!r} if m in sys.modules])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"


def test_every_exported_name_exists_and_every_error_class_is_exported() -> None:
    assert len(set(armctl.__all__)) == len(armctl.__all__)
    for name in armctl.__all__:
        assert hasattr(armctl, name), name
    errors = {
        name
        for name, value in vars(armctl.errors).items()
        if inspect.isclass(value) and issubclass(value, armctl.ArmctlError)
    }
    assert errors and errors <= set(armctl.__all__), sorted(errors - set(armctl.__all__))
    for name in ("Controller", "SafetyGate", "GatedCommand", "Trajectory", "read_trajectory", "write_trajectory"):
        assert name in armctl.__all__
    for name in ("IKResult", "make_backend", "BackendKind", "load_arm", "parse_arm", "pose", "__version__"):
        assert name in armctl.__all__


def test_the_readme_python_example_uses_only_names_from_armctl() -> None:
    tree = ast.parse(_readme_python_example())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            pytest.fail(f"the example imports from a module ({node.module}): it should use `armctl.<name>`")
        if isinstance(node, ast.Import):
            imported |= {alias.name for alias in node.names}
    assert imported == {"numpy", "armctl"}
    used = {
        node.attr
        for node in ast.walk(tree)
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "armctl"
    }
    assert used and used <= set(armctl.__all__), sorted(used - set(armctl.__all__))


def test_the_readme_python_example_runs(tmp_path: Path) -> None:
    (tmp_path / "hardware_configs").symlink_to(ROOT / "hardware_configs")
    script = tmp_path / "example.py"
    script.write_text(_readme_python_example(), encoding="utf-8")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=300
    )
    assert out.returncode == 0, out.stderr
    assert "not moving: goal (300.0, 100.0, 2000.0) mm is not reachable" in out.stdout
    samples = int(out.stdout.strip().splitlines()[-1].split()[0])
    assert (
        samples > 10
        and len(
            armctl.read_trajectory(tmp_path / "home.csv", armctl.load_arm(ROOT / "hardware_configs" / "wx250s.toml"))
        )
        == samples
    )
