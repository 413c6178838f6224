"""Batch statistics and the comparison report of a batch folder.

- `load_runs(DIR)`: the run metrics of DIR/runs/*.json;
- `summary_rows` / `write_summary_csv(DIR)`: DIR/summary.csv, one flattened row per run;
- `group_stats(rows)`: one statistics dict per (scenario, resolver);
- `wilson_interval(k, n)`: the 95 % Wilson score interval of a proportion;
- `write_report(DIR)`: PNG figures and DIR/report/index.md.

Statistics per (scenario, resolver), as the table and the index page show them:

- runs: every run with a JSON, failed ones included;
- LoS runs: runs with at least one loss of separation (`los_events > 0`), among the runs that
  finished (status other than "failed"); P(LoS) = LoS runs / finished runs, with its 95 %
  Wilson score interval (z = 1.959964). A failed run flew only part of its scenario, so it is
  counted as failed and left out of P(LoS) and of every other statistic;
- min separation: the minimum and the median over finished runs of each run's smallest true
  3-D distance (m);
- mean delay: the mean over finished runs of each run's mean arrival delay over its arrived UAVs
  (s; negative when UAVs arrive early);
- planner p50 / p95: the median over finished runs of each run's planner p50 and p95 (ms);
- infeasible: runs whose status is "infeasible"; failed: runs whose status is "failed".
"""

from __future__ import annotations

import csv
import json
import math
import os
import statistics
import tempfile
from pathlib import Path
from typing import Any, Iterable, Sequence

Z95 = 1.959963984540054
"""Two-sided 95 % standard normal quantile."""

