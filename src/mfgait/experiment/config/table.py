"""The reader of one TOML table of a config: typed values with their checks, and unknown keys as errors.

Every problem raises :class:`mfgait.errors.ConfigError` naming the file, the table, the key and the value
(``<file>: [<table>] <key> = <value>: <why>``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from mfgait.errors import ConfigError


class Table:
    """One TOML table being read; remembers which keys were used so unknown ones are an error."""

    def __init__(self, file: Path, name: str, data: Any):
        self.file = file
        self.name = name
        if not isinstance(data, dict):
            raise ConfigError(f"{file}: [{name}] must be a table, got {data!r}")
        self.data = data
        self.used: set[str] = set()

    def where(self, key: str) -> str:
        return f"{self.file}: [{self.name}] {key}"

    def error(self, key: str, value: Any, why: str) -> ConfigError:
        return ConfigError(f"{self.where(key)} = {show(value)}: {why}")

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = None) -> Any:
        self.used.add(key)
        return self.data.get(key, default)

    def number(self, key: str, default: float | None, *, positive: bool = False, nonneg: bool = False,
               allow_none: bool = False) -> float | None:
        if key not in self.data:
            self.used.add(key)
            return default
        value = self.raw(key)
        if allow_none and isinstance(value, str) and value.lower() == "none":
            return None
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, value, "expected a number")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(key, value, "must be finite")
        if positive and not value > 0:
            raise self.error(key, value, "must be > 0")
        if nonneg and value < 0:
            raise self.error(key, value, "must be >= 0")
        return value

    def integer(self, key: str, default: int | None, *, minimum: int = 0, allow_none: bool = False) -> int | None:
        if key not in self.data:
            self.used.add(key)
            return default
        value = self.raw(key)
        if allow_none and isinstance(value, str) and value.lower() == "none":
            return None
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, value, "expected an integer")
        if value < minimum:
            raise self.error(key, value, f"must be >= {minimum}")
        return int(value)

    def string(self, key: str, default: str | None, choices: tuple[str, ...] | None = None) -> str | None:
        if key not in self.data:
            self.used.add(key)
            return default
        value = self.raw(key)
        if not isinstance(value, str):
            raise self.error(key, value, "expected a string")
        if choices is not None and value not in choices:
            raise self.error(key, value, f"must be one of {', '.join(choices)}")
        return value

    def boolean(self, key: str, default: bool) -> bool:
        if key not in self.data:
            self.used.add(key)
            return default
        value = self.raw(key)
        if not isinstance(value, bool):
            raise self.error(key, value, "expected true or false")
        return value

    def table(self, key: str) -> dict[str, Any]:
        if key not in self.data:
            self.used.add(key)
            return {}
        value = self.raw(key)
        if not isinstance(value, dict):
            raise self.error(key, value, "expected a table")
        return dict(value)

    def finite_list(self, key: str, n: int | None, *, positive: bool = False) -> list[float] | None:
        """A list of ``n`` finite numbers (None: any length), or None if the key is absent."""
        if not self.has(key):
            self.used.add(key)
            return None
        value = self.raw(key)
        if not isinstance(value, list) or not all(isinstance(v, int | float) and not isinstance(v, bool)
                                                  for v in value):
            raise self.error(key, value, "expected a list of numbers")
        vals = [float(v) for v in value]
        if n is not None and len(vals) != n:
            raise self.error(key, value, f"expected {n} values (one per parameter)")
        if not all(math.isfinite(v) for v in vals):
            raise self.error(key, value, "values must be finite")
        if positive and not all(v > 0 for v in vals):
            raise self.error(key, value, "values must be > 0")
        return vals

    def finish(self, allowed_extra: tuple[str, ...] = ()) -> None:
        unknown = sorted(set(self.data) - self.used - set(allowed_extra))
        if unknown:
            key = unknown[0]
            raise self.error(key, self.data[key], f"unknown key (known keys: {', '.join(sorted(self.used))})")


def show(value: Any) -> str:
    """A value as the messages show it."""
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return repr(value)


def quote(name: str) -> str:
    """A key as TOML writes it (a gain name holds a dot, so it is quoted)."""
    return f'"{name}"' if "." in name else name
