"""Reading finished runs back: summary rows and CSV and grouped statistics (summary), tables as
plain cells and Markdown (tables), figures (figures), the report page (page), and the figures of
one run (run_plots). No terminal library here: the command line draws the tables."""

from testbed.report.figures import FIGURES, write_figures
from testbed.report.page import write_report
from testbed.report.summary import (SUMMARY_COLUMNS, finite_or_none, flatten, group_stats, load_runs, summary_rows,
                                    wilson_interval, write_summary_csv)
from testbed.report.tables import STACKED_PARTS, TABLE_HEADERS, TEXT_COLUMNS, markdown_table, stacked_groups, table_cells

__all__ = ["FIGURES", "STACKED_PARTS", "SUMMARY_COLUMNS", "TABLE_HEADERS", "TEXT_COLUMNS", "finite_or_none",
           "flatten", "group_stats", "load_runs", "markdown_table", "stacked_groups", "summary_rows", "table_cells",
           "wilson_interval", "write_figures", "write_report", "write_summary_csv"]
