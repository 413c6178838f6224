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
from pathlib import Path
from typing import List, Optional

import typer

from testbed.cli.common import EXIT_INTERNAL, EXIT_LOS, EXIT_OK, app, console, err_console, guarded, load_with_seed
from testbed.errors import InputError


def _int_flag(text: Optional[str], key: str, minimum: int) -> Optional[int]:
    if text is None:
        return None
    try:
        value = int(str(text).strip())
    except ValueError:
        raise InputError(f"expected an integer >= {minimum}, got {text!r}", key=key) from None
    if value < minimum:
        raise InputError(f"expected an integer >= {minimum}, got {value}", key=key)
    return value


def _float_flag(text: Optional[str], key: str) -> Optional[float]:
    if text is None:
        return None
    try:
        value = float(str(text).strip())
    except ValueError:
        raise InputError(f"expected a number of seconds > 0, got {text!r}", key=key) from None
    if not value > 0 or value == float("inf"):
        raise InputError(f"expected a number of seconds > 0, got {text!r}", key=key)
    return value


def _print_table(console, table) -> None:
    """Print the table; to a file or a pipe at 160 columns (rich would assume 80 and squeeze it)."""
    if console.is_terminal:
        console.print(table)
    else:
        from rich.console import Console

        Console(file=console.file, width=160, color_system=None).print(table)


def default_jobs() -> int:
    """The CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)



@app.command()
def batch(scenarios: List[str] = typer.Argument(..., help="Scenario files or library names."),
          seeds: str = typer.Option("0:10", "--seeds", help="A:B runs seeds A..B-1; one integer N runs seed N."),
          jobs: Optional[str] = typer.Option(None, "--jobs",
                                             help="Parallel runs (local processes or local Ray CPUs); "
                                                  "default: the CPUs available."),
          out: Path = typer.Option(Path("batch"), "--out", help="Batch folder DIR (DIR/runs, DIR/summary.csv)."),
          backend: str = typer.Option("local", "--backend",
                                      help="local (processes) or ray; inline runs in this process "
                                           "(debugging, no timeout)."),
          address: Optional[str] = typer.Option(None, "--address",
                                                help="Ray cluster address (e.g. ray://head:10001 or auto)."),
          resolver: Optional[List[str]] = typer.Option(None, "--resolver",
                                                       help="paper, fcfs or none; repeat for several "
                                                            "(default: paper)."),
          no_rrd: bool = typer.Option(False, "--no-rrd", help="Do not write Rerun recordings."),
          timeout: Optional[str] = typer.Option(None, "--timeout",
                                                help="Per-run wall-clock limit (s); a run past it is failed."),
          particles: Optional[str] = typer.Option(None, "--particles", help="Particles per UAV."),
          retry_failed: bool = typer.Option(False, "--retry-failed",
                                            help="Also rerun runs whose JSON records a failure.")) -> None:
    """Many runs: scenarios x seeds x resolvers; resumable; DIR/summary.csv and a table."""
    from testbed.batch import BACKENDS, parse_seeds, plan_batch, run_batch
    from testbed.report import group_stats, load_runs, rich_table, summary_rows

    def body() -> int:
        seed_list = parse_seeds(seeds)
        n_jobs = _int_flag(jobs, "--jobs", 1) or default_jobs()
        n_particles = _int_flag(particles, "--particles", 1)
        timeout_s = _float_flag(timeout, "--timeout")
        if backend not in BACKENDS:
            raise InputError(f"expected local or ray, got {backend!r}", key="--backend")
        if address is not None and backend != "ray":
            raise InputError("--address needs --backend ray", key="--address")
        loaded = [load_with_seed(s, None)[0] for s in scenarios]
        specs = plan_batch(loaded, seed_list, resolver or [], out_dir=out, particles=n_particles,
                           rrd=not no_rrd)
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                                   TimeRemainingColumn)

        progress = Progress(TextColumn("batch"), BarColumn(), MofNCompleteColumn(), TextColumn("runs"),
                            TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn(),
                            TextColumn("{task.fields[last]}"), console=err_console,
                            disable=not err_console.is_terminal)
        task = progress.add_task("batch", total=None, last="")

        def on_start(plan) -> None:
            progress.update(task, total=len(plan.todo))
            err_console.print(f"{plan.describe()} ({backend}, {n_jobs} jobs) -> {out}", highlight=False)

        def on_result(spec, metrics, done: int, todo: int) -> None:
            line = f"{spec.stem}: {metrics['status']}"
            if metrics["status"] == "failed":
                line += f" ({metrics.get('error')})"
            progress.update(task, completed=done, last=line)
            if not err_console.is_terminal:
                err_console.print(f"[{done}/{todo}] {line}", highlight=False, soft_wrap=True)

        with progress:
            result = run_batch(specs, out_dir=out, backend=backend, jobs=n_jobs, timeout_s=timeout_s,
                               address=address, retry_failed=retry_failed, on_start=on_start,
                               on_result=on_result)
        rows = summary_rows(load_runs(out))
        _print_table(console, rich_table(group_stats(rows), title=f"batch {out}"))
        mine = {s.json_path for s in result.planned}
        batch_rows = [r for r in rows if r["file"] and Path(r["file"]) in mine]
        failed = [r for r in batch_rows if r["status"] == "failed"]
        console.print(f"ran {len(result.executed)}, skipped {len(result.skipped)} already done, "
                      f"failed {len(failed)}; summary: {out / 'summary.csv'}", highlight=False)
        for r in failed[:10]:
            err_console.print(f"[red]failed:[/red] {r['scenario']} seed {r['seed']} {r['resolver']}: "
                              f"{r['error']}", highlight=False, soft_wrap=True)
        if result.interrupted:
            err_console.print(f"interrupted: {len(result.executed)} runs finished and kept; "
                              "rerun the same command to resume", highlight=False)
            return 130
        if failed:
            return EXIT_INTERNAL
        return EXIT_LOS if any((r["los_events"] or 0) > 0 for r in batch_rows) else EXIT_OK

    guarded(body)

@app.command()
def report(out_dir: Path = typer.Argument(..., help="A batch folder (the --out of testbed batch).")) -> None:
    """Figures (PNG) and an index page (DIR/report/index.md) comparing the runs of a batch."""
    from testbed.report import group_stats, load_runs, rich_table, summary_rows, write_report

    def body() -> int:
        if not (out_dir / "runs").is_dir():
            raise InputError("not a batch folder (no runs/ inside)", file=str(out_dir))
        if not load_runs(out_dir):
            raise InputError("no run results in runs/", file=str(out_dir))
        index = write_report(out_dir)
        _print_table(console, rich_table(group_stats(summary_rows(load_runs(out_dir))), title=f"batch {out_dir}"))
        console.print(f"report: {index}", highlight=False)
        return EXIT_OK

    guarded(body)

