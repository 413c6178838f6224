"""The report page of a batch: DIR/report/index.md with its figures and its table."""

from __future__ import annotations

from pathlib import Path

from testbed.report.figures import write_figures
from testbed.report.summary import group_stats, load_runs, summary_rows, write_summary_csv
from testbed.report.tables import markdown_table


def write_report(out_dir: str | Path) -> Path:
    """Figures and DIR/report/index.md for the batch in DIR; DIR/summary.csv when it has none (a
    batch's own summary, which lists unreadable results as failed rows, is kept).

    Returns:
        The path of index.md.
    """
    out = Path(out_dir)
    runs = load_runs(out)
    rows = summary_rows(runs)
    if not (out / "summary.csv").is_file():
        write_summary_csv(out, runs)
    rep = out / "report"
    paths = write_figures(rows, rep)
    stats = group_stats(rows)
    failed = [r for r in rows if r["status"] == "failed"]
    lines = [
        f"# Batch report: {out.name or out.resolve().name}",
        "",
        f"{len(rows)} runs in `{out}/runs` ({len(failed)} failed); one row per run in `summary.csv`.",
        "",
        "P(LoS) is the share of finished runs with at least one loss of separation, with its 95 % "
        "Wilson score interval; failed runs are counted apart and left out of every statistic. "
        "Min separation: minimum and median over runs of each run's smallest true 3-D distance. "
        "Mean delay: mean over runs of each run's mean arrival delay. Planner p50/p95: median over "
        "runs of each run's percentiles.",
        "",
        markdown_table(stats),
        "",
        "## Minimum separation per run", "", f"![minimum separation]({paths[0].name})", "",
        "## Separation margins", "", f"![separation margins]({paths[1].name})", "",
        "## Delay per resolver", "", f"![delay]({paths[2].name})", "",
        "## Planner time against the number of UAVs", "", f"![planner time]({paths[3].name})", "",
    ]
    if failed:
        lines += ["## Failed runs", ""]
        lines += [f"- {r['scenario']} seed {r['seed']} {r['resolver']}: {r['error']}" for r in failed]
        lines.append("")
    index = rep / "index.md"
    index.write_text("\n".join(lines), encoding="utf-8")
    return index
