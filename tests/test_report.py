"""Batch statistics against hand computations, summary.csv, and the report's figures."""

from __future__ import annotations

import csv
import math
import statistics

import numpy as np
import pytest

from testbed.run.metrics import write_json_atomic
from testbed.report import (FIGURES, flatten, group_stats, load_runs, markdown_table, summary_rows,
                            wilson_interval, write_report, write_summary_csv)


def _metrics(scenario, seed, resolver, *, sep, los=0, status=None, delays=(1.0, 3.0), p50=2.0, p95=5.0,
             n_uavs=2, threshold=20.0, error=None):
    """A run's metrics dict in the shape of interfaces.md."""
    if status is None:
        status = "los" if los else "ok"
    ids = [f"UAV{i + 1}" for i in range(n_uavs)]
    return {
        "scenario": scenario, "seed": seed, "resolver": resolver, "avoidance": resolver != "none",
        "status": status, "error": error, "sim_time_s": 60.0, "wall_time_s": 1.0,
        "minimum_separation_m": threshold, "min_separation_m": sep, "los_events": los,
        "pairs": [] if sep is None else [{"a": ids[0], "b": ids[1], "min_separation_m": sep, "at_s": 30.0}],
        "planner": {"calls": 10, "replans": 2, "p50_ms": p50, "p95_ms": p95, "max_ms": None if p95 is None else p95 + 1},
        "predictor": {"p50_ms": 8.0, "p95_ms": 11.0},
        "uavs": [{"id": u, "arrival_s": None if d is None else 50.0 + d, "nominal_arrival_s": 50.0,
                  "delay_s": d, "path_m": 1000.0} for u, d in zip(ids, list(delays) + [None] * n_uavs)],
        "rrd": None, "particles": 200,
    }


def _wilson_by_quadratic(k, n, z=1.959963984540054):
    """The Wilson interval as the roots in p of (k/n - p)^2 = z^2 p (1 - p) / n."""
    ph = k / n
    roots = np.roots([1 + z * z / n, -(2 * ph + z * z / n), ph * ph])
    return tuple(sorted(float(np.real(r)) for r in roots))


@pytest.mark.parametrize("k,n", [(0, 10), (1, 10), (3, 9), (5, 10), (10, 10), (7, 100), (1, 1)])
def test_wilson_matches_the_quadratic(k, n):
    lo, hi = wilson_interval(k, n)
    qlo, qhi = _wilson_by_quadratic(k, n)
    assert lo == pytest.approx(max(qlo, 0.0), abs=1e-9) and hi == pytest.approx(min(qhi, 1.0), abs=1e-9)
    assert 0.0 <= lo <= k / n <= hi <= 1.0


def test_wilson_known_values():
    # tabulated 95 % Wilson intervals
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_interval(1, 10) == pytest.approx((0.0179, 0.4042), abs=1e-4)
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert all(math.isnan(x) for x in wilson_interval(0, 0))
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


@pytest.fixture()
def fabricated(tmp_path):
    """ring: 10 paper runs (3 with LoS, one of them infeasible; one failed), 4 none runs."""
    out = tmp_path / "b"
    seps = [35.0, 18.0, 41.0, 12.5, 29.0, 50.0, 19.9, 33.0, 27.0]
    los = [0, 1, 0, 2, 0, 0, 1, 0, 0]
    for seed, (s, n_los) in enumerate(zip(seps, los)):
        status = "infeasible" if seed == 3 else None
        delays = (seed * 1.0, seed * 2.0 + 1.0) if seed != 5 else (4.0, None)  # seed 5: one UAV not arrived
        m = _metrics("ring", seed, "paper", sep=s, los=n_los, status=status, delays=delays,
                     p50=1.0 + seed, p95=10.0 + seed, n_uavs=4)
        write_json_atomic(out / "runs" / f"ring-s{seed}-paper.json", m)
    failed = _metrics("ring", 9, "paper", sep=None, status="failed", delays=(), p50=None, p95=None,
                      n_uavs=4, error="timeout: the run passed 60 s and was killed")
    write_json_atomic(out / "runs" / "ring-s9-paper.json", failed)
    for seed, s in enumerate([5.0, 8.0, 25.0, 15.0]):
        write_json_atomic(out / "runs" / f"ring-s{seed}-none.json",
                          _metrics("ring", seed, "none", sep=s, los=int(s < 20.0), delays=(0.0, 0.0),
                                   p50=None, p95=None, n_uavs=4))
    (out / "runs" / ".ring-s10-paper.json.tmp").write_text("{")  # an interrupted write: ignored
    return out, seps, los


def test_group_stats_by_hand(fabricated):
    out, seps, los = fabricated
    stats = {g["resolver"]: g for g in group_stats(summary_rows(load_runs(out)))}
    g = stats["paper"]
    assert g["runs"] == 10 and g["finished"] == 9 and g["failed"] == 1 and g["infeasible"] == 1
    assert g["los_runs"] == 3  # the infeasible run with losses counts as a LoS run
    assert g["p_los"] == pytest.approx(3 / 9)
    # Wilson 3/9 by hand: centre (p + z^2/2n)/(1 + z^2/n), half width z/(1+z^2/n) sqrt(p(1-p)/n + z^2/4n^2)
    z = 1.959963984540054
    p, n = 3 / 9, 9
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    assert (g["p_los_low"], g["p_los_high"]) == pytest.approx((c - h, c + h))
    assert (round(g["p_los_low"], 4), round(g["p_los_high"], 4)) == (0.1206, 0.6458)
    assert g["min_sep_min_m"] == 12.5
    assert g["min_sep_median_m"] == 29.0  # sorted: 12.5 18 19.9 27 29 33 35 41 50
    run_means = [(s * 1.0 + s * 2.0 + 1.0) / 2 for s in range(9) if s != 5] + [4.0]
    assert g["mean_delay_s"] == pytest.approx(statistics.fmean(run_means))
    assert g["planner_p50_ms"] == 5.0 and g["planner_p95_ms"] == 14.0  # medians of 1..9 and 10..18
    gn = stats["none"]
    assert (gn["runs"], gn["finished"], gn["los_runs"], gn["failed"]) == (4, 4, 3, 0)
    assert gn["min_sep_median_m"] == pytest.approx(11.5)
    assert gn["planner_p50_ms"] is None and gn["mean_delay_s"] == 0.0
    table = markdown_table(list(stats.values()))
    assert "| 3/9 |" in table and "0.33 [0.12,0.65]" in table and "| 3/4 |" in table


