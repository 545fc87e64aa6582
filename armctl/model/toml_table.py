"""Reading TOML files for armctl (arm descriptions, deformation files) with errors that name file and key.

:func:`read_toml` turns a file into a dict or raises :class:`~armctl.errors.ConfigError` saying why not;
:class:`TomlTable` reads one table of it with typed getters whose errors name the key path
(``joints[2].upper``) and a :meth:`~TomlTable.finish` that refuses unknown keys. File formats subclass it
for their own getters. Reading goes through :func:`armctl.files.read_text` (regular files only, size-bounded).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any, Self

import numpy as np
from numpy.typing import NDArray

from armctl.errors import ConfigError
from armctl.files import MAX_CONFIG_BYTES, read_text, shorten

__all__ = ["read_toml", "TomlTable", "type_name", "describe", "MAX_DEPTH"]

MAX_INTEGER = 10**18  # an integer beyond it is refused before it can overflow a float or flood a message
MAX_DEPTH = 16  # nesting of tables and arrays in one file; the formats need at most 5 (lattice.child[i].move[j].by)


def read_toml(path: str | Path) -> dict[str, Any]:
    """The parsed TOML file at ``path``; :class:`ConfigError` if it is missing, not a regular file, larger than
    :data:`~armctl.files.MAX_CONFIG_BYTES`, not UTF-8 (a byte-order mark is fine), not TOML, or nested deeper
    than :data:`MAX_DEPTH` tables and arrays."""
    path = Path(path)
    text = read_text(path, lambda reason: ConfigError(path, None, reason), limit=MAX_CONFIG_BYTES)
    too_deep = ConfigError(path, None, f"nested deeper than {MAX_DEPTH} tables and arrays")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, None, f"TOML syntax error: {shorten(str(exc), 200)}") from None
    except RecursionError:  # the parser recurses once per level
        raise too_deep from None
    except ValueError as exc:  # an integer of more than 4300 digits (Python's int-from-text limit)
        raise ConfigError(path, None, f"TOML value error: {shorten(str(exc).split(':')[0], 120)}") from None
    if _depth(data) > MAX_DEPTH:
        raise too_deep
    return data


def _depth(value: Any) -> int:
    """How deeply tables and arrays nest in ``value`` (a scalar: 0), without recursion."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict):
            children: Any = item.values()
        elif isinstance(item, list):
            children = item
        else:
            deepest = max(deepest, depth)
            continue
        deepest = max(deepest, depth + 1)
        if depth + 1 <= MAX_DEPTH:  # beyond it the answer is already "too deep"
            stack.extend((child, depth + 1) for child in children)
    return deepest


def type_name(value: Any) -> str:
    """``value``'s TOML type in words ("an integer", "a table"...)."""
    return {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "an array",
        dict: "a table",
    }.get(type(value), type(value).__name__)


def describe(value: Any) -> str:
    """:func:`type_name`, with the length of an array."""
    return f"{type_name(value)} of length {len(value)}" if isinstance(value, list) else type_name(value)


class TomlTable:
    """One TOML table at key path ``key`` of the file ``path``: typed getters that name the key path in their
    errors, and :meth:`finish`, which refuses the keys no getter asked for. Sub-tables are of the same class."""

    def __init__(self, data: Any, path: Path, key: str) -> None:
        self.path, self.key = path, key
        if not isinstance(data, dict):
            raise ConfigError(path, key or None, f"must be a table, got {type_name(data)}")
        self.data: dict[str, Any] = data
        self.used: set[str] = set()

    def sub(self, name: str) -> str:
        """The key path of ``name`` in this table."""
        return f"{self.key}.{name}" if self.key else name

    def error(self, name: str | None, message: str) -> ConfigError:
        """A ConfigError about key ``name`` of this table (None: the table itself)."""
        return ConfigError(self.path, self.sub(name) if name else (self.key or None), message)

    def has(self, name: str) -> bool:
        return name in self.data

    def get(self, name: str, required: bool = True) -> Any:
        """The raw value of ``name`` (None when absent and not ``required``); marks the key as known."""
        self.used.add(name)
        if name not in self.data:
            if required:
                raise self.error(name, "missing required key")
            return None
        return self.data[name]

    def finite(self, value: Any, name: str) -> float:
        """``value`` (found at key ``name``) as a finite float, else an error naming the key."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f"must be a number, got {type_name(value)}")
        if isinstance(value, int) and abs(value) > MAX_INTEGER:
            raise self.error(name, f"{shorten(str(value), 20)} is too large (beyond ±1e18)")
        if not math.isfinite(value):
            raise self.error(name, f"must be finite, got {value}")
        return float(value)

    def number(self, name: str, default: float | None = None) -> float:
        """A finite number (required unless a ``default`` is given)."""
        value = self.get(name, required=default is None)
        if value is None:
            assert default is not None  # absent and not required: there is a default
            return float(default)
        return self.finite(value, name)

    def numbers(self, value: Any, name: str, sizes: tuple[int, ...]) -> NDArray[np.float64]:
        """``value`` (at key ``name``) as an array of finite numbers whose length is one of ``sizes``."""
        if not isinstance(value, list) or len(value) not in sizes:
            want = " or ".join(str(s) for s in sizes)
            raise self.error(name, f"must be an array of {want} numbers, got {describe(value)}")
        return np.array([self.finite(v, f"{name}[{i}]") for i, v in enumerate(value)], dtype=float)

    def table(self, name: str) -> Self | None:
        """The sub-table ``name``, or None when absent."""
        value = self.get(name, required=False)
        return None if value is None else type(self)(value, self.path, self.sub(name))

    def tables(self, name: str) -> list[Self]:
        """The array of tables ``[[name]]`` (empty when absent)."""
        value = self.get(name, required=False)
        if value is None:
            return []
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.error(name, f"must be an array of tables ([[{self.sub(name)}]]), got {describe(value)}")
        return [type(self)(v, self.path, f"{self.sub(name)}[{i}]") for i, v in enumerate(value)]

    def finish(self) -> None:
        """Refuse any key of this table that no getter asked for."""
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise self.error(unknown[0], f"unknown key (valid keys here: {', '.join(sorted(self.used))})")
