"""`testbed fly`: the truth only (JSBSim under the autopilots), no prediction or planning."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable

from testbed.run.metrics import build_metrics, write_json_atomic
from testbed.run.tracking import GpsNavigation
from testbed.scenario import Scenario
from testbed.sim.fleet import Fleet


def fly(scenario: Scenario, seed: int, out_dir: str | Path = "runs", rrd: bool = True,
        progress: Callable[[float], None] | None = None) -> dict[str, Any]:
    """Fly a scenario's truth for its duration and write DIR/<scenario>-s<seed>.json (and .rrd).

    Args:
        scenario: the validated scenario.
        seed: the run's seed (turbulence).
        out_dir: output folder.
        rrd: write a Rerun recording of the truth.
        progress: called with the simulation time (s) once per simulated second.

    Returns:
        The metrics dict (resolver "none", avoidance false), also written to the JSON file.
    """
    out = Path(out_dir)
    stem = f"{scenario.name}-s{seed}"
    wall0 = time.perf_counter()
    fleet = Fleet(scenario, seed)
    navigation = GpsNavigation(scenario, fleet, seed)  # what schedule tracking runs on, as in the loop
    next_report = 1.0
    while fleet.t_s < scenario.duration_s - 1e-9 and not fleet.finished:
        navigation.measure()
        fleet.step()
        if progress is not None and fleet.t_s >= next_report:
            progress(fleet.t_s)
            next_report += 1.0
    wall = time.perf_counter() - wall0
    tracks = {uid: tr.arrays() for uid, tr in fleet.tracks.items()}
    rrd_path = None
    if rrd:
        from testbed.run.record import Recorder

        rec = Recorder(out / f"{stem}.rrd", scenario, recording_id=stem)
        rec.truth_tracks(tracks)
        for uid, arr in sorted(fleet.arrival_s.items(), key=lambda kv: (kv[1] is None, kv[1] or 0.0)):
            if arr is not None:
                rec.event(arr, f"{uid} arrived")
        rec.close()
        rrd_path = str(out / f"{stem}.rrd")
    metrics = build_metrics(scenario=scenario, seed=seed, resolver="none", avoidance=False, tracks=tracks,
                            arrival_s=fleet.arrival_s, sim_time_s=fleet.t_s, wall_time_s=wall,
                            rrd=rrd_path).to_dict()
    write_json_atomic(out / f"{stem}.json", metrics)
    return metrics
