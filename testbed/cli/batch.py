"""The `testbed batch` and `testbed report` commands.

    testbed batch SCENARIO... [--seeds A:B] [--jobs N] [--out DIR] [--backend local|ray]
                  [--address ADDR] [--resolver NAME]... [--no-rrd] [--timeout S]
                  [--particles M] [--retry-failed]
    testbed report DIR

Exit codes of `batch`: 0 every run finished and none lost separation; 1 some run lost separation
(a finding); 2 bad input; 3 some run failed (raised, died or timed out; the others are kept);
130 interrupted (Ctrl-C; finished runs are kept, rerun the same command to resume).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, List, Optional

import typer

from testbed.cli.common import (EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_LOS, EXIT_OK, app, check_particles, console,
                                debug_option, debug_wanted, err_console, guarded, int_at_least, load_with_seed,
                                note, positive_seconds, print_error, say, writable_folder)
from testbed.cli.tables import print_stats
from testbed.errors import InputError

if TYPE_CHECKING:
    from testbed.batch.resume import ResumePlan

FAILED_LINES = 10
"""Failed runs listed after a batch (the rest are in summary.csv)."""

API_FLAGS = {"seeds": "--seeds", "resolvers": "--resolver", "particles": "--particles", "scenarios": "SCENARIO",
             "backend": "--backend", "jobs": "--jobs", "timeout_s": "--timeout", "address": "--address"}
"""The batch API's parameter names and the flags a user typed for them."""


def default_jobs() -> int:
    """The CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class BatchFlags:
    """The flags of `testbed batch`, checked (jobs resolved to a count)."""

    scenarios: list[str]
    seeds: str
    jobs: int
    out: Path
    backend: str
    address: Optional[str]
    resolvers: list[str]
    rrd: bool
    timeout_s: Optional[float]
    particles: Optional[int]
    retry_failed: bool


def _check_flags(flags: BatchFlags) -> None:
    from testbed.batch import BACKENDS

    if flags.backend not in BACKENDS:
        raise InputError(f"expected local or ray, got {flags.backend!r}", key="--backend")
    if flags.address is not None and flags.backend != "ray":
        raise InputError("--address needs --backend ray", key="--address")


def _plan(flags: BatchFlags) -> list:
    """The batch's run specs; every check of the input happens here, before any run or file."""
    from testbed.batch import parse_seeds, plan_batch

    try:
        seed_list = parse_seeds(flags.seeds)
        _check_flags(flags)
        loaded = [load_with_seed(s, None)[0] for s in flags.scenarios]
        for sc in loaded:
            check_particles(sc, flags.particles)
        specs = plan_batch(loaded, seed_list, flags.resolvers, out_dir=flags.out, particles=flags.particles,
                           rrd=flags.rrd)
    except InputError as exc:
        raise exc.renamed(API_FLAGS) from None
    writable_folder(flags.out)
    return specs


class BatchFeedback:
    """What a batch prints while it runs: one start line, a progress bar on a terminal, and one
    line per finished run when stderr is not a terminal (a log file)."""

    def __init__(self, flags: BatchFlags, planned: int):
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                                   TimeRemainingColumn)

        self.flags, self.planned = flags, planned
        self.progress = Progress(TextColumn("batch"), BarColumn(), MofNCompleteColumn(), TextColumn("runs"),
                                 TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn(),
                                 TextColumn("{task.fields[last]}", markup=False), console=err_console,
                                 disable=not err_console.is_terminal)
        self.task = self.progress.add_task("batch", total=None, last="")

    def on_start(self, plan: ResumePlan) -> None:
        """run_batch's on_start: what is to run and why, what is already done."""
        self.progress.update(self.task, total=len(plan.todo))
        note(f"{plan.describe()} ({self.flags.backend}, {self.flags.jobs} jobs) -> {self.flags.out}")

    def on_result(self, spec: Any, metrics: dict, done: int, todo: int) -> None:
        """run_batch's on_result: one run finished (done of todo)."""
        line = f"{spec.stem}: {metrics['status']}"
        if metrics["status"] == "failed":
            line += f" ({metrics.get('error')})"
        self.progress.update(self.task, completed=done, last=line)
        if not err_console.is_terminal:
            note(f"[{done}/{todo}] {line}")


