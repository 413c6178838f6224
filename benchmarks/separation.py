"""Separation Monte-Carlo: does separation hold? P(LoS), infeasible periods, separation, delay.

    python benchmarks/separation.py [--seeds A:B] [--scenarios NAME ...] [--resolvers NAME ...]
        [--jobs N] [--out DIR] [--timeout S] [--quick] [--set TABLE.KEY=VALUE ...]

Every scenario is flown closed loop at its own particle count (`[predictor] particles`), once per
seed and resolver, through the batch machinery of `testbed batch` (testbed/batch: local worker
processes, one JSON per run in DIR/runs, resumable: a second call with the same DIR flies only
what is missing). "none" flies with avoidance off, as in `testbed batch`.

Defaults: seeds 0:100, the solvable scenarios (SOLVABLE) and head_on, every registered resolver
(testbed.config.ResolverName), 1 job. --quick: seeds 0:2 of paper_three_uav, crossing_two,
noncoop_intruder and overtake with paper and fcfs (16 runs, about 2-4 min on one core); an
explicit --seeds, --scenarios or --resolvers overrides the corresponding --quick choice.

--set TABLE.KEY=VALUE (repeatable) flies every scenario with that setting changed, as if written
in its file (testbed/scenario/overrides.py: `--set planner.margin_s=0.5`, `--set
planner.improve=false`; the files are not touched); such a study's DIR defaults to
runs/separation/<code digest>-set-<digest of the settings>, apart from the scenarios' own runs.

DIR defaults to runs/separation/<code digest>: the batch's resume compares a run's scenario,
seed, resolver, particles and testbed version, not the code, so results are kept apart per
content of testbed/ and aircraft/ (CODE_DIGEST_DIRS); with an explicit --out after a code change,
delete the folder first.

Figures per (scenario, resolver), over the finished runs (a failed run, which flew only part of
its scenario, is counted apart and left out of every figure):

- p_los: runs with a loss of separation (`los_events` > 0) / finished runs, with its 95 % Wilson
  score interval (`wilson_interval`);
- infeasible_period_frac: planning periods answered "infeasible" / planning periods answered,
  pooled over the runs (sum of `infeasible_periods` over sum of `planner.calls`; the loop calls
  the planner only in periods with a predicted collision, so periods without one are not
  answers); None when the planner was never called ("none"); best_effort_periods: how many of
  the infeasible periods flew a plan found on narrower spreads (docs/planner.md "Best effort");
- infeasible_runs: runs whose status is "infeasible" (an imminent collision left unresolved);
- min_sep_min_m / min_sep_median_m: minimum and median over runs of each run's minimum pair
  separation (m, true 3-D distance);
- mean_delay_s: mean over runs of each run's mean arrival delay (arrival against the nominal
  plan: `uavs[].delay_s` = arrival_s - nominal_arrival_s, over the UAVs that arrived; s,
  negative when early).

The shared figures (P(LoS), separations, delay) are those of `testbed report`
(testbed/report/summary.py `flatten` and `group_stats`); the interval is computed here.

"Solvable" is the list SOLVABLE below (the encounters issue 12 requires `paper` to solve:
speed alone can separate them; each scenario file says why); the scenario files carry no such
field. The last line is one JSON object with `plos_max_solvable` (the largest P(LoS) of `paper`
over the solvable scenarios flown), `infeasible_period_frac_max` (the largest
infeasible_period_frac of `paper` over the same), the scenario of each, and the figures per
scenario and resolver (`groups`).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Iterable, Sequence

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

SOLVABLE = ("paper_three_uav", "crossing_two", "noncoop_intruder", "ring_4", "ring_8", "overtake", "lanes_8")
"""Library scenarios speed alone can separate (issue 12's list, plus lanes_8 whose file shows a
solution); head_on (unsolvable by geometry) and ring_16 (solvable only with perfect knowledge,
see its file) are not among them."""
DEFAULT_EXTRA = ("head_on",)
QUICK_SEEDS = "0:2"
QUICK_SCENARIOS = ("paper_three_uav", "crossing_two", "noncoop_intruder", "overtake")
QUICK_RESOLVERS = ("paper", "fcfs")
CODE_DIGEST_DIRS = ("testbed", "aircraft")
"""The folders whose content names the default output folder (see the module docstring)."""
RESOLVER_RANK = {"paper": 0, "draft": 1, "fcfs": 2, "none": 3}


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n, two-sided at `confidence`.

    (p + z^2/2n -/+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n), p = k/n, z the standard normal
    quantile at 1 - (1 - confidence)/2 (1.96 at 95 %).

    Returns:
        (low, high) in [0, 1]; exactly 0 at k = 0 and exactly 1 at k = n; (nan, nan) when n = 0.

    Raises:
        ValueError: k outside [0, n], or confidence outside (0, 1).
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"expected 0 < confidence < 1, got {confidence}")
    if n <= 0:
        return math.nan, math.nan
    if not 0 <= k <= n:
        raise ValueError(f"expected 0 <= k <= n, got k={k}, n={n}")
    from scipy.stats import norm

    z = float(norm.ppf(1.0 - (1.0 - confidence) / 2.0))
    p = k / n
    centre = p + z * z / (2 * n)
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n))
    scale = 1.0 + z * z / n
    low = 0.0 if k == 0 else max(0.0, (centre - half) / scale)
    high = 1.0 if k == n else min(1.0, (centre + half) / scale)
    return low, high


def _periods(runs: Iterable[dict[str, Any]]) -> tuple[int, int, int]:
    """(planning periods answered "infeasible", planning periods answered, infeasible periods
    that flew a best-effort plan) summed over runs."""
    infeasible = calls = best = 0
    for m in runs:
        calls += int((m.get("planner") or {}).get("calls") or 0)
        infeasible += int(m.get("infeasible_periods") or 0)
        best += int(m.get("best_effort_periods") or 0)
    return infeasible, calls, best


def aggregate(runs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The figures (module docstring) per (scenario, resolver) of run metrics dicts.

    Args:
        runs: metrics dicts as a run writes them (docs/interfaces.md, "Run metrics").

    Returns:
        One dict per (scenario, resolver), sorted by scenario then resolver (paper, fcfs, none,
        others by name), with keys scenario, resolver, runs, finished, failed, los_runs, p_los,
        p_los_low, p_los_high, infeasible_periods, planner_periods, infeasible_period_frac, best_effort_periods,
        infeasible_runs, min_sep_min_m, min_sep_median_m, mean_delay_s (None without data).
    """
    from testbed.report.summary import group_stats, summary_rows

    by_group: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for m in runs:
        by_group.setdefault((str(m["scenario"]), str(m["resolver"])), []).append(m)
    out = []
    for g in group_stats(summary_rows(runs)):
        finished = [m for m in by_group[(g["scenario"], g["resolver"])] if m.get("status") != "failed"]
        low, high = wilson_interval(g["los_runs"], g["finished"])
        infeasible, calls, best = _periods(finished)
        out.append({
            "scenario": g["scenario"], "resolver": g["resolver"], "runs": g["runs"], "finished": g["finished"],
            "failed": g["failed"], "los_runs": g["los_runs"], "p_los": g["p_los"],
            "p_los_low": None if math.isnan(low) else low, "p_los_high": None if math.isnan(high) else high,
            "infeasible_periods": infeasible, "planner_periods": calls,
            "infeasible_period_frac": infeasible / calls if calls else None, "best_effort_periods": best,
            "infeasible_runs": g["infeasible"], "min_sep_min_m": g["min_sep_min_m"],
            "min_sep_median_m": g["min_sep_median_m"], "mean_delay_s": g["mean_delay_s"],
        })
    return out


