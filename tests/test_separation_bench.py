"""benchmarks/separation.py: its Wilson interval, its aggregation of run metrics, one short run."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import pytest

from testbed.report import wilson_interval as scipy_wilson

_SPEC = importlib.util.spec_from_file_location(
    "separation_bench", Path(__file__).resolve().parents[1] / "benchmarks" / "separation.py")
bench = importlib.util.module_from_spec(_SPEC)
sys.modules[_SPEC.name] = bench
_SPEC.loader.exec_module(bench)

# Newcombe, "Two-sided confidence intervals for the single proportion: comparison of seven
# methods", Statistics in Medicine 17 (1998), Table I, method 3 (Wilson score, 95 %); and 5/10.
NEWCOMBE = {(81, 263): (0.2553, 0.3662), (15, 148): (0.0624, 0.1605), (0, 20): (0.0, 0.1611),
            (1, 29): (0.0061, 0.1718), (5, 10): (0.2366, 0.7634)}


@pytest.mark.parametrize("k, n", sorted(NEWCOMBE))
def test_wilson_interval_matches_published_values(k, n):
    low, high = bench.wilson_interval(k, n)
    assert (round(low, 4), round(high, 4)) == NEWCOMBE[(k, n)]


def test_wilson_interval_closed_forms_and_edges():
    z2 = 1.959963984540054 ** 2
    for n in (1, 10, 100):  # k = 0: (0, z^2 / (n + z^2)); k = n: its mirror
        assert bench.wilson_interval(0, n) == (0.0, pytest.approx(z2 / (n + z2), rel=1e-12))
        assert bench.wilson_interval(n, n) == (pytest.approx(n / (n + z2), rel=1e-12), 1.0)
    assert all(math.isnan(x) for x in bench.wilson_interval(0, 0))
    for bad in ((-1, 5), (6, 5)):
        with pytest.raises(ValueError):
            bench.wilson_interval(*bad)
    with pytest.raises(ValueError):
        bench.wilson_interval(1, 5, confidence=1.0)


@pytest.mark.parametrize("confidence", (0.8, 0.95, 0.99))
def test_wilson_interval_agrees_with_scipy_and_is_symmetric(confidence):
    for n in (1, 2, 7, 30, 100):
        for k in range(n + 1):
            low, high = bench.wilson_interval(k, n, confidence)
            assert (low, high) == pytest.approx(scipy_wilson(k, n, confidence), abs=1e-12)
            mlow, mhigh = bench.wilson_interval(n - k, n, confidence)
            assert (low, high) == pytest.approx((1.0 - mhigh, 1.0 - mlow), abs=1e-12)
            assert 0.0 <= low <= k / n <= high <= 1.0


def metrics(scenario, resolver, seed, status, sep, los=0, calls=0, infeasible=0, delays=(), best=0):
    """A run's metrics dict with the keys the aggregation reads (docs/interfaces.md)."""
    return {"scenario": scenario, "seed": seed, "resolver": resolver, "status": status, "los_events": los,
            "min_separation_m": sep, "minimum_separation_m": 20.0, "infeasible_periods": infeasible,
            "best_effort_periods": best,
            "planner": {"calls": calls}, "pairs": [], "uavs": [{"id": f"U{i}", "delay_s": d} for i, d in
                                                              enumerate(delays)]}


RUNS = [
    metrics("A", "paper", 0, "ok", 50.0, calls=10, infeasible=0, delays=(1.0, 3.0)),
    metrics("A", "paper", 1, "infeasible", 10.0, los=2, calls=20, infeasible=5, delays=(2.0, None), best=3),
    metrics("A", "paper", 2, "failed", None, calls=7, infeasible=7, best=7),  # left out of every figure
    metrics("A", "fcfs", 0, "ok", 30.0, calls=4, infeasible=4, delays=(-1.0,)),
    metrics("A", "none", 0, "los", 5.0, los=1, delays=(0.0,)),
    metrics("B", "paper", 0, "los", 12.0, los=1, calls=8, infeasible=2, delays=(4.0,)),
]


