"""Reading finished runs back: summary rows and CSV, grouped statistics, tables, figures."""

from testbed.report.summary import (FIGURES, SUMMARY_COLUMNS, flatten, group_stats, load_runs, markdown_table,
                                    rich_table, summary_rows, table_cells, wilson_interval, write_figures,
                                    write_report, write_summary_csv)

__all__ = ["FIGURES", "SUMMARY_COLUMNS", "flatten", "group_stats", "load_runs", "markdown_table", "rich_table",
           "summary_rows", "table_cells", "wilson_interval", "write_figures", "write_report", "write_summary_csv"]