def _largest(groups: Sequence[dict[str, Any]], key: str, solvable: Sequence[str]) -> tuple[float | None, str | None]:
    """The largest `key` of `paper` over the solvable scenarios, and its scenario (None, None
    when no such group has a value)."""
    cands = [(g[key], g["scenario"]) for g in groups
             if g["resolver"] == "paper" and g["scenario"] in solvable and g[key] is not None]
    if not cands:
        return None, None
    value, name = max(cands)
    return value, name


def headline(groups: Sequence[dict[str, Any]], solvable: Sequence[str] = SOLVABLE) -> dict[str, Any]:
    """The summary of the last line: plos_max_solvable, infeasible_period_frac_max (each with
    its scenario), the solvable scenarios among those flown, and the groups by scenario and
    resolver ({scenario: {resolver: figures}})."""
    plos, plos_at = _largest(groups, "p_los", solvable)
    frac, frac_at = _largest(groups, "infeasible_period_frac", solvable)
    by_scenario: dict[str, dict[str, Any]] = {}
    for g in groups:
        by_scenario.setdefault(g["scenario"], {})[g["resolver"]] = {
            k: _rounded(v) for k, v in g.items() if k not in ("scenario", "resolver")}
    flown = sorted({g["scenario"] for g in groups})
    return {
        "plos_max_solvable": plos, "plos_max_solvable_scenario": plos_at,
        "infeasible_period_frac_max": _rounded(frac), "infeasible_period_frac_max_scenario": frac_at,
        "solvable": [s for s in flown if s in solvable], "solvable_from": "benchmarks/separation.py SOLVABLE",
        "groups": by_scenario,
    }


