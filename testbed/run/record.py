"""Rerun recordings of runs: entity paths, colours and the blueprint in one place.

Layout of a recording (timeline "sim_time", seconds):

    world/paths/<id>            planned waypoint path (static)
    world/uav/<id>/trail/<k>    truth trajectory, one entity per `TRAIL_CHUNK_S` chunk, so that no
                                ever-growing line is re-logged (the file stays linear in time)
    world/uav/<id>/now          current position
    plots/airspeed/<id>/actual  true airspeed (m/s); .../command the commanded airspeed
    plots/altitude/<id>         height (ENU up, m)
    plots/separation/<a>-<b>/   true distance of the pair, the required separation sigma_req (m)
                                predicted at each period, and the minimum separation (m)
    world/uav/<id>/particles    predicted particles (every `stride`-th; the stride is in the
                                entity's label), one cloud per horizon sample
    world/uav/<id>/predicted    predicted mean trajectory over the horizon
    world/zones                 conflict-zone cells as boxes, coloured per pair of vehicles;
                                the cells of zones with a predicted collision are red and larger
    events                      text log (collision detected, plan changed, loss of separation)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from testbed.guidance import path_geometry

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


def framing(waypoints: list[np.ndarray]) -> rrb.EyeControls3D:
    """A 3-D eye that frames every path: looking at the centre of their bounding box from the
    south-west and above, far enough back to see the whole box (waypoints: each (W, 3) ENU m)."""
    pts = np.concatenate(waypoints)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = (lo + hi) / 2.0
    reach = max(float(np.linalg.norm(hi - lo)), 50.0)
    back = np.array([-0.55, -0.75, 0.55]) * reach
    return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=centre + back, look_target=centre,
                             eye_up=[0.0, 0.0, 1.0])


def blueprint(uav_ids: list[str], waypoints: list[np.ndarray] | None = None) -> rrb.Blueprint:
    """The default layout: the 3-D scene (framed on the paths) beside the time series and the log."""
    eye = framing(waypoints) if waypoints else None
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="3-D scene", eye_controls=eye),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="plots/airspeed", name="airspeed (m/s)"),
                rrb.TimeSeriesView(origin="plots/separation", name="pair distance vs required (m)"),
                rrb.TimeSeriesView(origin="plots/lag", name="behind schedule: s_plan - s (m)"),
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
        self.geoms = {u.id: path_geometry(u.waypoints_array) for u in scenario.uavs}
        self.rec.save(self.path, default_blueprint=blueprint(self.ids, [u.waypoints_array for u in scenario.uavs]))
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
            self.rec.log(f"plots/lag/{u.id}", rr.SeriesLines(colors=[self.colors[u.id]], names=[u.id]), static=True)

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
            self._schedule(uid, times, tr)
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

    def _schedule(self, uid: str, times: rr.TimeColumn, tr: dict[str, np.ndarray]) -> None:
        """The ghost at s_plan(t) (where the plan says the UAV is now) and the lag s_plan - s."""
        if "s_plan" not in tr or tr["s_plan"].size != tr["t"].size:
            return
        ghost = self.geoms[uid].point_at(tr["s_plan"])
        self.rec.send_columns(f"world/uav/{uid}/plan", indexes=[times],
                              columns=rr.Points3D.columns(positions=ghost).partition(np.ones(ghost.shape[0], dtype=int)))
        self.rec.log(f"world/uav/{uid}/plan", rr.Points3D.from_fields(colors=[np.append(self.colors[uid], 110)],
                                                                      radii=[3.0], labels=[f"{uid} plan"]), static=True)
        self.rec.send_columns(f"plots/lag/{uid}", indexes=[times],
                              columns=rr.Scalars.columns(scalars=tr["s_plan"] - tr["s"]))

    def period(self, t_s: float, predictions: dict, detection, cell_m: float, result=None) -> None:
        """One planning period: particles, predicted means and conflict zones at time t_s (s)."""
        rec = self.rec
        rec.set_time(TIMELINE, duration=float(t_s))
        for uid, p in predictions.items():
            color = self.colors[uid]
            pts = np.asarray(p.particles, dtype=np.float32).reshape(-1, 3)
            rec.log(f"world/uav/{uid}/particles",
                    rr.Points3D(pts, colors=[np.append(color, 90).astype(np.uint8)], radii=0.5))
            rec.log(f"world/uav/{uid}/particles/info",
                    rr.TextLog(f"{uid}: {p.particles.shape[1]} particles shown (stride {p.stride}), "
                               f"sigma_max {p.sigma_max:.1f} m", level="DEBUG"))
            rec.log(f"world/uav/{uid}/predicted", rr.LineStrips3D([p.mean], colors=[color], radii=0.4))
        centres, colors, sizes = [], [], []
        for z in detection.zones:
            if z.cells.size == 0:
                continue
            c = (z.cells.astype(float) + 0.5) * cell_m
            centres.append(c)
            idx = [self.ids.index(v) for v in z.vehicles if v in self.ids]
            base = np.mean([uav_color(k) for k in idx], axis=0) if idx else np.array([200, 200, 200])
            rgba = np.array([255, 30, 30, 200]) if z.collision else np.append(base, 70)
            colors.append(np.tile(rgba.astype(np.uint8), (len(c), 1)))
            sizes.append(np.full((len(c), 3), 0.5 * cell_m * (1.0 if z.collision else 0.9)))
        if centres:
            rec.log("world/zones", rr.Boxes3D(centers=np.vstack(centres), half_sizes=np.vstack(sizes),
                                              colors=np.vstack(colors)))
        else:
            rec.log("world/zones", rr.Clear(recursive=False))

    def separation(self, tracks: dict[str, dict[str, np.ndarray]],
                   required: dict[tuple[str, str], list[tuple[float, float]]], minimum_m: float) -> None:
        """Per pair: the true distance, the predicted required separation and the minimum (m)."""
        from testbed.run.metrics import all_pairs

        for p in all_pairs(tracks):
            if p.t.size == 0:
                continue
            base = f"plots/separation/{p.a}-{p.b}"
            times = rr.TimeColumn(TIMELINE, duration=p.t)
            self.rec.log(f"{base}/distance", rr.SeriesLines(names=[f"{p.a}-{p.b} distance"]), static=True)
            self.rec.send_columns(f"{base}/distance", indexes=[times],
                                  columns=rr.Scalars.columns(scalars=p.distance_m))
            self.rec.log(f"{base}/minimum", rr.SeriesLines(names=["minimum"], colors=[[255, 0, 0]]), static=True)
            self.rec.send_columns(f"{base}/minimum", indexes=[rr.TimeColumn(TIMELINE, duration=p.t[[0, -1]])],
                                  columns=rr.Scalars.columns(scalars=[minimum_m, minimum_m]))
            req = required.get((p.a, p.b))
            if req:
                arr = np.asarray(req, dtype=float)
                self.rec.log(f"{base}/required", rr.SeriesLines(names=[f"{p.a}-{p.b} required"], widths=[0.5]),
                             static=True)
                self.rec.send_columns(f"{base}/required", indexes=[rr.TimeColumn(TIMELINE, duration=arr[:, 0])],
                                      columns=rr.Scalars.columns(scalars=arr[:, 1]))

    def close(self) -> None:
        """Flush and close the file."""
        self.rec.flush()
        rr.disconnect(self.rec)
