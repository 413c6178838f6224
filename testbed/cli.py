"""The `testbed` command line: argument parsing and printing only.

Exit codes: 0 success; 1 the run finished but separation was lost; 2 bad input; 3 an internal
failure (one line, no traceback unless --debug).
"""

from __future__ import annotations

import sys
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


def _guarded(fn: Callable[[], int]) -> None:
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


@app.command()
def check(scenarios: List[Path] = typer.Argument(..., help="Scenario files (or library names).")) -> None:
    """Validate scenario files: exit 0 when all are valid, 2 with one line per error."""
    from testbed.scenario import load_scenario

    def body() -> int:
        bad = 0
        for path in scenarios:
            try:
                sc = load_scenario(path)
            except InputError as exc:
                bad += 1
                err_console.print(f"[red]error:[/red] {exc}", highlight=False, soft_wrap=True)
                continue
            console.print(f"ok: {sc.source} ({sc.name}, {len(sc.uavs)} UAVs, {sc.duration_s:g} s)",
                          highlight=False)
        return EXIT_INPUT if bad else EXIT_OK

    _guarded(body)


def main() -> None:
    """Console-script entry point."""
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