def _rounded(x: Any) -> Any:
    return round(x, 4) if isinstance(x, float) else x


def _fmt(x: float | None, spec: str = ".1f") -> str:
    return "-" if x is None else format(x, spec)


def table(groups: Sequence[dict[str, Any]]) -> str:
    """A Markdown table of the figures, one row per (scenario, resolver)."""
    lines = ["| scenario | resolver | runs | LoS | P(LoS) [95% CI] | infeasible periods | infeas runs "
             "| sep min | sep med | delay s | failed |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for g in groups:
        plos = "-" if g["p_los"] is None else (
            f"{g['p_los']:.2f} [{g['p_los_low']:.2f},{g['p_los_high']:.2f}]")
        frac = "-" if g["infeasible_period_frac"] is None else (
            f"{g['infeasible_period_frac']:.2f} ({g['infeasible_periods']}/{g['planner_periods']}, "
            f"{g['best_effort_periods']} best effort)")
        lines.append(f"| {g['scenario']} | {g['resolver']} | {g['runs']} | {g['los_runs']}/{g['finished']} | {plos} "
                     f"| {frac} | {g['infeasible_runs']} | {_fmt(g['min_sep_min_m'])} "
                     f"| {_fmt(g['min_sep_median_m'])} | {_fmt(g['mean_delay_s'])} | {g['failed']} |")
    return "\n".join(lines)


def code_digest(root: Path) -> str:
    """SHA-256 (first 12 hex digits) of the files under CODE_DIGEST_DIRS of `root` (their paths
    and bytes; caches left out)."""
    h = hashlib.sha256()
    for d in CODE_DIGEST_DIRS:
        for p in sorted((root / d).rglob("*")):
            if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc":
                h.update(str(p.relative_to(root)).encode())
                h.update(p.read_bytes())
    return h.hexdigest()[:12]


def overrides_suffix(overrides: Sequence[str]) -> str:
    """The default folder's suffix: empty without overrides, else "-set-" and 8 hex digits of
    their SHA-256 (in order: a later --set of the same key wins, so the order is part of the study)."""
    if not overrides:
        return ""
    return "-set-" + hashlib.sha256("\n".join(overrides).encode()).hexdigest()[:8]


class Progress:
    """One line per finished run on stderr: count, run, status, closest pair distance, elapsed
    and remaining wall time (from the mean so far)."""

    def __init__(self) -> None:
        self.t0 = time.perf_counter()

    def on_start(self, plan: Any) -> None:
        self.t0 = time.perf_counter()
        print(plan.describe(), file=sys.stderr, flush=True)

    def on_result(self, spec: Any, metrics: dict, done: int, todo: int) -> None:
        elapsed = time.perf_counter() - self.t0
        left = elapsed / done * (todo - done)
        sep = metrics.get("min_separation_m")
        sep_text = "-" if sep is None else f"{sep:.1f} m"
        print(f"[{done}/{todo}] {spec.stem}: {metrics['status']}, min sep {sep_text}, "
              f"{metrics.get('wall_time_s') or 0.0:.1f} s; elapsed {elapsed / 60:.1f} min, "
              f"about {left / 60:.1f} min left", file=sys.stderr, flush=True)


def _options(argv: Sequence[str] | None) -> argparse.Namespace:
    from testbed.batch import RESOLVERS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default=None, help="A:B, seeds A..B-1 (default 0:100; --quick 0:2)")
    ap.add_argument("--scenarios", nargs="+", default=None, help="library names or files "
                    "(default: SOLVABLE and head_on)")
    ap.add_argument("--resolvers", nargs="+", default=None, help=f"default: all of {', '.join(RESOLVERS)}")
    ap.add_argument("--jobs", type=int, default=1, help="local worker processes")
    ap.add_argument("--out", type=Path, default=None, help="batch folder (default runs/separation/<code digest>)")
    ap.add_argument("--timeout", type=float, default=1800.0, help="per-run wall-time limit, s (failed past it)")
    ap.add_argument("--quick", action="store_true", help="a few minutes: " + ", ".join(QUICK_SCENARIOS)
                    + f", seeds {QUICK_SEEDS}, {' and '.join(QUICK_RESOLVERS)}")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="TABLE.KEY=VALUE",
                    help="fly every scenario with this setting changed (repeatable), e.g. planner.margin_s=0.5")
    args = ap.parse_args(argv)
    if args.seeds is None:
        args.seeds = QUICK_SEEDS if args.quick else "0:100"
    if args.scenarios is None:
        args.scenarios = list(QUICK_SCENARIOS if args.quick else SOLVABLE + DEFAULT_EXTRA)
    if args.resolvers is None:
        args.resolvers = list(QUICK_RESOLVERS if args.quick else RESOLVERS)
    if args.out is None:
        args.out = Path("runs") / "separation" / (code_digest(Path(__file__).resolve().parents[1])
                                                  + overrides_suffix(args.overrides))
    return args


