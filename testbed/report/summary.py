"""Reading a batch folder back: its runs, the summary rows and CSV, the grouped statistics.

- `load_runs(DIR)`: the run metrics of DIR/runs/*.json;
- `summary_rows` / `write_summary_csv(DIR)`: DIR/summary.csv, one flattened row per run;
- `group_stats(rows)`: one statistics dict per (scenario, resolver);
- `wilson_interval(k, n)`: the 95 % Wilson score interval of a proportion (scipy).

The tables of these statistics are in `report.tables`, the figures in `report.figures`, the
report page (DIR/report/index.md) in `report.page`.

Statistics per (scenario, resolver), as the table and the index page show them:

- runs: every run with a JSON, failed ones included;
- LoS runs: runs with at least one loss of separation (`los_events > 0`), among the runs that
  finished (status other than "failed"); P(LoS) = LoS runs / finished runs, with its 95 %
  Wilson score interval (scipy's `binomtest(k, n).proportion_ci(method="wilson")`). A failed
  run flew only part of its scenario, so it is counted as failed and left out of P(LoS) and of
  every other statistic;
- min separation: the minimum and the median over finished runs of each run's smallest true
  3-D distance (m);
- mean delay: the mean over finished runs of each run's mean arrival delay over its arrived UAVs
  (s; negative when UAVs arrive early);
- planner p50 / p95: the median over finished runs of each run's planner p50 and p95 (ms);
- infeasible: runs whose status is "infeasible"; failed: runs whose status is "failed".
"""

from __future__ import annotations

import csv
import io
import json
import math
import statistics
from pathlib import Path
from typing import Any, Iterable, Sequence

from testbed.run.files import write_text_atomic

SUMMARY_COLUMNS = (
    "scenario", "seed", "resolver", "avoidance", "status", "error", "particles", "n_uavs",
    "sim_time_s", "wall_time_s", "minimum_separation_m", "min_separation_m", "margin_m", "los_events",
    "closest_pair", "closest_at_s", "planner_calls", "planner_replans", "planner_p50_ms",
    "planner_p95_ms", "planner_max_ms", "predictor_p50_ms", "predictor_p95_ms", "arrived",
    "mean_delay_s", "max_delay_s", "first_collision_predicted_s", "rrd", "file",
)


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (two-sided, `confidence` level).

    Returns:
        (low, high) in [0, 1], exactly 0 at k = 0 and exactly 1 at k = n; (nan, nan) when
        n == 0 (no finished run: no proportion to bound).
    """
    if n <= 0:
        return float("nan"), float("nan")
    if not 0 <= k <= n:
        raise ValueError(f"expected 0 <= k <= n, got k={k}, n={n}")
    from scipy.stats import binomtest  # here: writing summary.csv needs no scipy

    ci = binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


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


def finite_or_none(x: Any) -> float | None:
    """x as a float when it is a finite number (not a bool), else None."""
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
    delays = [d for d in (finite_or_none(u.get("delay_s")) for u in uavs) if d is not None]
    pairs = [p for p in (m.get("pairs") or []) if finite_or_none(p.get("min_separation_m")) is not None]
    closest = min(pairs, key=lambda p: p["min_separation_m"]) if pairs else None
    sep, thr = finite_or_none(m.get("min_separation_m")), finite_or_none(m.get("minimum_separation_m"))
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


def write_summary_csv(out_dir: str | Path, runs: Iterable[dict[str, Any]] | None = None) -> Path:
    """Write DIR/summary.csv atomically (mode 0644 under umask 022) and return its path.

    Args:
        out_dir: the batch folder DIR.
        runs: the metrics dicts to list, one row each; default: DIR/runs/*.json (`load_runs`).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO(newline="")
    writer = csv.DictWriter(buf, fieldnames=SUMMARY_COLUMNS)
    writer.writeheader()
    for r in summary_rows(load_runs(out) if runs is None else runs):
        writer.writerow({k: ("" if r[k] is None else r[k]) for k in SUMMARY_COLUMNS})
    return write_text_atomic(out / "summary.csv", buf.getvalue())


def _median(xs: Sequence[float]) -> float | None:
    return statistics.median(xs) if xs else None


def group_stats(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Statistics per (scenario, resolver) of flattened rows (see the module docstring).

    Returns:
        Dicts sorted by scenario, then resolver (paper, draft, fcfs, none, others by name), with keys scenario, resolver, runs, finished,
        los_runs, p_los, p_los_low, p_los_high, min_sep_min_m, min_sep_median_m, mean_delay_s,
        planner_p50_ms, planner_p95_ms, infeasible, failed (None where there is no data).
    """
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((str(r["scenario"]), str(r["resolver"])), []).append(r)
    out = []
    rank = {"paper": 0, "draft": 1, "fcfs": 2, "none": 3}
    order = sorted(groups, key=lambda k: (k[0], rank.get(k[1], 9), k[1]))
    for (scenario, resolver), rs in ((k, groups[k]) for k in order):
        done = [r for r in rs if r["status"] != "failed"]
        los = sum(1 for r in done if (r["los_events"] or 0) > 0)
        n = len(done)
        lo, hi = wilson_interval(los, n)
        seps = [r["min_separation_m"] for r in done if finite_or_none(r["min_separation_m"]) is not None]
        delays = [r["mean_delay_s"] for r in done if finite_or_none(r["mean_delay_s"]) is not None]
        p50 = [r["planner_p50_ms"] for r in done if finite_or_none(r["planner_p50_ms"]) is not None]
        p95 = [r["planner_p95_ms"] for r in done if finite_or_none(r["planner_p95_ms"]) is not None]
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
