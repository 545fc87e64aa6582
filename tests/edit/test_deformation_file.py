"""Deformation files against hostile input: every number bounded, divisions and children capped (so memory stays
bounded), deep nesting, special files and a byte-order mark handled, each refusal naming the file and key."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from armctl.edit.deformation_file import (
    MAX_CHILDREN,
    MAX_COORDINATE,
    MAX_GRID_DIVISIONS,
    MAX_LATTICE_DIVISIONS,
    LatticeFile,
    load_deformation,
    parse_deformation,
)
from armctl.errors import ConfigError

LATTICE = {"origin": [0.1, -0.1, 0.05], "s": [0.2, 0, 0], "t": [0, 0.2, 0], "u": [0, 0, 0.2], "divisions": [2, 2, 2]}
BIG = 2**63 - 1


@pytest.mark.parametrize(
    "data, key, words",
    [
        (
            {"lattice": {**LATTICE, "divisions": [1000, 1000, 1000]}},
            "lattice.divisions[0]",
            f"≤ {MAX_LATTICE_DIVISIONS}",
        ),
        ({"lattice": {**LATTICE, "divisions": [BIG, 1, 1]}}, "lattice.divisions[0]", f"≤ {MAX_LATTICE_DIVISIONS}"),
        ({"lattice": {**LATTICE, "origin": [1e308, 0, 0]}}, "lattice.origin[0]", f"[-{MAX_COORDINATE:g}, "),
        ({"lattice": {**LATTICE, "s": [0.2, 0, 1e200]}}, "lattice.s[2]", "m, got 1e+200"),
        (
            {"lattice": {**LATTICE, "move": [{"index": [1, 1, 1], "by": [0, 0, 1e308]}]}},
            "lattice.move[0].by[2]",
            "m",
        ),
        ({"lattice": {**LATTICE, "motion": {"velocity": [0, 1e300, 0]}}}, "lattice.motion.velocity[1]", "m/s"),
        (
            {"lattice": {**LATTICE, "child": [{"cell": [0, 0, 0], "divisions": [64, 1, 1]}]}},
            "lattice.child[0].divisions[0]",
            f"≤ {MAX_LATTICE_DIVISIONS}",
        ),
        (
            {"lattice": {**LATTICE, "child": [{"cell": [0, 0, 0]}] * (MAX_CHILDREN + 1)}},
            "lattice.child",
            f"at most {MAX_CHILDREN}",
        ),
        ({"grid": {"divisions": [1_000_000, 1_000_000]}}, "grid.divisions[0]", f"≤ {MAX_GRID_DIVISIONS}"),
        ({"grid": {"divisions": [1, 1], "margin": 1e308}}, "grid.margin", "≤ 10 m"),
        (
            {"grid": {"divisions": [1, 1], "corners_by": [[0, 0, 0]] * 3 + [[0, 0, 1e300]]}},
            "grid.corners_by[3][2]",
            "m",
        ),
        ({"grid": {"divisions": [1, 1], "move": [{"index": [0, 0], "by": [1e300, 0]}]}}, "grid.move[0].by[0]", "m"),
    ],
)
def test_absurd_numbers_are_refused_naming_the_key(data: dict, key: str, words: str) -> None:
    with pytest.raises(ConfigError) as caught:
        parse_deformation(data, "bad.toml")
    message = str(caught.value)
    assert message.startswith(f"bad.toml: {key}: ") and words in message, message
    assert len(message) < 160


def test_the_largest_allowed_lattice_and_grid_load() -> None:
    top = MAX_LATTICE_DIVISIONS
    lattice = parse_deformation({"lattice": {**LATTICE, "divisions": [top, top, top]}}, "ok.toml")
    assert isinstance(lattice, LatticeFile) and lattice.lattice.divisions == (top, top, top)
    grid = parse_deformation({"grid": {"divisions": [MAX_GRID_DIVISIONS, MAX_GRID_DIVISIONS]}}, "ok.toml")
    assert grid.divisions == (MAX_GRID_DIVISIONS, MAX_GRID_DIVISIONS)  # type: ignore[union-attr]


def test_deep_nesting_special_files_and_a_byte_order_mark(tmp_path: Path) -> None:
    deep = tmp_path / "deep.toml"
    deep.write_text("[lattice]\norigin = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ConfigError, match="deep.toml: nested deeper than"):
        load_deformation(deep)
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    for path in (fifo, tmp_path, Path("/dev/zero")):
        with pytest.raises(ConfigError, match="not a regular file"):
            load_deformation(path)
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf[grid]\ndivisions = [2, 2]\n")
    assert load_deformation(bom).divisions == (2, 2)  # type: ignore[union-attr]
