"""The `testbed` commands of one run or one file: check, run, fly, identify."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer
from rich.table import Table
from rich.text import Text

from testbed.cli.common import (EXIT_INPUT, EXIT_INTERNAL, EXIT_LOS, EXIT_OK, app, console, debug_option,
                                debug_wanted, guarded, int_at_least, load_with_seed, note, print_error,
                                progress_bar, say, writable_folder)
from testbed.errors import InputError
from testbed.resources import DEFAULT_SCENARIO

SEED_HELP = "Run seed, an integer >= 0 (default: the scenario's)."
PARTICLES_HELP = "Particles per UAV, an integer >= 1 (default: the scenario's)."


def seed_option():
    return typer.Option(None, "--seed", parser=int_at_least(0), metavar="INTEGER", help=SEED_HELP)


def particles_option():
    return typer.Option(None, "--particles", parser=int_at_least(1), metavar="INTEGER", help=PARTICLES_HELP)


def print_summary(metrics: dict) -> None:
    """The pairs' minimum separations, the arrivals and the totals of one run's metrics."""
    table = Table(title=Text(f"{metrics['scenario']} seed {metrics['seed']} ({metrics['status']})"))
    for col in ("pair", "min separation (m)", "at (s)"):
        table.add_column(col)
    for p in metrics["pairs"]:
        table.add_row(Text(f"{p['a']}-{p['b']}"),
                      "-" if p["min_separation_m"] is None else f"{p['min_separation_m']:.1f}",
                      "-" if p["at_s"] is None else f"{p['at_s']:.1f}")
    console.print(table)
    arrivals = ", ".join(f"{u['id']} {u['arrival_s']:.1f} s" if u["arrival_s"] is not None else f"{u['id']} not arrived"
                         for u in metrics["uavs"])
    say(f"arrivals: {arrivals}")
    say(f"threshold {metrics['minimum_separation_m']:g} m, min separation "
        f"{metrics['min_separation_m']} m, losses of separation: {metrics['los_events']}; "
        f"simulated {metrics['sim_time_s']:g} s in {metrics['wall_time_s']:.1f} s")
    if metrics.get("rrd"):
        say(f"recording: {metrics['rrd']}  (testbed show {metrics['rrd']})")


@app.command()
def check(ctx: typer.Context,
          scenarios: List[Path] = typer.Argument(..., help="Scenario files (or library names)."),
          debug: bool = debug_option()) -> None:
    """Validate scenario files: exit 0 when all are valid, 2 with one line per error."""
    from testbed.scenario import load_scenario

    def body() -> int:
        bad = 0
        for path in scenarios:
            try:
                sc = load_scenario(path)
            except InputError as exc:
                bad += 1
                print_error(str(exc))
                continue
            say(f"ok: {sc.source} ({sc.name}, {len(sc.uavs)} UAVs, {sc.duration_s:g} s)")
        return EXIT_INPUT if bad else EXIT_OK

    guarded(body, debug_wanted(ctx, debug))


def _write_plots(sc, outcome, stem: Path) -> None:
    from testbed.report import run_plots as figures

    written = [figures.top_view(sc, outcome, f"{stem}-top.png"),
               figures.separation_over_time(sc, {"this run": outcome}, f"{stem}-separation.png"),
               figures.airspeeds(sc, outcome, f"{stem}-airspeed.png")]
    say("figures: " + ", ".join(str(p) for p in written))


@app.command()
def run(ctx: typer.Context,
        scenario: str = typer.Argument(DEFAULT_SCENARIO, help="Scenario file or library name."),
        seed: Optional[int] = seed_option(),
        out: Path = typer.Option(Path("runs"), "--out", help="Output folder."),
        no_avoidance: bool = typer.Option(False, "--no-avoidance",
                                          help="Same truth (same seed, same turbulence), planner off."),
        particles: Optional[int] = particles_option(),
        resolver: Optional[str] = typer.Option(None, "--resolver", help="paper (default), fcfs or none."),
        no_rrd: bool = typer.Option(False, "--no-rrd", help="Do not write a Rerun recording."),
        plots: bool = typer.Option(False, "--plots", help="Also write PNG figures (top view, separation, airspeed)."),
        debug: bool = debug_option()) -> None:
    """Fly one scenario closed loop: truth, prediction, detection, planning, speed commands."""
    from testbed.run.loop import simulate

    def body() -> int:
        sc, s = load_with_seed(scenario, seed)
        writable_folder(out)
        progress, update = progress_bar(f"running {sc.name}", sc.duration_s)
        with progress:
            outcome = simulate(sc, s, resolver=resolver, avoidance=not no_avoidance, particles=particles,
                               out_dir=out, rrd=not no_rrd, progress=update)
        metrics = outcome.metrics
        print_summary(metrics)
        if plots:
            _write_plots(sc, outcome, out / f"{sc.name}-s{s}")
        pl = metrics["planner"]
        say(f"resolver {metrics['resolver']}, planner calls {pl['calls']}, replans {pl['replans']}, "
            f"p95 {pl['p95_ms']} ms; first collision predicted at {metrics['first_collision_predicted_s']} s")
        say(f"metrics: {out / f'{sc.name}-s{s}.json'}")
        if metrics["status"] == "failed":
            print_error(str(metrics["error"]), label="run failed:")
            return EXIT_INTERNAL
        return EXIT_LOS if metrics["los_events"] > 0 else EXIT_OK

    guarded(body, debug_wanted(ctx, debug))


@app.command()
def fly(ctx: typer.Context,
        scenario: str = typer.Argument(DEFAULT_SCENARIO, help="Scenario file or library name."),
        seed: Optional[int] = seed_option(),
        out: Path = typer.Option(Path("runs"), "--out", help="Output folder."),
        no_rrd: bool = typer.Option(False, "--no-rrd", help="Do not write a Rerun recording."),
        debug: bool = debug_option()) -> None:
    """Truth only: the JSBSim aircraft under their autopilots, no prediction or planning."""
    from testbed.run.fly import fly as fly_run

    def body() -> int:
        sc, s = load_with_seed(scenario, seed)
        writable_folder(out)
        progress, update = progress_bar(f"flying {sc.name}", sc.duration_s)
        with progress:
            metrics = fly_run(sc, s, out, rrd=not no_rrd, progress=update)
        print_summary(metrics)
        say(f"metrics: {out / f'{sc.name}-s{s}.json'}")
        return EXIT_LOS if metrics["los_events"] > 0 else EXIT_OK

    guarded(body, debug_wanted(ctx, debug))


@app.command()
def identify(ctx: typer.Context,
             aircraft: str = typer.Argument(..., help="A folder of aircraft/ (e.g. rascal110)."),
             out: Optional[Path] = typer.Option(None, "--out",
                                                help="File to write (default aircraft/<name>/model.toml)."),
             debug: bool = debug_option()) -> None:
    """Fit the simplified model's parameters to the JSBSim airframe under its autopilot."""

    def body() -> int:
        from testbed.predict.identify import format_fit
        from testbed.run.identify import identify_aircraft
        from testbed.scenario.catalogue import airframe_limits, available_aircraft

        if aircraft not in available_aircraft() or airframe_limits(aircraft) is None:
            raise InputError(f"expected one of this project's airframes ({', '.join(available_aircraft())}) "
                             f"with a limits.toml, got {aircraft!r}", key="AIRCRAFT")
        if out is not None:  # fail before flying, not after: the fit must not be lost
            if out.is_dir():
                raise InputError(f"expected a file to write, got a folder: {out}", key="--out")
            writable_folder(out.parent)
        note(f"flying step responses of {aircraft} (speed, heading, altitude at three speeds)...")
        result, path = identify_aircraft(aircraft, out)
        say(format_fit(result))
        say(f"written: {path}")
        return EXIT_OK

    guarded(body, debug_wanted(ctx, debug))
