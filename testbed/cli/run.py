"""The `testbed` commands of one run or one file: check, run, fly, identify, show."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from testbed.cli.common import (EXIT_INPUT, EXIT_INTERNAL, EXIT_LOS, EXIT_OK, guarded, load_with_seed, print_summary,
                                progress_bar, app, console, err_console)
from testbed.errors import InputError
from testbed.resources import DEFAULT_SCENARIO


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

    guarded(body)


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
    from testbed.run.loop import simulate

    def body() -> int:
        sc, s = load_with_seed(scenario, seed)
        if particles is not None and particles < 1:
            raise InputError(f"expected a particle count > 0, got {particles}", key="--particles")
        progress, update = progress_bar(f"running {sc.name}", sc.duration_s)
        with progress:
            outcome = simulate(sc, s, resolver=resolver, avoidance=not no_avoidance, particles=particles,
                               out_dir=out, rrd=not no_rrd, progress=update)
        metrics = outcome.metrics
        print_summary(metrics)
        if plots:
            from testbed.report import run_plots as figures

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

    guarded(body)


@app.command()
def fly(scenario: str = typer.Argument(DEFAULT_SCENARIO, help="Scenario file or library name."),
        seed: Optional[int] = typer.Option(None, "--seed", help="Run seed (default: the scenario's)."),
        out: Path = typer.Option(Path("runs"), "--out", help="Output folder."),
        no_rrd: bool = typer.Option(False, "--no-rrd", help="Do not write a Rerun recording.")) -> None:
    """Truth only: the JSBSim aircraft under their autopilots, no prediction or planning."""
    from testbed.run.fly import fly as fly_run

    def body() -> int:
        sc, s = load_with_seed(scenario, seed)
        progress, update = progress_bar(f"flying {sc.name}", sc.duration_s)
        with progress:
            metrics = fly_run(sc, s, out, rrd=not no_rrd, progress=update)
        print_summary(metrics)
        console.print(f"metrics: {out / f'{sc.name}-s{s}.json'}", highlight=False)
        return EXIT_LOS if metrics["los_events"] > 0 else EXIT_OK

    guarded(body)


@app.command()
def identify(aircraft: str = typer.Argument(..., help="A folder of aircraft/ (e.g. rascal110)."),
             out: Optional[Path] = typer.Option(None, "--out",
                                                help="File to write (default aircraft/<name>/model.toml).")) -> None:
    """Fit the simplified model's parameters to the JSBSim airframe under its autopilot."""

    def body() -> int:
        from testbed.predict.identify import format_fit
        from testbed.scenario.catalogue import airframe_limits, available_aircraft
        from testbed.run.identify import identify_aircraft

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

    guarded(body)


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

    guarded(body)