def _conclude(flags: BatchFlags, result: Any) -> int:
    """Print the table and the totals of a finished (or interrupted) batch; its exit code."""
    from testbed.report import group_stats, load_runs, summary_rows

    rows = summary_rows(load_runs(flags.out))
    if not result.interrupted:  # the table's intervals load scipy.stats (seconds): not after a Ctrl-C
        print_stats(console, group_stats(rows), title=f"batch {flags.out}")
    mine = {s.json_path for s in result.planned}
    batch_rows = [r for r in rows if r["file"] and Path(r["file"]) in mine]
    failed = [r for r in batch_rows if r["status"] == "failed"]
    say(f"ran {len(result.executed)}, skipped {len(result.skipped)} already done, failed {len(failed)}; "
        f"summary: {flags.out / 'summary.csv'}")
    for r in failed[:FAILED_LINES]:
        print_error(f"{r['scenario']} seed {r['seed']} {r['resolver']}: {r['error']}", label="failed:")
    if result.interrupted:
        note(f"interrupted: {len(result.executed)} runs finished and kept; rerun the same command to resume")
        return EXIT_INTERRUPTED
    if failed:
        return EXIT_INTERNAL
    return EXIT_LOS if any((r["los_events"] or 0) > 0 for r in batch_rows) else EXIT_OK


def run_batch_command(flags: BatchFlags) -> int:
    """The body of `testbed batch`: plan, run with feedback, conclude."""
    from testbed.batch import run_batch

    specs = _plan(flags)
    feedback = BatchFeedback(flags, len(specs))
    with feedback.progress:
        result = run_batch(specs, out_dir=flags.out, backend=flags.backend, jobs=flags.jobs,
                           timeout_s=flags.timeout_s, address=flags.address, retry_failed=flags.retry_failed,
                           on_start=feedback.on_start, on_result=feedback.on_result)
    return _conclude(flags, result)


@app.command()
def batch(ctx: typer.Context,
          scenarios: List[str] = typer.Argument(..., help="Scenario files or library names."),
          seeds: str = typer.Option("0:10", "--seeds", help="A:B runs seeds A..B-1; one integer N runs seed N."),
          jobs: Optional[int] = typer.Option(None, "--jobs", parser=int_at_least(1), metavar="INTEGER",
                                             help="Parallel runs (local processes or local Ray CPUs), >= 1; "
                                                  "default: the CPUs available."),
          out: Path = typer.Option(Path("batch"), "--out", help="Batch folder DIR (DIR/runs, DIR/summary.csv)."),
          backend: str = typer.Option("local", "--backend",
                                      help="local (processes) or ray; inline runs in this process "
                                           "(debugging, no timeout)."),
          address: Optional[str] = typer.Option(None, "--address",
                                                help="Ray cluster address (e.g. ray://head:10001 or auto)."),
          resolver: Optional[List[str]] = typer.Option(None, "--resolver",
                                                       help="paper, draft, fcfs or none; repeat for several "
                                                            "(default: each scenario's own)."),
          no_rrd: bool = typer.Option(False, "--no-rrd", help="Do not write Rerun recordings."),
          timeout: Optional[float] = typer.Option(None, "--timeout", parser=positive_seconds, metavar="SECONDS",
                                                  help="Per-run wall-clock limit (s, > 0); a run past it is failed."),
          particles: Optional[int] = typer.Option(None, "--particles", parser=int_at_least(1), metavar="INTEGER",
                                                  help="Particles per UAV, an integer >= 1 (default: the "
                                                       "scenario's)."),
          retry_failed: bool = typer.Option(False, "--retry-failed",
                                            help="Also rerun runs whose JSON records a failure."),
          debug: bool = debug_option()) -> None:
    """Many runs: scenarios x seeds x resolvers; resumable; DIR/summary.csv and a table."""
    flags = BatchFlags(scenarios=list(scenarios), seeds=seeds, jobs=jobs or default_jobs(), out=out,
                       backend=backend, address=address, resolvers=list(resolver or []), rrd=not no_rrd,
                       timeout_s=timeout, particles=particles, retry_failed=retry_failed)
    guarded(lambda: run_batch_command(flags), debug_wanted(ctx, debug))


@app.command()
def report(ctx: typer.Context,
           out_dir: Path = typer.Argument(..., help="A batch folder (the --out of testbed batch)."),
           debug: bool = debug_option()) -> None:
    """Figures (PNG) and an index page (DIR/report/index.md) comparing the runs of a batch."""
    from testbed.report import group_stats, load_runs, summary_rows, write_report

    def body() -> int:
        if not (out_dir / "runs").is_dir():
            raise InputError("not a batch folder (no runs/ inside)", file=str(out_dir))
        runs = load_runs(out_dir)
        if not runs:
            raise InputError("no run results in runs/", file=str(out_dir))
        writable_folder(out_dir / "report", key="DIR")
        index = write_report(out_dir)
        print_stats(console, group_stats(summary_rows(load_runs(out_dir))), title=f"batch {out_dir}")
        say(f"report: {index}")
        return EXIT_OK

    guarded(body, debug_wanted(ctx, debug))