def test_summary_csv_rows(fabricated):
    out, seps, _ = fabricated
    path = write_summary_csv(out)
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 14
    by = {(r["resolver"], int(r["seed"])): r for r in rows}
    r3 = by[("paper", 3)]
    assert r3["status"] == "infeasible" and r3["los_events"] == "2"
    assert float(r3["min_separation_m"]) == 12.5 and float(r3["margin_m"]) == -7.5
    assert float(r3["mean_delay_s"]) == 5.0 and float(r3["max_delay_s"]) == 7.0 and r3["n_uavs"] == "4"
    assert r3["planner_p50_ms"] == "4.0" and r3["closest_pair"] == "UAV1-UAV2"
    r5 = by[("paper", 5)]
    assert r5["arrived"] == "1" and float(r5["mean_delay_s"]) == 4.0
    r9 = by[("paper", 9)]
    assert r9["status"] == "failed" and r9["error"].startswith("timeout") and r9["min_separation_m"] == ""


def test_flatten_tolerates_missing_sections():
    row = flatten({"scenario": "x", "seed": 0, "resolver": "paper", "status": "failed", "error": "E\nF"})
    assert row["error"] == "E F" and row["n_uavs"] == 0 and row["mean_delay_s"] is None


def test_report_writes_its_figures(fabricated):
    out, _, _ = fabricated
    index = write_report(out)
    assert index == out / "report" / "index.md"
    text = index.read_text()
    for name in FIGURES:
        data = (out / "report" / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
        assert f"]({name})" in text
    assert "| ring | paper | 10 | 3/9 |" in text
    assert "ring seed 9 paper: timeout" in text
    assert (out / "summary.csv").is_file()


def test_report_with_only_failed_runs(tmp_path):
    out = tmp_path / "b"
    write_json_atomic(out / "runs" / "x-s0-paper.json",
                      _metrics("x", 0, "paper", sep=None, status="failed", delays=(), error="boom"))
    index = write_report(out)
    assert "| x | paper | 1 | 0/0 | - |" in index.read_text()
    assert all((out / "report" / n).is_file() for n in FIGURES)


def _wilson_closed_form(k, n, z=1.959963984540054):
    """The Wilson score interval as written by hand before scipy's binomtest took it over."""
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (0.0 if k == 0 else max(0.0, centre - half)), (1.0 if k == n else min(1.0, centre + half))


def test_wilson_from_scipy_equals_the_closed_form():
    worst = 0.0
    for n in range(1, 121):
        for k in range(n + 1):
            lo, hi = wilson_interval(k, n)
            clo, chi = _wilson_closed_form(k, n)
            worst = max(worst, abs(lo - clo), abs(hi - chi))
            assert isinstance(lo, float) and isinstance(hi, float)
        assert wilson_interval(0, n)[0] == 0.0 and wilson_interval(n, n)[1] == 1.0  # exact ends
    assert worst < 1e-12, worst
    assert wilson_interval(3, 9, confidence=0.99)[0] < wilson_interval(3, 9)[0]  # wider at 99 %


def test_group_with_no_finished_run_has_no_interval():
    rows = summary_rows([_metrics("x", 0, "paper", sep=None, status="failed", delays=(), error="boom")])
    (g,) = group_stats(rows)
    assert g["finished"] == 0 and g["p_los"] is None and g["p_los_low"] is None and g["p_los_high"] is None


def test_summary_csv_is_created_with_the_usual_file_mode(fabricated):
    import os
    import stat

    out, _, _ = fabricated
    umask = os.umask(0o022)
    try:
        path = write_summary_csv(out)
    finally:
        os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    assert not [p for p in out.iterdir() if p.name.startswith(".summary")]  # no temporary file left


def test_stacked_tables_hold_every_column_once_grouped_by_scenario(fabricated):
    from testbed.report import STACKED_PARTS, TABLE_HEADERS, TEXT_COLUMNS, stacked_groups, table_cells

    out, _, _ = fabricated
    cells = table_cells(group_stats(summary_rows(load_runs(out))))
    columns = [h for _, headers in STACKED_PARTS for h in headers]
    assert sorted(columns) == sorted(TABLE_HEADERS[TEXT_COLUMNS:])
    for _, headers in STACKED_PARTS:
        groups = stacked_groups(cells, headers)
        assert [g[0] for g in groups] == ["ring"]
        assert groups[0][1] == [[row[1], *(row[TABLE_HEADERS.index(h)] for h in headers)] for row in cells]


def test_markdown_table_escapes_a_pipe_in_a_name(tmp_path):
    rows = summary_rows([_metrics("a|b", 0, "paper", sep=30.0)])
    table = markdown_table(group_stats(rows))
    assert "| a\\|b | paper | 1 | 0/1 |" in table
