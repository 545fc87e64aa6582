"""armctl.model.toml_table: reading a text file or a TOML file into errors that name the file, and typed getters
whose errors name the key path."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from armctl.errors import ConfigError, TrajectoryError
from armctl.model.toml_table import TomlTable, read_text, read_toml


def _trajectory_error(path: Path) -> Callable[[str], TrajectoryError]:
    """The error a caller of read_text builds from the reason."""
    return lambda reason: TrajectoryError(f"{path}: {reason}")


@pytest.mark.parametrize(
    "content,refuse_nul,reason",
    [
        (None, False, "no such file"),
        (b"t,a\n\xff\xfe", False, "not UTF-8 text (byte 4)"),
        (b"t,a\n\x00\xff", True, "not a text file (NUL byte at offset 4)"),
        (b"t,a\n\x00\xff", False, "not UTF-8 text (byte 5)"),  # a format whose parser reports NULs itself
    ],
)
def test_read_text_says_why_a_file_is_not_text_in_the_callers_error(
    tmp_path: Path, content: bytes | None, refuse_nul: bool, reason: str
) -> None:
    path = tmp_path / "f.csv"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(TrajectoryError) as info:
        read_text(path, _trajectory_error(path), refuse_nul=refuse_nul)
    assert str(info.value) == f"{path}: {reason}"


def test_read_text_returns_the_text_and_a_directory_cannot_be_read(tmp_path: Path) -> None:
    path = tmp_path / "ok.txt"
    path.write_text("héllo\n", encoding="utf-8")
    assert read_text(path, _trajectory_error(path), refuse_nul=True) == "héllo\n"
    with pytest.raises(TrajectoryError, match="cannot read"):
        read_text(tmp_path, _trajectory_error(tmp_path))


def test_read_toml_names_the_file_in_a_config_error(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("name = \n")
    with pytest.raises(ConfigError, match=r"bad.toml: TOML syntax error"):
        read_toml(path)
    path.write_text('name = "x"\n[bus]\nport = "/dev/ttyUSB0"\n')
    assert read_toml(path) == {"name": "x", "bus": {"port": "/dev/ttyUSB0"}}


class _Table(TomlTable):
    def flag(self, name: str) -> bool:
        return bool(self.get(name))


def test_getters_name_the_key_path_and_sub_tables_keep_the_class(tmp_path: Path) -> None:
    data = {"joints": [{"a": 0.1, "flag": True}, {"a": "long"}], "tool": {"xyz": [0, 0, 1.5]}, "extra": 1}
    top = _Table(data, tmp_path / "arm.toml", "")
    joints = top.tables("joints")
    assert all(type(j) is _Table for j in joints) and joints[0].flag("flag")
    assert joints[0].number("a") == 0.1 and joints[0].number("b", 2.0) == 2.0
    with pytest.raises(ConfigError, match=r"arm.toml: joints\[1\].a: must be a number, got a string"):
        joints[1].number("a")
    tool = top.table("tool")
    assert tool is not None and type(tool) is _Table and top.table("base") is None
    assert np.array_equal(tool.numbers(tool.get("xyz"), "xyz", (3,)), [0.0, 0.0, 1.5])
    with pytest.raises(ConfigError, match=r"tool.xyz: must be an array of 6 numbers, got an array of length 3"):
        tool.numbers(tool.get("xyz"), "xyz", (6,))
    with pytest.raises(ConfigError, match=r"arm.toml: extra: unknown key \(valid keys here: base, joints, tool\)"):
        top.finish()
    with pytest.raises(ConfigError, match=r"missing required key"):
        top.get("name")
