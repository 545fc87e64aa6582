"""The [workspace] table of an arm description: parsed into a Workspace, every mistake a ConfigError naming the key."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from armctl import ConfigError
from armctl.model.arm_file import parse_arm
from armctl.model.toml_table import read_toml
from tests.helpers import config


def _with(workspace: dict[str, Any]) -> dict[str, Any]:
    data = read_toml(config("planar_2link"))
    data["workspace"] = workspace
    return data


def test_a_full_workspace_table_is_read_in_metres() -> None:
    ws = parse_arm(
        _with(
            {
                "table_z": -0.1,
                "base_radius": 0.05,
                "base_height": 0.04,
                "self_collision": False,
                "box": [{"name": "camera", "min": [0.2, -0.3, 0.0], "max": [0.3, -0.2, 0.4]}],
            }
        )
    ).workspace
    assert (ws.table_z, ws.base_radius, ws.base_height, ws.self_collision) == (-0.1, 0.05, 0.04, False)
    assert ws.boxes[0].name == "camera" and np.array_equal(ws.boxes[0].hi, [0.3, -0.2, 0.4])


def test_no_workspace_table_forbids_nothing() -> None:
    ws = parse_arm(read_toml(config("planar_2link"))).workspace
    assert ws.table_z is None and ws.base_height == 0.0 and ws.boxes == () and not ws.self_collision


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ({"table_z": "low"}, "workspace.table_z"),
        ({"table_z": 0.0, "base_radius": -0.1, "base_height": 0.1}, "workspace.base_radius"),
        ({"table_z": 0.0, "base_radius": 0.1}, "workspace.base_height"),
        ({"base_radius": 0.1, "base_height": 0.1}, "workspace.base_height"),
        ({"self_collision": "yes"}, "workspace.self_collision"),
        ({"box": [{"min": [0, 0, 0], "max": [1, 1, 0]}]}, "workspace.box[0].max"),
        ({"box": [{"min": [0, 0], "max": [1, 1, 1]}]}, "workspace.box[0].min"),
        ({"tabel_z": 0.0}, "workspace.tabel_z"),
    ],
)
def test_mistakes_name_the_key(table: dict[str, Any], key: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse_arm(_with(table))
    assert key in str(info.value)
