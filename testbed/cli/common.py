"""What every `testbed` command shares: the Typer app, the consoles, the exit codes, error mapping,
the typed flag parsers and the printing helpers.

Exit codes: 0 success; 1 the run finished but separation was lost; 2 bad input (a scenario, a
flag, a path); 3 an internal failure (one line, no traceback unless --debug); 130 interrupted.

Everything printed goes through `say` / `note` / `print_error`: the text is escaped for rich
(so "[[uav]]" or "got [nan, 1]" survive), never highlighted, and never wrapped (a path the user
copies stays on one line). Errors of the command line itself (an unknown option, a bad value
for a typed flag) are one line too, `error: ...`, exit 2.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

import typer
from rich.console import Console
from rich.markup import escape
from typer.core import TyperGroup

from testbed.errors import InputError

EXIT_OK, EXIT_LOS, EXIT_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED = 0, 1, 2, 3, 130

console = Console(highlight=False)
err_console = Console(stderr=True, highlight=False)


def say(text: str) -> None:
    """One line (or several) of plain text on stdout: escaped, unwrapped."""
    console.print(escape(text), soft_wrap=True)


def note(text: str) -> None:
    """Plain text on stderr (progress and notices): escaped, unwrapped."""
    err_console.print(escape(text), soft_wrap=True)


def print_error(text: str, label: str = "error:") -> None:
    """`label text` on stderr, the label in red, the text escaped and unwrapped."""
    err_console.print(f"[red]{escape(label)}[/red] {escape(text)}", soft_wrap=True)


# ----------------------------------------------------------------------------------------------
# the application and its one-line usage errors

# Typer >= 0.29 vendors click; older ones use click itself. Both raise these from BadParameter.
_USAGE_ERROR = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "UsageError")
_CLICK_ERROR = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "ClickException")


class _Commands(TyperGroup):
    """The testbed group: a command-line error (unknown option, bad flag value) is one line."""

    def main(self, args: Any = None, prog_name: Optional[str] = None, complete_var: Optional[str] = None,
             standalone_mode: bool = True, **extra: Any) -> Any:
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            code = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except _CLICK_ERROR as exc:
            if type(exc).__name__ != "NoArgsIsHelpError":  # the help is already printed
                print_error(_one_line(exc))
            sys.exit(exc.exit_code)
        except typer.Abort:
            print_error("aborted")
            sys.exit(1)
        sys.exit(code if isinstance(code, int) else EXIT_OK)


def _one_line(exc: Exception) -> str:
    message = " ".join(exc.format_message().split())
    ctx = getattr(exc, "ctx", None)
    if isinstance(exc, _USAGE_ERROR) and ctx is not None:
        message += f" (see {ctx.command_path} --help)"
    return message


app = typer.Typer(cls=_Commands, add_completion=False, no_args_is_help=True,
                  help="UAV velocity-planning testbed: fly scenarios, predict, detect, plan, record.")


@dataclass(frozen=True)
class CliState:
    """What the `testbed` group passes to its commands through Typer's context (ctx.obj)."""

    debug: bool = False


DEBUG_HELP = "Show tracebacks of internal failures."


def debug_option() -> Any:
    """The --debug flag of every command (`testbed --debug run` and `testbed run --debug` alike)."""
    return typer.Option(False, "--debug", help=f"{DEBUG_HELP} (Also accepted before the command.)")


@app.callback()
def _main(ctx: typer.Context,
          debug: bool = typer.Option(False, "--debug", help=f"{DEBUG_HELP} (Also accepted after the command.)")
          ) -> None:
    ctx.obj = CliState(debug=debug)


def debug_wanted(ctx: typer.Context, debug: bool) -> bool:
    """--debug given after the command, or before it (on the group)."""
    return debug or (isinstance(ctx.obj, CliState) and ctx.obj.debug)


class RaisedElsewhere(Exception):
    """An exception raised in another process (the child of `testbed run`), carried as text.

    Attributes:
        type_name: the name of the original exception's type.
        message: its message.
        traceback_text: its formatted traceback (printed with --debug).
    """

    def __init__(self, type_name: str, message: str, traceback_text: str):
        super().__init__(message)
        self.type_name, self.message, self.traceback_text = type_name, message, traceback_text