def _collect(specs: Sequence[Any]) -> tuple[list[dict[str, Any]], int]:
    """The metrics of the planned runs that have a complete result file, and how many have none."""
    from testbed.batch import read_result

    runs, missing = [], 0
    for spec in specs:
        data, _ = read_result(spec.json_path)
        if data is None:
            missing += 1
        else:
            runs.append(data)
    return runs, missing


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print the table and the JSON line. Exit 0; 2 on bad input (one line);
    130 when interrupted (the figures of what finished are printed all the same)."""
    from testbed.batch import parse_seeds, plan_batch, run_batch
    from testbed.scenario import load_scenario

    from testbed.errors import InputError

    args = _options(argv)
    try:
        seeds = parse_seeds(args.seeds)
        scenarios = [load_scenario(s, overrides=args.overrides) for s in args.scenarios]
        specs = plan_batch(scenarios, seeds, args.resolvers, out_dir=args.out, rrd=False)
        if args.jobs < 1:
            raise InputError(f"expected at least one job, got {args.jobs}", key="--jobs")
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    progress = Progress()
    t0 = time.perf_counter()
    result = run_batch(specs, out_dir=args.out, backend="local", jobs=args.jobs, timeout_s=args.timeout,
                       on_start=progress.on_start, on_result=progress.on_result)
    runs, missing = _collect(specs)
    groups = aggregate(runs)
    print(table(groups))
    print(json.dumps({
        **headline(groups), "seeds": [seeds[0], seeds[-1] + 1], "resolvers": list(args.resolvers),
        "scenarios": [sc.name for sc in scenarios], "particles": {sc.name: sc.predictor.particles for sc in scenarios},
        "set": list(args.overrides),
        "runs": len(specs), "flown_now": len(result.executed), "kept": len(result.skipped), "missing": missing,
        "interrupted": result.interrupted, "out": str(args.out), "jobs": args.jobs,
        "wall_s": round(time.perf_counter() - t0, 1), "loadavg_1min": round(os.getloadavg()[0], 2),
    }))
    return 130 if result.interrupted else 0


if __name__ == "__main__":
    raise SystemExit(main())
