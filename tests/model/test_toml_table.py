"""armctl.model.toml_table: reading a TOML file into errors that name the file, and typed getters whose errors
name the key path. (The bytes-level rules, special files, size limit, BOM, are armctl.files: tests/test_files.py.)"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from armctl.errors import ConfigError
from armctl.model.toml_table import MAX_DEPTH, TomlTable, read_toml


def test_read_toml_names_the_file_in_a_config_error(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("name = \n")
    with pytest.raises(ConfigError, match=r"bad.toml: TOML syntax error"):
        read_toml(path)
    path.write_text('name = "x"\n[bus]\nport = "/dev/ttyUSB0"\n')
    assert read_toml(path) == {"name": "x", "bus": {"port": "/dev/ttyUSB0"}}


@pytest.mark.parametrize("depth", [MAX_DEPTH + 1, 5000])
@pytest.mark.parametrize("kind", ["array", "inline table"])
def test_read_toml_refuses_deep_nesting_in_one_line(tmp_path: Path, depth: int, kind: str) -> None:
    path = tmp_path / "deep.toml"
    opening, closing = ("[", "]") if kind == "array" else ("{a = ", "}")
    path.write_text("x = " + opening * depth + "1" + closing * depth + "\n")
    with pytest.raises(ConfigError, match=f"deep.toml: nested deeper than {MAX_DEPTH} tables and arrays"):
        read_toml(path)


def test_read_toml_takes_nesting_up_to_the_limit_and_a_byte_order_mark(tmp_path: Path) -> None:
    path = tmp_path / "ok.toml"
    path.write_bytes(b"\xef\xbb\xbfx = " + b"[" * (MAX_DEPTH - 1) + b"1" + b"]" * (MAX_DEPTH - 1) + b"\n")
    value = read_toml(path)["x"]
    for _ in range(MAX_DEPTH - 1):
        value = value[0]
    assert value == 1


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


def test_read_toml_refuses_an_integer_too_long_to_read(tmp_path: Path) -> None:
    path = tmp_path / "big.toml"
    path.write_text("x = " + "9" * 5000 + "\n")
    with pytest.raises(ConfigError, match="big.toml: TOML value error: Exceeds the limit") as info:
        read_toml(path)
    assert len(str(info.value)) < len(str(path)) + 150


def test_a_huge_integer_is_refused_as_a_number_before_it_overflows(tmp_path: Path) -> None:
    table = _Table({"a": 9 * 10**400}, tmp_path / "f.toml", "")
    with pytest.raises(ConfigError, match=r"f.toml: a: 90{19}… is too large"):
        table.number("a")
