"""The statistics of a batch as a table: plain string cells and Markdown (no terminal library).

`table_cells(group_stats(...))` gives one row of strings per (scenario, resolver) in the order
of TABLE_HEADERS; `markdown_table` is the index page's table. A terminal too narrow for the
twelve columns shows the same cells as the two narrower tables of STACKED_PARTS, one above the
other (`stacked_groups` arranges their rows); the command line draws them.
"""

from __future__ import annotations

from typing import Any, Sequence

TABLE_HEADERS = ("scenario", "resolver", "runs", "LoS", "P(LoS) [95% CI]", "sep min", "sep med",
                 "delay s", "plan p50", "plan p95", "infeas", "failed")
"""Columns: LoS = LoS runs / finished runs; sep min/med in m; plan p50/p95 in ms."""

TEXT_COLUMNS = 2
"""The first TEXT_COLUMNS columns (scenario, resolver) are names (left-aligned); the rest numbers."""

STACKED_PARTS = (
    ("runs and separation (m)", ("runs", "LoS", "P(LoS) [95% CI]", "sep min", "sep med")),
    ("delay (s), planner time (ms), failures", ("delay s", "plan p50", "plan p95", "infeas", "failed")),
)
"""(title, columns) of the two narrower tables that hold the twelve columns when they do not fit
side by side: each lists the scenarios, each scenario followed by its resolvers' rows."""


def _fmt(x: float | None, fmt: str = ".1f") -> str:
    return "-" if x is None else format(x, fmt)


def table_cells(stats: Sequence[dict[str, Any]]) -> list[list[str]]:
    """The table's rows as strings, in the order of TABLE_HEADERS."""
    cells = []
    for g in stats:
        p = "-" if g["p_los"] is None else f"{g['p_los']:.2f} [{g['p_los_low']:.2f},{g['p_los_high']:.2f}]"
        cells.append([g["scenario"], g["resolver"], str(g["runs"]), f"{g['los_runs']}/{g['finished']}", p,
                      _fmt(g["min_sep_min_m"]), _fmt(g["min_sep_median_m"]), _fmt(g["mean_delay_s"]),
                      _fmt(g["planner_p50_ms"], ".2f"), _fmt(g["planner_p95_ms"], ".2f"),
                      str(g["infeasible"]), str(g["failed"])])
    return cells


def stacked_groups(cells: Sequence[Sequence[str]],
                   headers: Sequence[str]) -> list[tuple[str, list[list[str]]]]:
    """table_cells rows grouped by scenario, in their order, for one table of STACKED_PARTS.

    Returns:
        [(scenario, [[resolver, *the cells of `headers`], ...]), ...]; `headers` is a subset of
        TABLE_HEADERS after the first TEXT_COLUMNS.
    """
    index = [TABLE_HEADERS.index(h) for h in headers]
    groups: list[tuple[str, list[list[str]]]] = []
    for row in cells:
        if not groups or groups[-1][0] != row[0]:
            groups.append((row[0], []))
        groups[-1][1].append([row[1], *(row[i] for i in index)])
    return groups


def _markdown_cell(text: str) -> str:
    return text.replace("|", "\\|")  # a pipe in a scenario name would split the row


def markdown_table(stats: Sequence[dict[str, Any]]) -> str:
    """group_stats as a Markdown table."""
    lines = ["| " + " | ".join(TABLE_HEADERS) + " |",
             "|" + "|".join("---" if i < TEXT_COLUMNS else "---:" for i in range(len(TABLE_HEADERS))) + "|"]
    lines += ["| " + " | ".join(_markdown_cell(c) for c in row) + " |" for row in table_cells(stats)]
    return "\n".join(lines)
