"""Rerun recordings of runs: entity paths, colours and the blueprint in one place.

Layout of a recording (timeline "sim_time", seconds):

    world/paths/<id>            planned waypoint path (static)
    world/uav/<id>/trail        truth trajectory, one segment of `TRAIL_UPDATE_S` per row, each
                                logged once; the blueprint's visible time range (from the start
                                of the timeline to the cursor) shows the segments flown so far
    world/uav/<id>/now          current position
    world/uav/<id>/plan         where the plan being flown puts the UAV now (s_plan on its path)
    plots/airspeed/<id>/actual  true airspeed (m/s); .../command the commanded airspeed
    plots/altitude/<id>         height (ENU up, m)
    plots/lag/<id>              behind schedule: s_plan - s (m)
    plots/lag/<id>/band_low, band_high
                                the lag's predicted along-track 95 % band, `BAND_HORIZON_S`
                                ahead: s_plan - s_mean -+ along_q_m of the prediction made
                                BAND_HORIZON_S earlier, logged at the time it predicts (the lag
                                leaves it about 5 % of the time when the predictor is honest)
    plots/separation/<a>-<b>/   true distance of the pair, the required separation sigma_req (m)
                                predicted at each period, and the minimum separation (m)
    world/uav/<id>/particles    predicted particles at each planning period, every `stride`-th
                                particle at every horizon sample (the stride is in the text log
                                world/uav/<id>/particles/info)
    world/uav/<id>/predicted    predicted mean trajectory over the horizon
    world/zones                 conflict-zone cells as boxes, coloured per pair of vehicles;
                                the cells of zones with a predicted collision are red and larger
    events                      text log (collision detected, plan changed, loss of separation)

Cost: no Rerun call per simulation step. The planning periods (particles, means, zones: one
archetype per entity and period) are buffered and sent as columns every `FLUSH_S` of simulated
time (sooner past `FLUSH_BYTES`) and at `close`; the truth (trails, current positions,
airspeeds, schedule lag) and the separations are sent as columns once, at the end of the run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from testbed.guidance import path_geometry

TIMELINE = "sim_time"
TRAIL_UPDATE_S = 1.0
"""Length (s) of the segments of a truth trail: one row of world/uav/<id>/trail each."""
BAND_HORIZON_S = 10.0
"""How far ahead (s) the along-track band of the lag plot was predicted."""
FLUSH_S = 20.0
"""Planning periods are buffered and sent to Rerun as columns once per this much simulated time
(Rerun's cost is mostly per call: 20 periods cost about what one does), or sooner: FLUSH_BYTES."""
FLUSH_BYTES = 32 * 2**20
"""The buffered periods are sent as soon as their particles and means reach this many bytes."""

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


def trail_segments(n: int, step: int) -> tuple[list[int], list[int]]:
    """First and last sample indices of the segments of a trail of n >= 1 samples, `step`
    samples each (the last one shorter): a segment starts at the last sample of the one before,
    so that they join, and every other sample is in exactly one segment."""
    ends = list(range(step, n - 1, step)) + [n - 1]
    return [0] + ends[:-1], ends


def _period_rows() -> dict[str, list]:
    """The buffer of one UAV's planning periods: times (s), particles, info texts, means."""
    return {"t": [], "particles": [], "info": [], "mean": []}


def _zone_rows() -> dict[str, list]:
    """The buffer of the conflict zones' planning periods: times (s), box centres, sizes, colours."""
    return {"t": [], "centres": [], "half": [], "colors": []}


def blueprint(uav_ids: list[str], waypoints: list[np.ndarray] | None = None) -> rrb.Blueprint:
    """The default layout: the 3-D scene (framed on the paths) beside the time series and the log.

    The trails show every segment logged up to the time cursor (a visible time range from the
    start of the timeline), the rest of the scene its latest value.
    """
    eye = framing(waypoints) if waypoints else None
    history = rrb.VisibleTimeRanges(timeline=TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                    end=rrb.TimeRangeBoundary.cursor_relative())
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="3-D scene", eye_controls=eye,
                              overrides={f"world/uav/{uid}/trail": history for uid in uav_ids}),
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
            for side in ("low", "high"):
                self.rec.log(f"plots/lag/{u.id}/band_{side}",
                             rr.SeriesLines(colors=[self.colors[u.id]], widths=[0.5],
                                            names=[f"{u.id} predicted 95 % ({BAND_HORIZON_S:g} s ahead)"]),
                             static=True)
            self.rec.log(f"world/uav/{u.id}/particles",
                         rr.Points3D.from_fields(colors=[np.append(self.colors[u.id], 90)], radii=[0.5]), static=True)
            self.rec.log(f"world/uav/{u.id}/predicted",
                         rr.LineStrips3D.from_fields(colors=[self.colors[u.id]], radii=[0.4]), static=True)
            self.rec.log(f"world/uav/{u.id}/trail",
                         rr.LineStrips3D.from_fields(colors=[self.colors[u.id]], radii=[0.8]), static=True)
        self._rows = {uid: _period_rows() for uid in self.ids}
        self._band: dict[str, list[tuple[float, float, float]]] = {uid: [] for uid in self.ids}
        """Per UAV: (t + BAND_HORIZON_S, s_mean, along_q_m) of each period's prediction (s, m, m)."""
        self._zones = _zone_rows()
        self._buffered = 0  # bytes of particles and means in the buffer

    def event(self, t_s: float, text: str, level: str = "INFO") -> None:
        """A line of the event log at time t_s (s)."""
        self.rec.set_time(TIMELINE, duration=float(t_s))
        self.rec.log("events", rr.TextLog(text, level=level))

    def truth_tracks(self, tracks: dict[str, dict[str, np.ndarray]]) -> None:
        """Log whole truth tracks ({id: TruthTrack.arrays()}) in bulk, as columns: one
        `send_columns` call per entity, every sample logged once (the file is linear in time)."""
        for uid, tr in tracks.items():
            t, pos = tr["t"], tr["pos"]
            if t.size == 0:
                continue
            times = rr.TimeColumn(TIMELINE, duration=t)
            self.rec.send_columns(f"plots/airspeed/{uid}/actual", indexes=[times],
                                  columns=rr.Scalars.columns(scalars=tr["airspeed"]))
            self.rec.send_columns(f"plots/airspeed/{uid}/command", indexes=[times],
                                  columns=rr.Scalars.columns(scalars=tr["airspeed_cmd"]))
            self.rec.send_columns(f"plots/altitude/{uid}", indexes=[times],
                                  columns=rr.Scalars.columns(scalars=pos[:, 2]))
            self.rec.send_columns(f"world/uav/{uid}/now", indexes=[times],
                                  columns=rr.Points3D.columns(positions=pos).partition(np.ones(t.size, dtype=int)))
            self.rec.log(f"world/uav/{uid}/now", rr.Points3D.from_fields(colors=[self.colors[uid]], radii=[4.0],
                                                                         labels=[uid]), static=True)
            self._schedule(uid, times, tr)
            self._trail(uid, t, pos)

    def _trail(self, uid: str, t: np.ndarray, pos: np.ndarray) -> None:
        """The truth trail (t (T,) s, pos (T, 3) m) as segments of TRAIL_UPDATE_S, each logged once
        at the time of its last sample."""
        step = max(1, int(round(TRAIL_UPDATE_S / np.median(np.diff(t))))) if t.size > 1 else 1
        starts, ends = trail_segments(t.size, step)
        self.rec.send_columns(f"world/uav/{uid}/trail", indexes=[rr.TimeColumn(TIMELINE, duration=t[ends])],
                              columns=rr.LineStrips3D.columns(strips=[pos[i:j + 1] for i, j in zip(starts, ends)]))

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
        band = np.array(self._band.get(uid, []), dtype=float).reshape(-1, 3)
        band = band[band[:, 0] <= tr["t"][-1] + 1e-9]
        if band.size:
            lag_mean = np.interp(band[:, 0], tr["t"], tr["s_plan"]) - band[:, 1]
            at = [rr.TimeColumn(TIMELINE, duration=band[:, 0])]
            for side, sign in (("low", -1.0), ("high", 1.0)):
                self.rec.send_columns(f"plots/lag/{uid}/band_{side}", indexes=at,
                                      columns=rr.Scalars.columns(scalars=lag_mean + sign * band[:, 2]))

    def period(self, t_s: float, predictions: dict, detection, cell_m: float, result=None) -> None:
        """One planning period at time t_s (s): particles, predicted means and conflict zones.

        Buffered (copies of the arrays, no Rerun call) and sent as columns, one call per entity,
        every FLUSH_S of simulated time or FLUSH_BYTES, by `flush` and by `close`.
        """
        for uid, p in predictions.items():
            rows = self._rows[uid]
            rows["t"].append(float(t_s))
            rows["particles"].append(np.array(p.particles, dtype=np.float32).reshape(-1, 3))
            rows["info"].append(f"{uid}: {p.particles.shape[1]} particles shown (stride {p.stride}), "
                                f"sigma_max {p.sigma_max:.1f} m")
            rows["mean"].append(np.array(p.mean, dtype=np.float32))
            self._buffered += rows["particles"][-1].nbytes + rows["mean"][-1].nbytes
            j = int(np.searchsorted(p.t, t_s + BAND_HORIZON_S - 1e-6))
            if j < p.t.size:
                self._band[uid].append((float(p.t[j]), float(p.s_mean[j]), float(p.along_q_m[j])))
        zones = self._zones
        zones["t"].append(float(t_s))
        for key, value in zip(("centres", "half", "colors"), self._zone_boxes(detection, cell_m)):
            zones[key].append(value)
        if t_s - zones["t"][0] >= FLUSH_S - 1e-9 or self._buffered >= FLUSH_BYTES:
            self.flush()

    def _zone_boxes(self, detection, cell_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The cells of every conflict zone as boxes: centres (N, 3) m, half sizes (N, 3) m and
        RGBA colours (N, 4) uint8 (the pair's colour, red and larger for a predicted collision)."""
        zs = [z for z in detection.zones if z.cells.size]
        if not zs:
            return np.empty((0, 3), np.float32), np.empty((0, 3), np.float32), np.empty((0, 4), np.uint8)
        counts = [len(z.cells) for z in zs]
        centres = (np.concatenate([z.cells for z in zs]).astype(float) + 0.5) * cell_m
        rgba = np.array([self._zone_rgba(z) for z in zs], dtype=np.uint8)
        half = 0.5 * cell_m * np.array([1.0 if z.collision else 0.9 for z in zs])
        return (centres.astype(np.float32), np.repeat(np.repeat(half[:, None], 3, axis=1), counts, axis=0),
                np.repeat(rgba, counts, axis=0))

    def _zone_rgba(self, zone) -> np.ndarray:
        if zone.collision:
            return np.array([255, 30, 30, 200])
        idx = [self.ids.index(v) for v in zone.vehicles if v in self.ids]
        base = np.mean([uav_color(k) for k in idx], axis=0) if idx else np.array([200, 200, 200])
        return np.append(base, 70)

    def flush(self) -> None:
        """Send the buffered planning periods to Rerun: per entity, one `send_columns` call."""
        for uid, rows in self._rows.items():
            if not rows["t"]:
                continue
            times = [rr.TimeColumn(TIMELINE, duration=rows["t"])]
            pts = rows["particles"]
            self.rec.send_columns(f"world/uav/{uid}/particles", indexes=times,
                                  columns=rr.Points3D.columns(positions=np.concatenate(pts)).partition(
                                      [len(a) for a in pts]))
            self.rec.send_columns(f"world/uav/{uid}/particles/info", indexes=times,
                                  columns=rr.TextLog.columns(text=rows["info"], level=["DEBUG"] * len(pts)))
            self.rec.send_columns(f"world/uav/{uid}/predicted", indexes=times,
                                  columns=rr.LineStrips3D.columns(strips=rows["mean"]))
            self._rows[uid] = _period_rows()
        zones = self._zones
        if zones["t"]:
            counts = [len(c) for c in zones["centres"]]
            self.rec.send_columns("world/zones", indexes=[rr.TimeColumn(TIMELINE, duration=zones["t"])],
                                  columns=rr.Boxes3D.columns(centers=np.concatenate(zones["centres"]),
                                                             half_sizes=np.concatenate(zones["half"]),
                                                             colors=np.concatenate(zones["colors"])).partition(counts))
            self._zones = _zone_rows()
        self._buffered = 0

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
        """Send what is buffered, flush and close the file."""
        self.flush()
        self.rec.flush()
        rr.disconnect(self.rec)
