"""The package tree is the one README's "Where things live" describes, and the layers it states are the contract's.

Every package under ``armctl/`` is a row of that table and every row names a package that exists; the top level
holds only a handful of plain (base) modules, each named there; the rows run top-down in the order of the
import-linter layers in ``pyproject.toml``, which CI enforces on the code.
"""

from __future__ import annotations

import re
import tomllib

from tests.helpers import ROOT

PACKAGE = ROOT / "armctl"
MAX_TOP_LEVEL_MODULES = 6  # besides __init__.py: the base layer only


def where_things_live() -> list[str]:
    """The first cell of each row of README's "Where things live" table."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("### Where things live", 1)
    assert len(section) == 2, 'README.md has no "### Where things live" section'
    body = re.split(r"\n#{2,3} ", section[1], maxsplit=1)[0]
    rows = [line for line in body.splitlines() if line.startswith("| ") and not line.startswith("| ---")]
    assert rows and rows[0].startswith("| package |"), "the section's table starts with a 'package' header"
    return [row.split(" | ")[0].removeprefix("| ") for row in rows[1:]]


def named_paths(cell: str) -> list[str]:
    """The ``armctl/...`` paths quoted in a table cell."""
    return re.findall(r"`(armctl/[^`]*)`", cell)


def named_packages() -> list[str]:
    """Packages the table names, as dotted names, in table order (``armctl/dynamixel/`` → ``dynamixel``)."""
    return [
        path.strip("/").removeprefix("armctl/").replace("/", ".")
        for cell in where_things_live()
        for path in named_paths(cell)
        if path.endswith("/")
    ]


def named_modules() -> set[str]:
    """Top-level modules the table names (``armctl/errors.py`` → ``errors``)."""
    return {
        path.removeprefix("armctl/").removesuffix(".py")
        for cell in where_things_live()
        for path in named_paths(cell)
        if path.endswith(".py")
    }


def actual_packages() -> set[str]:
    """Every package under armctl/ (a folder with an __init__.py), dotted, relative to armctl."""
    return {
        ".".join(init.parent.relative_to(PACKAGE).parts)
        for init in PACKAGE.rglob("__init__.py")
        if init.parent != PACKAGE and "__pycache__" not in init.parts
    }


def top_level_modules() -> set[str]:
    return {p.stem for p in PACKAGE.glob("*.py") if p.name != "__init__.py"}


def test_every_package_is_named_and_every_name_is_a_package() -> None:
    named, actual = named_packages(), actual_packages()
    assert len(named) == len(set(named)), f"named twice: {sorted(n for n in named if named.count(n) > 1)}"
    assert not actual - set(named), (
        f'packages missing from README\'s "Where things live": {sorted(actual - set(named))}'
    )
    assert not set(named) - actual, f"README names packages that do not exist: {sorted(set(named) - actual)}"


def test_the_top_level_holds_only_the_base_modules_the_readme_names() -> None:
    modules = top_level_modules()
    assert len(modules) <= MAX_TOP_LEVEL_MODULES, (
        f"{len(modules)} plain modules at the top of armctl/: {sorted(modules)}"
    )
    assert modules == named_modules(), (sorted(modules), sorted(named_modules()))


def test_the_rows_run_down_the_layers_of_the_import_contract() -> None:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    (contract,) = [c for c in config["tool"]["importlinter"]["contracts"] if c["type"] == "layers"]
    layer = {name.strip(): depth for depth, row in enumerate(contract["layers"]) for name in row.split("|")}
    # a subpackage sits in its parent's layer; base modules in theirs
    depths = [layer[name.split(".")[0]] for name in named_packages()] + [layer[m] for m in sorted(named_modules())]
    assert set(layer) == {n.split(".")[0] for n in named_packages()} | named_modules(), "every layer is in the table"
    assert depths == sorted(depths), f"the table's rows are not in layer order: {named_packages()} → {depths}"
