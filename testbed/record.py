"""Rerun recordings of runs: entity paths, colours and the blueprint in one place.

Layout of a recording (timeline "sim_time", seconds):

    world/paths/<id>            planned waypoint path (static)
    world/uav/<id>/trail/<k>    truth trajectory, one entity per `TRAIL_CHUNK_S` chunk, so that no
                                ever-growing line is re-logged (the file stays linear in time)
    world/uav/<id>/now          current position
    plots/airspeed/<id>/actual  true airspeed (m/s); .../command the commanded airspeed
    plots/altitude/<id>         height (ENU up, m)
    events                      text log (collision detected, plan changed, loss of separation)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

TIMELINE = "sim_time"
TRAIL_CHUNK_S = 10.0
TRAIL_UPDATE_S = 1.0

_PALETTE = np.array([
    [31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
    [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207],
], dtype=np.uint8)


def uav_color(index: int) -> np.ndarray:
    """(3,) uint8 RGB colour of the index-th UAV of a scenario."""
    return _PALETTE[index % len(_PALETTE)]


def blueprint(uav_ids: list[str]) -> rrb.Blueprint:
    """The default layout: the 3-D scene beside the time series and the event log."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="3-D scene"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="plots/airspeed", name="airspeed (m/s)"),
                rrb.TimeSeriesView(origin="plots/altitude", name="altitude (m)"),
                rrb.TextLogView(origin="events", name="events"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


class Recorder:
    """One Rerun recording of one run, written to `path` as it goes.

    Args:
        path: the .rrd file to write.
        scenario: the scenario (UAV ids, paths).
        recording_id: fixed id so the same run gives the same recording metadata.
    """

    def __init__(self, path: str | Path, scenario, recording_id: str | None = None):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.ids = [u.id for u in scenario.uavs]
        self.colors = {uid: uav_color(k) for k, uid in enumerate(self.ids)}
        self.rec = rr.RecordingStream("testbed", recording_id=recording_id or f"{scenario.name}")
        self.rec.save(self.path, default_blueprint=blueprint(self.ids))
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for u in scenario.uavs:
            wp = u.waypoints_array
            self.rec.log(f"world/paths/{u.id}", rr.LineStrips3D([wp], colors=[self.colors[u.id]], radii=0.6,
                                                                 labels=[u.id]), static=True)
            self.rec.log(f"plots/airspeed/{u.id}/actual",
                         rr.SeriesLines(colors=[self.colors[u.id]], names=[f"{u.id} actual"]), static=True)
            self.rec.log(f"plots/airspeed/{u.id}/command",
                         rr.SeriesLines(colors=[self.colors[u.id]], names=[f"{u.id} command"], widths=[0.5]),
                         static=True)
            self.rec.log(f"plots/altitude/{u.id}",
                         rr.SeriesLines(colors=[self.colors[u.id]], names=[u.id]), static=True)

    def event(self, t_s: float, text: str, level: str = "INFO") -> None:
        """A line of the event log at time t_s (s)."""
        self.rec.set_time(TIMELINE, duration=float(t_s))
        self.rec.log("events", rr.TextLog(text, level=level))

    def truth_tracks(self, tracks: dict[str, dict[str, np.ndarray]]) -> None:
        """Log whole truth tracks ({id: TruthTrack.arrays()}) in bulk, as columns.

        The trail of each chunk of TRAIL_CHUNK_S seconds is re-logged every TRAIL_UPDATE_S with
        the points of that chunk only, so the file grows linearly with the run's length.
        """
        for uid, tr in tracks.items():
            t, pos = tr["t"], tr["pos"]
            if t.size == 0:
                continue
            color = self.colors[uid]
            times = rr.TimeColumn(TIMELINE, duration=t)
            self.rec.send_columns(f"plots/airspeed/{uid}/actual", indexes=[times],
                                  columns=rr.Scalars.columns(scalars=tr["airspeed"]))
            self.rec.send_columns(f"plots/airspeed/{uid}/command", indexes=[times],
                                  columns=rr.Scalars.columns(scalars=tr["airspeed_cmd"]))
            self.rec.send_columns(f"plots/altitude/{uid}", indexes=[times],
                                  columns=rr.Scalars.columns(scalars=pos[:, 2]))
            self.rec.send_columns(f"world/uav/{uid}/now", indexes=[times],
                                  columns=rr.Points3D.columns(positions=pos).partition(np.ones(t.size, dtype=int)))
            self.rec.log(f"world/uav/{uid}/now", rr.Points3D.from_fields(colors=[color], radii=[4.0],
                                                                         labels=[uid]), static=True)
            chunk = np.floor((t - t[0]) / TRAIL_CHUNK_S).astype(int)
            update_every = max(1, int(round(TRAIL_UPDATE_S / np.median(np.diff(t))))) if t.size > 1 else 1
            for k in np.unique(chunk):
                idx = np.flatnonzero(chunk == k)
                lo = max(idx[0] - 1, 0)  # overlap one sample so chunks join
                ends = list(range(idx[0] + update_every - 1, idx[-1], update_every)) + [idx[-1]]
                for end in ends:
                    self.rec.set_time(TIMELINE, duration=float(t[end]))
                    self.rec.log(f"world/uav/{uid}/trail/{k:03d}",
                                 rr.LineStrips3D([pos[lo:end + 1]], colors=[color], radii=0.8))

    def close(self) -> None:
        """Flush and close the file."""
        self.rec.flush()
        rr.disconnect(self.rec)
