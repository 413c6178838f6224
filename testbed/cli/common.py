"""What every `testbed` command shares: the Typer app, the consoles, the exit codes, error mapping.

Exit codes: 0 success; 1 the run finished but separation was lost; 2 bad input; 3 an internal
failure (one line, no traceback unless --debug).
"""

from __future__ import annotations

import traceback
from pathlib import Path
from typing import Callable, List, Optional

import typer
from rich.console import Console

from testbed.errors import InputError
from testbed.resources import DEFAULT_SCENARIO

EXIT_OK, EXIT_LOS, EXIT_INPUT, EXIT_INTERNAL = 0, 1, 2, 3

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="UAV velocity-planning testbed: fly scenarios, predict, detect, plan, record.")
console = Console()
err_console = Console(stderr=True)
_state = {"debug": False}


@app.callback()
def _main(debug: bool = typer.Option(False, "--debug", help="Show tracebacks of internal failures.")) -> None:
    _state["debug"] = debug


def guarded(fn: Callable[[], int]) -> None:
    """Run a command body, mapping errors to the documented exit codes."""
    try:
        code = fn()
    except InputError as exc:
        err_console.print(f"[red]error:[/red] {exc}", highlight=False, soft_wrap=True)
        raise typer.Exit(EXIT_INPUT) from None
    except KeyboardInterrupt:
        err_console.print("interrupted")
        raise typer.Exit(130) from None
    except typer.Exit:
        raise
    except Exception as exc:  # an internal failure: one line unless --debug
        if _state["debug"]:
            traceback.print_exc()
        err_console.print(f"[red]internal failure:[/red] {type(exc).__name__}: {exc}", highlight=False,
                          soft_wrap=True)
        raise typer.Exit(EXIT_INTERNAL) from None
    raise typer.Exit(code)


def load_with_seed(scenario: str, seed: Optional[int]):
    from testbed.scenario import load_scenario

    sc = load_scenario(scenario)
    if seed is not None and seed < 0:
        raise InputError(f"expected a seed >= 0, got {seed}", key="--seed")
    return sc, (sc.seed if seed is None else seed)


def progress_bar(label: str, total_s: float):
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    progress = Progress(TextColumn(label), BarColumn(), TextColumn("{task.completed:.0f}/{task.total:.0f} s"),
                        TimeRemainingColumn(), console=err_console, transient=True,
                        disable=not err_console.is_terminal)
    task = progress.add_task(label, total=total_s)
    return progress, (lambda t: progress.update(task, completed=t))


def print_summary(metrics: dict) -> None:
    from rich.table import Table

    table = Table(title=f"{metrics['scenario']} seed {metrics['seed']} ({metrics['status']})")
    for col in ("pair", "min separation (m)", "at (s)"):
        table.add_column(col)
    for p in metrics["pairs"]:
        table.add_row(f"{p['a']}-{p['b']}", "-" if p["min_separation_m"] is None else f"{p['min_separation_m']:.1f}",
                      "-" if p["at_s"] is None else f"{p['at_s']:.1f}")
    console.print(table)
    arrivals = ", ".join(f"{u['id']} {u['arrival_s']:.1f} s" if u["arrival_s"] is not None else f"{u['id']} not arrived"
                         for u in metrics["uavs"])
    console.print(f"arrivals: {arrivals}", highlight=False)
    console.print(f"threshold {metrics['minimum_separation_m']:g} m, min separation "
                  f"{metrics['min_separation_m']} m, losses of separation: {metrics['los_events']}; "
                  f"simulated {metrics['sim_time_s']:g} s in {metrics['wall_time_s']:.1f} s", highlight=False)
    if metrics.get("rrd"):
        console.print(f"recording: {metrics['rrd']}  (testbed show {metrics['rrd']})", highlight=False)
