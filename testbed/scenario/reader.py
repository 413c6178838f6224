"""Reading one TOML table of a scenario: typed values, each checked against its limit.

Every error is an `InputError` naming the file, the full key (`uav[2].altitude_m`) and what was
expected, and showing the value received. Messages are plain text that reads the same through a
markup-rendering console: no bracketed words (only intervals and keys, whose brackets open on a
digit, a sign or a quote).
"""

from __future__ import annotations

import math
from typing import Any

from testbed.errors import InputError
from testbed.scenario.limits import RANGES, Range

SHOWN_CHARS = 60
"""Longest value shown in a message (characters); longer ones are cut and their length given."""


def show(value: Any) -> str:
    """A received value as a message shows it: TOML spelling for booleans and numbers (also inside
    lists), repr for strings, cut to SHOWN_CHARS."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, int) and value.bit_length() > 64:
        return f"an integer of about {int(value.bit_length() * math.log10(2)) + 1} digits"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, (list, tuple)):
        inner = ", ".join(show(x) for x in value[:SHOWN_CHARS])
        text = f"[{inner}]"
        size = f"{len(value)} items"
    else:
        text = str(value) if isinstance(value, int) else repr(value)
        size = f"{len(value) if isinstance(value, str) else len(text)} characters"
    if len(text) > SHOWN_CHARS:
        text = f"{text[:SHOWN_CHARS]}... ({size})"
    return text


def describe(value: Any) -> str:
    """A value with its type, for messages about a wrong type ("string 'fast'")."""
    if isinstance(value, bool):
        return f"boolean {show(value)}"
    if isinstance(value, (int, float)):
        return f"number {show(value)}"
    if isinstance(value, str):
        return f"string {show(value)}"
    if isinstance(value, list):
        return f"a list of {len(value)} items"
    if isinstance(value, dict):
        return "a table"
    return f"a {type(value).__name__} {show(value)}"


def as_float(value: int | float) -> float:
    """float(value), with integers too large for a float as +-inf (no OverflowError)."""
    try:
        return float(value)
    except OverflowError:
        return math.copysign(math.inf, value)


class TableReader:
    """Reads one table of a scenario file.

    Args:
        file: the file's name, for messages.
        table: the parsed TOML table.
        prefix: the table's full key with its dot ("uav[2]." for the third UAV, "" at the top).
        rule_prefix: the generic prefix under which limits.RANGES lists its keys ("uav.");
            default: prefix.
    """

    def __init__(self, file: str, table: dict[str, Any], prefix: str = "", rule_prefix: str | None = None):
        self.file = file
        self.table = table
        self.prefix = prefix
        self.rule_prefix = prefix if rule_prefix is None else rule_prefix

    def key(self, name: str) -> str:
        return f"{self.prefix}{name}"

    def limit(self, name: str) -> Range | None:
        """The accepted interval of key `name` (limits.RANGES), if it has one."""
        return RANGES.get(f"{self.rule_prefix}{name}")

    def error(self, name: str, message: str) -> InputError:
        return InputError(message, file=self.file, key=self.key(name))

    def check_known(self, known: set[str]) -> None:
        unknown = sorted(set(self.table) - known)
        if unknown:
            raise self.error(unknown[0], f"unknown key; expected one of {', '.join(sorted(known))}")

    def raw(self, name: str, default: Any = None, required: bool = False) -> Any:
        if name not in self.table:
            if required:
                raise self.error(name, "missing required key")
            return default
        return self.table[name]

    def within(self, name: str, value: float, what: str = "a number") -> None:
        """Refuse `value` outside the key's interval, naming the interval and its reason."""
        rng = self.limit(name)
        if rng is not None and not rng.contains(value):
            raise self.error(name, f"expected {what} in {rng.text()} ({rng.why}), got {show(value)}")

    def number(self, name: str, default: float | None = None, *, required: bool = False) -> float:
        """A finite number (an integer is accepted) within the key's interval."""
        value = self.raw(name, default, required)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f"expected a number, got {describe(value)}")
        x = as_float(value)
        if not math.isfinite(x):
            if isinstance(value, int):
                self.within(name, value)
            raise self.error(name, f"expected a finite number, got {show(value)}")
        self.within(name, x)
        return x

    def integer(self, name: str, default: int | None = None, *, required: bool = False) -> int:
        """An integer within the key's interval (compared exactly, however large)."""
        value = self.raw(name, default, required)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"expected an integer, got {describe(value)}")
        self.within(name, value, "an integer")
        return value

    def string(self, name: str, default: str | None = None, *, required: bool = False,
               choices: tuple[str, ...] | None = None) -> str:
        value = self.raw(name, default, required)
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, got {describe(value)}")
        if choices is not None and value not in choices:
            raise self.error(name, f"expected one of {', '.join(repr(c) for c in choices)}, got {show(value)}")
        return value

    def boolean(self, name: str, default: bool | None = None, *, required: bool = False) -> bool:
        value = self.raw(name, default, required)
        if not isinstance(value, bool):
            raise self.error(name, f"expected true or false, got {describe(value)}")
        return value

    def vector(self, name: str, length: int, default: tuple[float, ...] | None = None) -> tuple[float, ...]:
        """A list of `length` finite numbers."""
        value = self.raw(name, default)
        if not isinstance(value, (list, tuple)) or len(value) != length:
            raise self.error(name, f"expected a list of {length} numbers, got {describe(value)}")
        if not all(is_finite_number(x) for x in value):
            raise self.error(name, f"expected a list of {length} finite numbers, got {show(value)}")
        return tuple(float(x) for x in value)

    def table_of(self, name: str) -> "TableReader":
        """The sub-table `name` (empty when absent)."""
        value = self.table.get(name, {})
        if not isinstance(value, dict):
            raise self.error(name, f"expected a table, got {describe(value)}")
        return TableReader(self.file, value, f"{self.key(name)}.")


def is_finite_number(x: Any) -> bool:
    """True for an int or float (not a bool) that is finite as a float."""
    return not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(as_float(x))
