"""The `testbed` commands of one run or one file: check, run, fly, identify."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer
from rich.table import Table
from rich.text import Text

from testbed.cli.common import (EXIT_INPUT, EXIT_INTERNAL, EXIT_LOS, EXIT_OK, app, check_particles, console,
                                debug_option, debug_wanted, guarded, int_at_least, load_with_seed, note,
                                print_error, progress_bar, say, writable_folder)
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


def _resolver(sc, resolver: Optional[str]) -> str:
    """The resolver of a run: --resolver, else the scenario's; checked before the run starts."""
    from testbed.config import ResolverName, choices

    name, known = resolver or sc.planner.resolver, choices(ResolverName)
    if name not in known:
        raise InputError(f"expected one of {', '.join(known)}, got {name!r}", key="--resolver")
    return name


def _failed_by_death(answer, job) -> int:
    """A run whose process died: one line (its metrics JSON is written), exit 3."""
    print_error(f"{answer.died}; metrics: {job.json_path}", label="run failed:")
    return EXIT_INTERNAL


@app.command()
def run(ctx: typer.Context,
        scenario: str = typer.Argument(DEFAULT_SCENARIO, help="Scenario file or library name."),
        seed: Optional[int] = seed_option(),
        out: Path = typer.Option(Path("runs"), "--out", help="Output folder."),
        no_avoidance: bool = typer.Option(False, "--no-avoidance",
                                          help="Same truth (same seed, same turbulence), planner off."),
        particles: Optional[int] = particles_option(),
        resolver: Optional[str] = typer.Option(None, "--resolver", help="paper (default), draft (the paper as written), fcfs or none."),
        no_rrd: bool = typer.Option(False, "--no-rrd", help="Do not write a Rerun recording."),
        plots: bool = typer.Option(False, "--plots", help="Also write PNG figures (top view, separation, airspeed)."),
        debug: bool = debug_option()) -> None:
    """Fly one scenario closed loop: truth, prediction, detection, planning, speed commands."""
    from testbed.cli.child import RunJob, run_job

    def body() -> int:
        sc, s = load_with_seed(scenario, seed)
        check_particles(sc, particles)
        job = RunJob("run", sc, s, writable_folder(out), _resolver(sc, resolver), avoidance=not no_avoidance,
                     particles=particles, rrd=not no_rrd, plots=plots)
        progress, update = progress_bar(f"running {sc.name}", sc.duration_s)
        answer = run_job(job, update, progress)
        if answer.died is not None:
            return _failed_by_death(answer, job)
        metrics = answer.metrics
        print_summary(metrics)
        if answer.figures:
            say("figures: " + ", ".join(answer.figures))
        pl = metrics["planner"]
        say(f"resolver {metrics['resolver']}, planner calls {pl['calls']}, replans {pl['replans']}, "
            f"p95 {pl['p95_ms']} ms; first collision predicted at {metrics['first_collision_predicted_s']} s")
        say(f"metrics: {job.json_path}")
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
    from testbed.cli.child import RunJob, run_job

    def body() -> int:
        sc, s = load_with_seed(scenario, seed)
        job = RunJob("fly", sc, s, writable_folder(out), "none", avoidance=False, rrd=not no_rrd)
        progress, update = progress_bar(f"flying {sc.name}", sc.duration_s)
        answer = run_job(job, update, progress)
        if answer.died is not None:
            return _failed_by_death(answer, job)
        print_summary(answer.metrics)
        say(f"metrics: {job.json_path}")
        return EXIT_LOS if answer.metrics["los_events"] > 0 else EXIT_OK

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
        note(f"flying the identification manoeuvres of {aircraft} (speed, heading and altitude "
             "steps, speed ramps, altitude hold in turbulence)...")
        result, path = identify_aircraft(aircraft, out)
        say(format_fit(result))
        say(f"written: {path}")
        return EXIT_OK

    guarded(body, debug_wanted(ctx, debug))