SUMMARY_COLUMNS = (
    "scenario", "seed", "resolver", "avoidance", "status", "error", "particles", "n_uavs",
    "sim_time_s", "wall_time_s", "minimum_separation_m", "min_separation_m", "margin_m", "los_events",
    "closest_pair", "closest_at_s", "planner_calls", "planner_replans", "planner_p50_ms",
    "planner_p95_ms", "planner_max_ms", "predictor_p50_ms", "predictor_p95_ms", "arrived",
    "mean_delay_s", "max_delay_s", "first_collision_predicted_s", "rrd", "file",
)


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n.

    Returns:
        (low, high) in [0, 1]; (nan, nan) when n == 0.
    """
    if n <= 0:
        return float("nan"), float("nan")
    if not 0 <= k <= n:
        raise ValueError(f"expected 0 <= k <= n, got k={k}, n={n}")
    p = k / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    # at k = 0 and k = n the bound is exactly 0 or 1; rounding would leave it a hair inside
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def load_runs(out_dir: str | Path) -> list[dict[str, Any]]:
    """The metrics of DIR/runs/*.json, sorted by (scenario, resolver, seed).

    Temporary files of interrupted writes (dot files) are ignored; each dict gets "_file".
    """
    runs = []
    for path in sorted(Path(out_dir, "runs").glob("*.json")):
        if path.name.startswith("."):
            continue
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue  # atomic writes make this a foreign or damaged file: not a run of ours
        if not isinstance(data, dict) or "scenario" not in data or "seed" not in data:
            continue
        data["_file"] = str(path)
        runs.append(data)
    runs.sort(key=lambda m: (str(m["scenario"]), str(m.get("resolver")), int(m["seed"])))
    return runs


def _num(x: Any) -> float | None:
    if x is None or isinstance(x, bool):
        return None
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def flatten(m: dict[str, Any]) -> dict[str, Any]:
    """One summary row (SUMMARY_COLUMNS) from one run's metrics dict."""
    planner = m.get("planner") or {}
    predictor = m.get("predictor") or {}
    uavs = m.get("uavs") or []
    delays = [d for d in (_num(u.get("delay_s")) for u in uavs) if d is not None]
    pairs = [p for p in (m.get("pairs") or []) if _num(p.get("min_separation_m")) is not None]
    closest = min(pairs, key=lambda p: p["min_separation_m"]) if pairs else None
    sep, thr = _num(m.get("min_separation_m")), _num(m.get("minimum_separation_m"))
    return {
        "scenario": m.get("scenario"), "seed": m.get("seed"), "resolver": m.get("resolver"),
        "avoidance": m.get("avoidance"), "status": m.get("status"),
        "error": (m.get("error") or "").replace("\n", " ") or None,
        "particles": m.get("particles"), "n_uavs": len(uavs),
        "sim_time_s": m.get("sim_time_s"), "wall_time_s": m.get("wall_time_s"),
        "minimum_separation_m": thr, "min_separation_m": sep,
        "margin_m": round(sep - thr, 3) if sep is not None and thr is not None else None,
        "los_events": m.get("los_events"),
        "closest_pair": f"{closest['a']}-{closest['b']}" if closest else None,
        "closest_at_s": closest.get("at_s") if closest else None,
        "planner_calls": planner.get("calls"), "planner_replans": planner.get("replans"),
        "planner_p50_ms": planner.get("p50_ms"), "planner_p95_ms": planner.get("p95_ms"),
        "planner_max_ms": planner.get("max_ms"),
        "predictor_p50_ms": predictor.get("p50_ms"), "predictor_p95_ms": predictor.get("p95_ms"),
        "arrived": sum(1 for u in uavs if u.get("arrival_s") is not None),
        "mean_delay_s": round(statistics.fmean(delays), 3) if delays else None,
        "max_delay_s": round(max(delays), 3) if delays else None,
        "first_collision_predicted_s": m.get("first_collision_predicted_s"),
        "rrd": m.get("rrd"), "file": m.get("_file"),
    }


def summary_rows(runs: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Flattened rows of the given run metrics."""
    return [flatten(m) for m in runs]


def write_summary_csv(out_dir: str | Path) -> Path:
    """Write DIR/summary.csv (atomically) from DIR/runs/*.json; returns its path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = summary_rows(load_runs(out))
    path = out / "summary.csv"
    fd, tmp = tempfile.mkstemp(prefix=".summary.csv.", dir=out)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=SUMMARY_COLUMNS)
            w.writeheader()
            for r in rows:
                w.writerow({k: ("" if r[k] is None else r[k]) for k in SUMMARY_COLUMNS})
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _median(xs: Sequence[float]) -> float | None:
    return statistics.median(xs) if xs else None


def group_stats(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Statistics per (scenario, resolver) of flattened rows (see the module docstring).

    Returns:
        Dicts sorted by scenario, then resolver (paper, fcfs, none, others by name), with keys scenario, resolver, runs, finished,
        los_runs, p_los, p_los_low, p_los_high, min_sep_min_m, min_sep_median_m, mean_delay_s,
        planner_p50_ms, planner_p95_ms, infeasible, failed (None where there is no data).
    """
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((str(r["scenario"]), str(r["resolver"])), []).append(r)
    out = []
    rank = {"paper": 0, "fcfs": 1, "none": 2}
    order = sorted(groups, key=lambda k: (k[0], rank.get(k[1], 9), k[1]))
    for (scenario, resolver), rs in ((k, groups[k]) for k in order):
        done = [r for r in rs if r["status"] != "failed"]
        los = sum(1 for r in done if (r["los_events"] or 0) > 0)
        n = len(done)
        lo, hi = wilson_interval(los, n)
        seps = [r["min_separation_m"] for r in done if _num(r["min_separation_m"]) is not None]
        delays = [r["mean_delay_s"] for r in done if _num(r["mean_delay_s"]) is not None]
        p50 = [r["planner_p50_ms"] for r in done if _num(r["planner_p50_ms"]) is not None]
        p95 = [r["planner_p95_ms"] for r in done if _num(r["planner_p95_ms"]) is not None]
        out.append({
            "scenario": scenario, "resolver": resolver, "runs": len(rs), "finished": n, "los_runs": los,
            "p_los": los / n if n else None, "p_los_low": lo if n else None, "p_los_high": hi if n else None,
            "min_sep_min_m": min(seps) if seps else None, "min_sep_median_m": _median(seps),
            "mean_delay_s": statistics.fmean(delays) if delays else None,
            "planner_p50_ms": _median(p50), "planner_p95_ms": _median(p95),
            "infeasible": sum(1 for r in rs if r["status"] == "infeasible"),
            "failed": sum(1 for r in rs if r["status"] == "failed"),
        })
    return out


TABLE_HEADERS = ("scenario", "resolver", "runs", "LoS", "P(LoS) [95% CI]", "sep min", "sep med",
                 "delay s", "plan p50", "plan p95", "infeas", "failed")
"""Columns: LoS = LoS runs / finished runs; sep min/med in m; plan p50/p95 in ms."""


def _f(x: float | None, fmt: str = ".1f") -> str:
    return "-" if x is None else format(x, fmt)


def table_cells(stats: Sequence[dict[str, Any]]) -> list[list[str]]:
    """The table's rows as strings, in the order of TABLE_HEADERS."""
    cells = []
    for g in stats:
        p = "-" if g["p_los"] is None else f"{g['p_los']:.2f} [{g['p_los_low']:.2f},{g['p_los_high']:.2f}]"
        cells.append([g["scenario"], g["resolver"], str(g["runs"]), f"{g['los_runs']}/{g['finished']}", p,
                      _f(g["min_sep_min_m"]), _f(g["min_sep_median_m"]), _f(g["mean_delay_s"]),
                      _f(g["planner_p50_ms"], ".2f"), _f(g["planner_p95_ms"], ".2f"),
                      str(g["infeasible"]), str(g["failed"])])
    return cells


def rich_table(stats: Sequence[dict[str, Any]], title: str = "batch summary"):
    """A rich Table of group_stats."""
    from rich.table import Table

    table = Table(title=title)
    for i, h in enumerate(TABLE_HEADERS):
        table.add_column(h, justify="left" if i < 2 else "right", no_wrap=True)
    for row in table_cells(stats):
        table.add_row(*row)
    return table


def markdown_table(stats: Sequence[dict[str, Any]]) -> str:
    """group_stats as a Markdown table."""
    lines = ["| " + " | ".join(TABLE_HEADERS) + " |",
             "|" + "|".join("---" if i < 2 else "---:" for i in range(len(TABLE_HEADERS))) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in table_cells(stats)]
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------
# figures

FIGURES = ("min_separation.png", "margins.png", "delay.png", "planner_time.png")


def _resolver_order(rows: Sequence[dict[str, Any]]) -> list[str]:
    known = ["paper", "fcfs", "none"]
    seen = {str(r["resolver"]) for r in rows}
    return [r for r in known if r in seen] + sorted(seen - set(known))


def write_figures(rows: Sequence[dict[str, Any]], fig_dir: str | Path) -> list[Path]:
    """Write the four PNG figures of the report into fig_dir; returns their paths (FIGURES order)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    fig_dir = Path(fig_dir)
    fig_dir.mkdir(parents=True, exist_ok=True)
    done = [r for r in rows if r["status"] != "failed"]
    scenarios = sorted({str(r["scenario"]) for r in rows}) or ["(no runs)"]
    resolvers = _resolver_order(rows)
    colours = {r: plt.get_cmap("tab10")(i) for i, r in enumerate(resolvers)}
    paths = []

    # 1. minimum separation per run, one panel per scenario, one colour per resolver
    fig, axes = plt.subplots(len(scenarios), 1, figsize=(8, 2.6 * len(scenarios) + 0.6), squeeze=False)
    for ax, sc in zip(axes[:, 0], scenarios):
        rs = [r for r in done if r["scenario"] == sc and _num(r["min_separation_m"]) is not None]
        for k, res in enumerate(resolvers):
            pts = [(int(r["seed"]), r["min_separation_m"]) for r in rs if r["resolver"] == res]
            if pts:
                xs, ys = zip(*pts)
                off = (k - (len(resolvers) - 1) / 2) * 0.15
                ax.scatter([x + off for x in xs], ys, s=14, color=colours[res], label=res)
        thr = {r["minimum_separation_m"] for r in rs if r["minimum_separation_m"] is not None}
        for t in sorted(thr):
            ax.axhline(t, color="red", lw=1, ls="--", label=f"threshold {t:g} m")
        ax.set_title(sc)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_ylim(bottom=0.0)
        ax.set_xlabel("seed")
        ax.set_ylabel("min separation (m)")
        if rs:
            ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    paths.append(fig_dir / FIGURES[0])
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    # 2. distribution of separation margins (min separation - threshold) per resolver
    fig, ax = plt.subplots(figsize=(8, 4))
    margins = {res: [r["margin_m"] for r in done if r["resolver"] == res and _num(r["margin_m"]) is not None]
               for res in resolvers}
    allm = [m for ms in margins.values() for m in ms]
    if allm:
        lo, hi = min(allm), max(allm)
        bins = 30 if hi > lo else 1
        for res, ms in margins.items():
            if ms:
                ax.hist(ms, bins=bins, range=(lo, hi if hi > lo else lo + 1.0), histtype="step", lw=1.5,
                        color=colours[res], label=f"{res} ({len(ms)} runs)")
        ax.legend(fontsize=8)
    ax.axvline(0.0, color="red", lw=1, ls="--")
    ax.set_xlabel("separation margin: min separation - threshold (m); < 0 is a loss of separation")
    ax.set_ylabel("runs")
    ax.set_title("separation margins, all scenarios")
    fig.tight_layout()
    paths.append(fig_dir / FIGURES[1])
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    # 3. mean arrival delay per run, per scenario and resolver
    fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(scenarios) * len(resolvers)), 4))
    data, labels, cols = [], [], []
    for sc in scenarios:
        for res in resolvers:
            ds = [r["mean_delay_s"] for r in done
                  if r["scenario"] == sc and r["resolver"] == res and _num(r["mean_delay_s"]) is not None]
            if ds:
                data.append(ds)
                labels.append(f"{sc}\n{res}")
                cols.append(colours[res])
    if data:
        bp = ax.boxplot(data, patch_artist=True)
        ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7)
        for patch, c in zip(bp["boxes"], cols):
            patch.set_facecolor(c)
            patch.set_alpha(0.5)
    ax.axhline(0.0, color="grey", lw=0.8)
    ax.set_ylabel("mean arrival delay per run (s)")
    ax.set_title("delay per resolver")
    fig.tight_layout()
    paths.append(fig_dir / FIGURES[2])
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    # 4. planner time against the number of UAVs
    fig, ax = plt.subplots(figsize=(7, 4))
    for k, res in enumerate(resolvers):
        for key, marker in (("planner_p50_ms", "o"), ("planner_p95_ms", "^")):
            pts = [(r["n_uavs"], r[key]) for r in done if r["resolver"] == res and _num(r[key]) is not None]
            if pts:
                xs, ys = zip(*pts)
                off = (k - (len(resolvers) - 1) / 2) * 0.12
                ax.scatter([x + off for x in xs], ys, s=14, marker=marker, color=colours[res],
                           alpha=0.7, label=f"{res} {key.split('_')[1]}")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("UAVs in the scenario")
    ax.set_ylabel("planner time per call (ms)")
    ax.set_title("planner time (per-run p50 and p95)")
    if done:
        ax.legend(fontsize=7)
    fig.tight_layout()
    paths.append(fig_dir / FIGURES[3])
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths


def write_report(out_dir: str | Path) -> Path:
    """Figures and DIR/report/index.md for the batch in DIR; refreshes DIR/summary.csv.

    Returns:
        The path of index.md.
    """
    out = Path(out_dir)
    runs = load_runs(out)
    rows = summary_rows(runs)
    write_summary_csv(out)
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
