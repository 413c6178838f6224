"""Settings overridden from the command line for a study: `TABLE.KEY=VALUE` on a scenario.

A study that asks "what if the planner's margin were 0.5 s" flies the library's scenarios with one
setting changed, without editing the scenario files (they are the yardstick). Each override is
merged into the file's TOML table before validation (`load_scenario(path, overrides=...)`), so
it meets the same checks and the same errors as a value written in the file; VALUE is a TOML
value (`0.5`, `false`, `"time"`, `[1.0, 0.0, 0.0]`). Only the scenario's settings tables can be
overridden: not the UAVs, the name or the duration, which make a different scenario.
"""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Sequence
from typing import Any

from testbed.errors import InputError

SETTINGS_TABLES = ("environment", "sensors", "predictor", "separation", "planner")
"""The tables whose keys `--set` may change."""
FLAG = "--set"
"""The key a malformed override's error names (the flag of benchmarks/separation.py)."""


def parse_override(text: str) -> tuple[str, str, Any]:
    """(table, key, value) of one `TABLE.KEY=VALUE`.

    Raises:
        InputError: not of that form, a table outside SETTINGS_TABLES, or a VALUE that is not a
            TOML value (key FLAG).
    """
    head, sep, value_text = str(text).partition("=")
    table, dot, key = head.strip().partition(".")
    if not sep or not dot or not key or "." in key:
        raise InputError(f"expected TABLE.KEY=VALUE (e.g. planner.margin_s=0.5), got {text!r}", key=FLAG)
    if table not in SETTINGS_TABLES:
        raise InputError(f"expected a table among {', '.join(SETTINGS_TABLES)}, got {table!r} in {text!r}", key=FLAG)
    try:
        value = tomllib.loads(f"v = {value_text.strip()}")["v"]
    except (ValueError, RecursionError):  # TOMLDecodeError is a ValueError
        raise InputError(f"expected a TOML value after '=' (0.5, false, \"time\", [1, 2]), got {text!r}",
                         key=FLAG) from None
    return table, key, value


def apply_overrides(data: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """A copy of a scenario's TOML data with each override's value in its table."""
    out = copy.deepcopy(data)
    for text in overrides:
        table, key, value = parse_override(text)
        section = out.setdefault(table, {})
        if not isinstance(section, dict):
            raise InputError(f"expected [{table}] to be a table to set {key!r} in", key=FLAG)
        section[key] = value
    return out