def test_aggregate_hand_made_runs():
    groups = {(g["scenario"], g["resolver"]): g for g in bench.aggregate(RUNS)}
    assert list(groups) == [("A", "paper"), ("A", "fcfs"), ("A", "none"), ("B", "paper")]
    a = groups[("A", "paper")]
    assert (a["runs"], a["finished"], a["failed"], a["los_runs"]) == (3, 2, 1, 1)
    assert a["p_los"] == 0.5
    assert (a["p_los_low"], a["p_los_high"]) == bench.wilson_interval(1, 2)
    assert (a["infeasible_periods"], a["planner_periods"], a["best_effort_periods"]) == (5, 30, 3)
    assert a["infeasible_period_frac"] == pytest.approx(5 / 30)
    assert a["infeasible_runs"] == 1
    assert (a["min_sep_min_m"], a["min_sep_median_m"]) == (10.0, 30.0)
    assert a["mean_delay_s"] == pytest.approx(2.0)  # run means 2.0 and 2.0 (the unarrived UAV left out)
    assert groups[("A", "fcfs")]["infeasible_period_frac"] == 1.0
    none = groups[("A", "none")]
    assert none["infeasible_period_frac"] is None and none["p_los"] == 1.0


def test_headline_takes_paper_over_the_solvable_scenarios_only():
    h = bench.headline(bench.aggregate(RUNS), solvable=("A",))
    assert (h["plos_max_solvable"], h["plos_max_solvable_scenario"]) == (0.5, "A")  # B's 1.0 is not solvable
    assert h["infeasible_period_frac_max"] == round(5 / 30, 4)  # fcfs's 1.0 is not paper's
    assert h["solvable"] == ["A"]
    assert h["groups"]["B"]["paper"]["p_los"] == 1.0
    both = bench.headline(bench.aggregate(RUNS), solvable=("A", "B"))
    assert (both["plos_max_solvable"], both["plos_max_solvable_scenario"]) == (1.0, "B")
    assert both["infeasible_period_frac_max_scenario"] == "B"  # 2/8 > 5/30
    none = bench.headline(bench.aggregate(RUNS), solvable=())
    assert none["plos_max_solvable"] is None and none["infeasible_period_frac_max"] is None


def test_the_solvable_list_names_library_scenarios():
    from testbed.scenario import load_scenario

    for name in bench.SOLVABLE + bench.DEFAULT_EXTRA + bench.QUICK_SCENARIOS:
        assert load_scenario(name).name == name


def test_two_seeds_end_to_end_and_resumed(tmp_path, capsys):
    argv = ["--seeds", "0:2", "--scenarios", "crossing_two", "--resolvers", "paper", "--out", str(tmp_path)]
    assert bench.main(argv) == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (last["runs"], last["flown_now"], last["missing"]) == (2, 2, 0)
    g = last["groups"]["crossing_two"]["paper"]
    assert (g["runs"], g["finished"], g["failed"]) == (2, 2, 0)
    assert last["plos_max_solvable"] == g["p_los"] and last["plos_max_solvable_scenario"] == "crossing_two"
    assert g["planner_periods"] >= 1 and g["min_sep_min_m"] <= g["min_sep_median_m"]
    assert sorted(p.name for p in (tmp_path / "runs").glob("*.json")) == [
        "crossing_two-s0-paper.json", "crossing_two-s1-paper.json"]
    assert bench.main(argv) == 0  # resumed: nothing to fly, the same figures
    again = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (again["flown_now"], again["kept"]) == (0, 2)
    assert again["groups"] == last["groups"]


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    assert bench.main(["--seeds", "3:1", "--scenarios", "crossing_two", "--out", str(tmp_path)]) == 2
    assert bench.main(["--jobs", "0", "--scenarios", "crossing_two", "--out", str(tmp_path)]) == 2
    assert bench.main(["--set", "planner.margin_s=-1", "--scenarios", "crossing_two", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("error: ") for line in err)
    assert "planner.margin_s" in err[2] and "crossing_two.toml" in err[2]


def test_a_study_with_a_setting_changed_is_flown_and_kept_apart(tmp_path, capsys):
    """--set flies the scenario with the setting changed: in the same folder the scenario's own
    run is flown again, not taken for the study's (their recorded scenarios differ), and the
    default folder of a study is not the scenarios' own."""
    base = ["--seeds", "0:1", "--scenarios", "crossing_two", "--resolvers", "paper", "--out", str(tmp_path)]
    run_file = tmp_path / "runs" / "crossing_two-s0-paper.json"
    assert bench.main(base) == 0
    own = json.loads(run_file.read_text())
    assert bench.main(base + ["--set", "planner.margin_s=3"]) == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (last["flown_now"], last["kept"], last["set"]) == (1, 0, ["planner.margin_s=3"])
    study = json.loads(run_file.read_text())
    assert study["settings"]["scenario_sha256"] != own["settings"]["scenario_sha256"]
    plain, changed = bench._options([]).out, bench._options(["--set", "planner.margin_s=3"]).out
    assert changed.name.startswith(plain.name + "-set-") and changed != bench._options(["--set", "planner.margin_s=4"]).out
