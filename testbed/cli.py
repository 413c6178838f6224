"""The `testbed` command line: argument parsing and printing only.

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


def _load(scenario: str, seed: Optional[int]):
    from testbed.scenario import load_scenario

    sc = load_scenario(scenario)
    if seed is not None and seed < 0:
        raise InputError(f"expected a seed >= 0, got {seed}", key="--seed")
    return sc, (sc.seed if seed is None else seed)


def _progress_bar(label: str, total_s: float):
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    progress = Progress(TextColumn(label), BarColumn(), TextColumn("{task.completed:.0f}/{task.total:.0f} s"),
                        TimeRemainingColumn(), console=err_console, transient=True,
                        disable=not err_console.is_terminal)
    task = progress.add_task(label, total=total_s)
    return progress, (lambda t: progress.update(task, completed=t))


def _print_summary(metrics: dict) -> None:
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


@app.command()
def run(scenario: str = typer.Argument(DEFAULT_SCENARIO, help="Scenario file or library name."),
        seed: Optional[int] = typer.Option(None, "--seed", help="Run seed (default: the scenario's)."),
        out: Path = typer.Option(Path("runs"), "--out", help="Output folder."),
        no_avoidance: bool = typer.Option(False, "--no-avoidance",
                                          help="Same truth (same seed, same turbulence), planner off."),
        particles: Optional[int] = typer.Option(None, "--particles", help="Particles per UAV."),
        resolver: Optional[str] = typer.Option(None, "--resolver", help="paper (default), fcfs or none."),
        no_rrd: bool = typer.Option(False, "--no-rrd", help="Do not write a Rerun recording."),
        plots: bool = typer.Option(False, "--plots", help="Also write PNG figures (top view, separation, airspeed).")
        ) -> None:
    """Fly one scenario closed loop: truth, prediction, detection, planning, speed commands."""
    from testbed.loop import simulate

    def body() -> int:
        sc, s = _load(scenario, seed)
        if particles is not None and particles < 1:
            raise InputError(f"expected a particle count > 0, got {particles}", key="--particles")
        progress, update = _progress_bar(f"running {sc.name}", sc.duration_s)
        with progress:
            outcome = simulate(sc, s, resolver=resolver, avoidance=not no_avoidance, particles=particles,
                               out_dir=out, rrd=not no_rrd, progress=update)
        metrics = outcome.metrics
        _print_summary(metrics)
        if plots:
            from testbed import plots as figures

            stem = out / f"{sc.name}-s{s}"
            written = [figures.top_view(sc, outcome, f"{stem}-top.png"),
                       figures.separation_over_time(sc, {"this run": outcome}, f"{stem}-separation.png"),
                       figures.airspeeds(sc, outcome, f"{stem}-airspeed.png")]
            console.print("figures: " + ", ".join(str(p) for p in written), highlight=False)
        pl = metrics["planner"]
        console.print(f"resolver {metrics['resolver']}, planner calls {pl['calls']}, replans {pl['replans']}, "
                      f"p95 {pl['p95_ms']} ms; first collision predicted at "
                      f"{metrics['first_collision_predicted_s']} s", highlight=False)
        console.print(f"metrics: {out / f'{sc.name}-s{s}.json'}", highlight=False)
        if metrics["status"] == "failed":
            err_console.print(f"[red]run failed:[/red] {metrics['error']}", highlight=False)
            return EXIT_INTERNAL
        return EXIT_LOS if metrics["los_events"] > 0 else EXIT_OK

    _guarded(body)


@app.command()
def fly(scenario: str = typer.Argument(DEFAULT_SCENARIO, help="Scenario file or library name."),
        seed: Optional[int] = typer.Option(None, "--seed", help="Run seed (default: the scenario's)."),
        out: Path = typer.Option(Path("runs"), "--out", help="Output folder."),
        no_rrd: bool = typer.Option(False, "--no-rrd", help="Do not write a Rerun recording.")) -> None:
    """Truth only: the JSBSim aircraft under their autopilots, no prediction or planning."""
    from testbed.fly import fly as fly_run

    def body() -> int:
        sc, s = _load(scenario, seed)
        progress, update = _progress_bar(f"flying {sc.name}", sc.duration_s)
        with progress:
            metrics = fly_run(sc, s, out, rrd=not no_rrd, progress=update)
        _print_summary(metrics)
        console.print(f"metrics: {out / f'{sc.name}-s{s}.json'}", highlight=False)
        return EXIT_LOS if metrics["los_events"] > 0 else EXIT_OK

    _guarded(body)


@app.command()
def identify(aircraft: str = typer.Argument(..., help="A folder of aircraft/ (e.g. rascal110)."),
             out: Optional[Path] = typer.Option(None, "--out",
                                                help="File to write (default aircraft/<name>/model.toml).")) -> None:
    """Fit the simplified model's parameters to the JSBSim airframe under its autopilot."""

    def body() -> int:
        from testbed.predict.identify import format_fit
        from testbed.sim.airframes import airframe_limits, available_aircraft
        from testbed.sim.identify_flights import identify_aircraft

        if aircraft not in available_aircraft() or airframe_limits(aircraft) is None:
            raise InputError(f"expected one of this project's airframes ({', '.join(available_aircraft())}) "
                             f"with a limits.toml, got {aircraft!r}", key="AIRCRAFT")
        if out is not None:  # fail before flying, not after: the fit must not be lost
            try:
                out.parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise InputError(f"cannot create the output folder: {exc}", file=str(out), key="--out") from None
        err_console.print(f"flying step responses of {aircraft} (speed, heading, altitude at three speeds)...")
        result, path = identify_aircraft(aircraft, out)
        console.print(format_fit(result), highlight=False)
        console.print(f"written: {path}", highlight=False)
        return EXIT_OK

    _guarded(body)


@app.command()
def show(file: Path = typer.Argument(..., help="A .rrd recording.")) -> None:
    """Open a saved run in the Rerun viewer."""
    import shutil
    import subprocess

    def body() -> int:
        if not file.is_file():
            raise InputError("no such recording", file=str(file))
        exe = shutil.which("rerun")
        if exe is None:
            raise InputError("the Rerun viewer (`rerun`, shipped with rerun-sdk) is not on PATH", file=str(file))
        return subprocess.call([exe, str(file)])

    _guarded(body)


from testbed.cli_batch import register as _register_batch  # noqa: E402
_register_batch(app)


def main() -> None:
    """Console-script entry point."""
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
