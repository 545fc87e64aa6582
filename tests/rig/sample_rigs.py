"""Rig files written for the rig tests: a tree with arms carried by other arms, both DH conventions."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from tests.helpers import ROOT

CONFIGS = ROOT / "hardware_configs"
EXAMPLE_RIGS = sorted((CONFIGS / "rigs").glob("*.toml"))


def toml_value(value: Any) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return repr(value)


def rig_text(top: dict[str, Any], **arrays: list[dict[str, Any]]) -> str:
    """A rig file: top-level keys, then each array of tables (``frame=[...]``, ``arm=[...]``, ``pair=[...]``)."""
    lines = [f"{k} = {toml_value(v)}" for k, v in top.items()]
    for name, tables in arrays.items():
        for table in tables:
            lines.append(f"[[{name}]]")
            lines.extend(f"{k} = {toml_value(v)}" for k, v in table.items())
    return "\n".join(lines) + "\n"


def nested_tables() -> dict[str, list[dict[str, Any]]]:
    """A table with a camera; a modified-DH planar arm on it; a two-link arm on that arm's link B; a camera on
    the two-link arm's tool; a vx300s on a mount frame. Arm files are absolute paths."""
    return {
        "frame": [
            {"name": "table", "xyz": [0.1, 0.2, 0.7], "rpy": [0.0, 0.0, 30.0]},
            {"name": "camera", "parent": "small/tool", "xyz": [0.0, 0.05, 0.02], "rpy": [90.0, 0.0, -15.0]},
            {"name": "mount", "parent": "table", "xyz": [-0.4, 0.1, 0.0], "rpy": [5.0, -10.0, 120.0]},
        ],
        "arm": [
            {
                "name": "big",
                "file": str(CONFIGS / "textbook_planar_abc.toml"),
                "parent": "table",
                "xyz": [0.3, -0.1, 0.05],
                "rpy": [10.0, -20.0, 45.0],
            },
            {
                "name": "small",
                "file": str(CONFIGS / "planar_2link.toml"),
                "parent": "big/B",
                "xyz": [0.0, 0.0, 0.1],
                "rpy": [0.0, 90.0, 0.0],
            },
            {"name": "viper", "file": str(CONFIGS / "vx300s.toml"), "parent": "mount"},
        ],
    }


def write_nested(directory: Path) -> Path:
    path = directory / "nested.toml"
    path.write_text(rig_text({"name": "nested"}, **nested_tables()), encoding="utf-8")
    return path