def guarded(fn: Callable[[], int], debug: bool = False) -> None:
    """Run a command body, mapping errors to the documented exit codes.

    Args:
        fn: the body; returns the exit code.
        debug: print the traceback of an internal failure.
    """
    try:
        code = fn()
    except InputError as exc:
        print_error(str(exc))
        raise typer.Exit(EXIT_INPUT) from None
    except KeyboardInterrupt:
        note("interrupted")
        raise typer.Exit(EXIT_INTERRUPTED) from None
    except typer.Exit:
        raise
    except RaisedElsewhere as exc:  # an internal failure of the run's process
        if debug:
            sys.stderr.write(exc.traceback_text)
        print_error(f"{exc.type_name}: {exc.message}", label="internal failure:")
        raise typer.Exit(EXIT_INTERNAL) from None
    except Exception as exc:  # an internal failure: one line unless --debug
        if debug:
            traceback.print_exc()
        print_error(f"{type(exc).__name__}: {exc}", label="internal failure:")
        raise typer.Exit(EXIT_INTERNAL) from None
    raise typer.Exit(code)


# ----------------------------------------------------------------------------------------------
# typed flags: one parser per kind of value, the same in every command

def int_at_least(minimum: int) -> Callable[[str], int]:
    """A flag parser for an integer >= minimum (Typer names the flag in the error)."""

    def parse(text: Any) -> int:
        if isinstance(text, int) and not isinstance(text, bool):
            value = text
        else:
            try:
                value = int(str(text).strip())
            except ValueError:
                raise typer.BadParameter(f"expected an integer >= {minimum}, got {str(text)!r}") from None
        if value < minimum:
            raise typer.BadParameter(f"expected an integer >= {minimum}, got {value}")
        return value

    return parse


def positive_seconds(text: Any) -> float:
    """A flag parser for a finite duration > 0 s."""
    try:
        value = float(str(text).strip())
    except ValueError:
        raise typer.BadParameter(f"expected a number of seconds > 0, got {str(text)!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise typer.BadParameter(f"expected a finite number of seconds > 0, got {str(text)!r}")
    return value


def port_number(text: Any) -> int:
    """A flag parser for a TCP port, 0 (any free port) to 65535."""
    value = int_at_least(0)(text)
    if value > 65535:
        raise typer.BadParameter(f"expected a port from 0 to 65535, got {value}")
    return value


# ----------------------------------------------------------------------------------------------
# paths and scenarios

def writable_folder(path: Path, key: str = "--out") -> Path:
    """Make sure `path` is a folder this process can write into (created if absent), before any
    work: an --out that is a file or cannot be written is bad input, not a failure after a run.

    Raises:
        InputError: naming `key`, the path and why.
    """
    if path.exists() and not path.is_dir():
        raise InputError(f"expected a folder to write into, got a file: {path}", key=key)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the folder {path}: {exc.strerror or exc}", key=key) from None
    try:
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        raise InputError(f"cannot write into the folder {path}: {exc.strerror or exc}", key=key) from None
    return path


def load_with_seed(scenario: str, seed: Optional[int]):
    """The scenario (file or library name) and the run seed (the scenario's unless given)."""
    from testbed.scenario import load_scenario

    sc = load_scenario(scenario)
    return sc, (sc.seed if seed is None else seed)


def check_particles(scenario: Any, particles: Optional[int], key: str = "--particles") -> None:
    """Refuse a --particles that the scenario's own `[predictor] particles` could not be: above
    the estimate of what a run may need (testbed.scenario.check_budget, as the loader applies it
    to the file) or outside the key's range. Nothing to check when `particles` is None.

    Raises:
        InputError: naming `key` (and the scenario file), with the estimate or the range.
    """
    from testbed.scenario import check_budget
    from testbed.scenario.limits import RANGES

    if particles is None:
        return
    rng = RANGES["predictor.particles"]
    try:
        check_budget(scenario, particles=particles)
    except InputError as exc:
        raise InputError(exc.message, file=exc.file, key=key) from None
    except OverflowError:  # too large for the estimate's floating point: the range says it
        pass
    if not rng.contains(particles):
        raise InputError(f"expected an integer in {rng.text()} (as [predictor] particles), got {particles}",
                         file=scenario.source, key=key)


def has_display() -> bool:
    """Whether a native window can open: on Linux only with an X11 or Wayland display."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def progress_bar(label: str, total_s: float):
    """A transient progress bar on stderr (terminals only) and its update(t_s) function."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    progress = Progress(TextColumn(escape(label)), BarColumn(),
                        TextColumn("{task.completed:.0f}/{task.total:.0f} s"),
                        TimeRemainingColumn(), console=err_console, transient=True,
                        disable=not err_console.is_terminal)
    task = progress.add_task(label, total=total_s)
    return progress, (lambda t: progress.update(task, completed=t))
