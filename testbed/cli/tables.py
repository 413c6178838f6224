"""The batch statistics on the terminal: report.tables' cells drawn as rich tables.

One table of the twelve columns when it fits the console; otherwise the two narrower tables of
report.tables.STACKED_PARTS, one above the other, each listing the scenarios with their
resolvers' rows below them (so that nothing is cut at 80 columns: names fold, numbers never do).
Every cell is a rich Text: a bracket in a scenario name is not markup.
"""

from __future__ import annotations

from typing import Any, Sequence

from rich.console import Console
from rich.table import Table
from rich.text import Text

from testbed.report.tables import STACKED_PARTS, TABLE_HEADERS, TEXT_COLUMNS, stacked_groups, table_cells

NAME_HEADER = "scenario\n  resolver"
"""The first column of a stacked table: a scenario's row, then its resolvers' rows indented."""

_UNBOUNDED = 100_000
"""A width to measure a table at its natural size (a measure is clamped to the width offered)."""


def _wide_table(cells: Sequence[Sequence[str]], title: str) -> Table:
    table = Table(title=Text(title))
    for i, h in enumerate(TABLE_HEADERS):
        text = i < TEXT_COLUMNS
        table.add_column(h, justify="left" if text else "right", no_wrap=not text, overflow="fold")
    for row in cells:
        table.add_row(*(Text(c) for c in row))
    return table


def _stacked_table(cells: Sequence[Sequence[str]], title: str, headers: Sequence[str]) -> Table:
    table = Table(title=Text(title))
    table.add_column(NAME_HEADER, justify="left", overflow="fold")
    for h in headers:
        table.add_column(h, justify="right", no_wrap=True)
    for scenario, rows in stacked_groups(cells, headers):
        table.add_row(Text(scenario, style="bold"), *([""] * len(headers)))
        for resolver, *values in rows:
            table.add_row(Text(f"  {resolver}"), *(Text(v) for v in values))
    return table


def stats_tables(console: Console, stats: Sequence[dict[str, Any]], title: str) -> list[Table]:
    """The tables that show group_stats on `console`: the wide one if it fits, else the stacked two."""
    cells = table_cells(stats)
    wide = _wide_table(cells, title)
    natural = console.measure(wide, options=console.options.update_width(_UNBOUNDED)).maximum
    if natural <= console.width:
        return [wide]
    return [_stacked_table(cells, f"{title}: {part}", headers) for part, headers in STACKED_PARTS]


def print_stats(console: Console, stats: Sequence[dict[str, Any]], title: str) -> None:
    """Print group_stats as stats_tables draws them, at the console's own width (a pipe: 80)."""
    for table in stats_tables(console, stats, title):
        console.print(table)
