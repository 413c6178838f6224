"""Resume: which runs of a batch are already done, which to run again and why; the summary.

A run is done when DIR/runs/<stem>.json is a complete metrics record (every key of
interfaces.md, a known status) whose "settings" equal the settings the batch would fly it with
(`RunSpec.settings`: scenario content hash, seed, resolver, particles, recording on/off, testbed
version). Otherwise it runs (again), for one of the reasons of `REASONS`. A recorded failure is
done too, unless the batch retries failed runs.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Sequence

from testbed.batch.execute import failed_metrics
from testbed.batch.spec import RunSpec
from testbed.run.results import metrics_problem

Reason = Literal["new", "settings changed", "unreadable", "failed earlier"]
REASONS: tuple[Reason, ...] = ("new", "settings changed", "unreadable", "failed earlier")
"""Why a run is to run: no result file; its recorded settings differ from the batch's (or it
records none: an older testbed's file); its file does not parse or lacks keys; it records a
failure and failed runs are retried."""


@dataclass(frozen=True)
class ResumePlan:
    """The runs of a batch split into those to run (with the reason of each) and those done.

    Attributes:
        todo: (run, reason) in batch order.
        done: runs whose result file is kept.
    """

    todo: tuple[tuple[RunSpec, Reason], ...]
    done: tuple[RunSpec, ...]

    def count(self, reason: Reason) -> int:
        """How many runs are to run for `reason`."""
        return sum(1 for _, r in self.todo if r == reason)

    def describe(self) -> str:
        """One line, e.g. "12 runs: 3 to run (2 settings changed, 1 unreadable), 9 already done"."""
        n = len(self.todo) + len(self.done)
        why = ""
        if any(r != "new" for _, r in self.todo):
            why = " (" + ", ".join(f"{self.count(r)} {r}" for r in REASONS if self.count(r)) + ")"
        return f"{n} run{'' if n == 1 else 's'}: {len(self.todo)} to run{why}, {len(self.done)} already done"


def read_result(path: Path) -> tuple[dict[str, Any] | None, str | None]:
    """A run's result file: (its metrics, None), or (None, what is wrong with it)."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None, "missing"
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        return None, f"{type(exc).__name__}: {exc}"
    problem = metrics_problem(data)
    return (None, problem) if problem is not None else (data, None)


def reason_to_run(spec: RunSpec, *, retry_failed: bool = False) -> Reason | None:
    """Why `spec` is to run, or None when its result file is kept (see the module docstring)."""
    if not spec.json_path.is_file():
        return "new"
    data, _ = read_result(spec.json_path)
    if data is None:
        return "unreadable"
    if data.get("settings") != spec.settings.to_dict():
        return "settings changed"
    if retry_failed and data["status"] == "failed":
        return "failed earlier"
    return None


def plan_resume(specs: Sequence[RunSpec], *, retry_failed: bool = False) -> ResumePlan:
    """Split the runs of a batch into those to run (and why) and those already done."""
    todo, done = [], []
    for spec in specs:
        reason = reason_to_run(spec, retry_failed=retry_failed)
        if reason is None:
            done.append(spec)
        else:
            todo.append((spec, reason))
    return ResumePlan(tuple(todo), tuple(done))


def pending(specs: Sequence[RunSpec], *, retry_failed: bool = False) -> tuple[list[RunSpec], list[RunSpec]]:
    """(runs to run, runs already done): `plan_resume` without the reasons."""
    plan = plan_resume(specs, retry_failed=retry_failed)
    return [s for s, _ in plan.todo], list(plan.done)


def summary_runs(out_dir: Path, specs: Sequence[RunSpec]) -> list[dict[str, Any]]:
    """The metrics behind DIR/summary.csv: every run of DIR/runs, and for each of `specs` whose
    result file exists but is unreadable or incomplete, a failed record saying so."""
    from testbed.report import load_runs

    runs = {Path(m["_file"]): m for m in load_runs(out_dir)}
    for spec in specs:
        path = spec.json_path
        if not path.is_file():
            continue
        data, problem = read_result(path)
        if data is None:
            runs[path] = {**failed_metrics(spec, f"unreadable result file: {problem}"), "_file": str(path)}
    return sorted(runs.values(), key=lambda m: (str(m["scenario"]), str(m.get("resolver")), int(m["seed"])))


def write_summary(out_dir: Path, specs: Sequence[RunSpec]) -> Path:
    """Write DIR/summary.csv from `summary_runs`: one row per planned run that has a result."""
    from testbed.report import write_summary_csv

    return write_summary_csv(out_dir, summary_runs(out_dir, specs))
