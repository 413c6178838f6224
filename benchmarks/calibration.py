"""Calibration of the predicted spreads against the JSBSim truth, by direction, held out.

Every scenario is flown with its turbulence replaced by the level asked for, in one or both
modes:

- open: the planner off, every UAV on its constant nominal profile; the scenario's GPS and one
  particle filter per UAV from the loop's own `testbed.run.tracking.FleetTracker`;
- closed: the closed loop itself (`testbed.run.loop.simulate` with the planner on, profiles
  changing), its predictions taken as the loop makes them (`simulate(observe=...)`). A prediction
  is made for the profile being flown; a UAV that gets a new profile at t_c (the planner's
  answer, `LoopLog.profile_changes`; that of the same period included) flies another plan from
  then on, so its predictions made at t <= t_c are not scored at horizons t + H >= t_c (those of
  the other UAVs are). What is scored: is the prediction honest for the plan it was made for.

At every planning period each prediction is kept at the horizons H in HORIZONS_S and compared,
H seconds later, with the truth:

- along: |s_true - s_mean|, the along-path distance of the truth against the predicted mean's,
  covered when <= the prediction's along-track quantile `along_q_m`;
- cross: |(p_true - mean) . n|, n the normal of the leg at s_mean, against `cross_q_m`;
- vert: |up_true - mean up| against `vert_q_m`;
- 3d: |p_true - mean| against the 3-D radius `spread_q` (the draft's sphere).

- pair: for every ordered pair of UAVs (i, j) of one flight predicted at the same time, the
  order "i leaves before j enters" that the detector's time windows protect fails when i's lag
  plus j's lead, in time, exceeds the pair's joint buffer: covered when
  -along_i / v_i + along_j / v_j <= sqrt(2 (a_i^2 + a_j^2)), a = along_pair_m / v (the vehicles'
  shares of the pair's quantile, prediction.pair_share_quantile; v the predicted mean's ground
  speed): plan/windows.py's guarantee, which assumes the two errors independent. The pair table
  also gives each share's own coverage (0.755 for a Gaussian) and the correlation of the two
  vehicles' errors (each over its share).

An honest 95 % quantile covers about 95 % of the truths. Predictions whose UAV arrives before
t + H are not scored, nor the first WARMUP_S of each UAV's flight.

Held out: the gust factors (testbed.predict.model.GustCalibration, and SPEED_HOLD_GUST for speed
hold) were fitted on FIT_SCENARIOS with FIT_SEEDS; the tracking gains and reserve were chosen on
the same. By default this benchmark scores SCORE_SEEDS, disjoint from FIT_SEEDS, on
SCORE_SCENARIOS, which include two scenarios never used in any fit (crossing_two, overtake) and
the non-cooperative intruder. The JSON records the factors flown (gust_*_factor under schedule
tracking, gust_speed_hold under speed hold).

    python benchmarks/calibration.py [--scenarios ...] [--levels light moderate severe]
        [--modes open closed] [--seeds 100 101 ...] [--particles N] [--jobs N] [--quick]
        [--factors SIGMA TAU] [--cross-factor C] [--cross-track gust|hold] [--fit]

--fit: FIT_SCENARIOS and FIT_SEEDS instead (what the factors were chosen on). --quick: two
never-fitted scenarios, three held-out seeds, moderate and severe (a few minutes on 2 cores).
Every run uses the scenarios' own tracking law (the default schedule tracking); the open-mode
moderate flights are flown a second time under speed hold for `along95_30s_m_speed`.

The LAST line is one JSON object: per level, mode and tracking law, per horizon and direction,
n, coverage, the 95th percentile of the true error and the mean predicted quantile; and
coverage95_min / coverage95_max over every evaluated level, mode, horizon and direction (pair and speed
hold included), along95_30s_m (schedule tracking, moderate, open mode: the 95th percentile of
the true along-track error at 30 s), along95_30s_m_speed (the same flights under speed hold),
cross95_30s_m (schedule tracking, moderate, open), and along95_30s_m_coop /
along95_30s_m_speed_coop: the two along-track figures over the cooperative UAVs only (a
non-cooperative intruder flies no schedule of ours under either law).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import testbed  # noqa: E402,F401  (before numpy: it sets numpy's CPU features, testbed/numerics.py)
import numpy as np  # noqa: E402

from testbed.guidance import path_geometry  # noqa: E402
from testbed.predict.filter import predict_horizon_batch  # noqa: E402
from testbed.predict.model import GustCalibration, fitted_gust  # noqa: E402
from testbed.predict.prediction import Prediction, leg_normals  # noqa: E402
from testbed.run.loop import simulate  # noqa: E402
from testbed.run.tracking import FleetTracker  # noqa: E402
from testbed.scenario import Scenario, load_scenario  # noqa: E402
from testbed.sim.fleet import Fleet  # noqa: E402

HORIZONS_S = (10.0, 20.0, 30.0)
DIRECTIONS = ("along", "cross", "vert", "3d")
LEVELS = ("light", "moderate", "severe")
MODES = ("open", "closed")
FIT_SCENARIOS = ("paper_three_uav", "ring_4_wide")
FIT_SEEDS = tuple(range(12))
SCORE_SCENARIOS = ("crossing_two", "overtake", "noncoop_intruder", "paper_three_uav", "ring_4_wide")
SCORE_SEEDS = tuple(range(100, 106))
QUICK_SCENARIOS = ("crossing_two", "overtake")
QUICK_SEEDS = (100, 101, 102)
WARMUP_S = 5.0
"""Seconds of a UAV's flight before its predictions are scored."""
TIME_TOL_S = 1e-9
"""Slack on comparisons of the simulation clock (s)."""
SAMPLE_TOL_S = 1e-6
"""A prediction sample or a truth record within this of t + H (s) is the one at t + H."""
MIN_STEP_M = 1e-9
"""Floor on the predicted mean's displacement over a sample (m) that gives its direction."""


@dataclasses.dataclass
class Samples:
    """Scored predictions: one row per (prediction, horizon). Errors are signed (m): along the
    path, across it (to the right), up; quantiles are the prediction's (m)."""

    horizon: list[float] = dataclasses.field(default_factory=list)
    group: list[str] = dataclasses.field(default_factory=list)
    """"<scenario>/<uid>/s<seed>": one UAV flight"""
    age: list[float] = dataclasses.field(default_factory=list)
    """time since the UAV's first truth record when the prediction was made (s)"""
    error: list[float] = dataclasses.field(default_factory=list)
    """3-D distance from the predicted mean (m)"""
    spread: list[float] = dataclasses.field(default_factory=list)
    """the 3-D radius spread_q (m)"""
    along: list[float] = dataclasses.field(default_factory=list)
    cross: list[float] = dataclasses.field(default_factory=list)
    up: list[float] = dataclasses.field(default_factory=list)
    along_q: list[float] = dataclasses.field(default_factory=list)
    cross_q: list[float] = dataclasses.field(default_factory=list)
    vert_q: list[float] = dataclasses.field(default_factory=list)
    along_pair_q: list[float] = dataclasses.field(default_factory=list)
    """each vehicle's share of a pair's along-track quantile (m)"""
    t0: list[float] = dataclasses.field(default_factory=list)
    """when the prediction was made (s)"""
    speed: list[float] = dataclasses.field(default_factory=list)
    """the predicted mean's ground speed at the horizon (m/s)"""

    def extend(self, other: "Samples") -> None:
        for f in dataclasses.fields(self):
            getattr(self, f.name).extend(getattr(other, f.name))

    def arrays(self):
        """(horizon, error, spread, group) as arrays (S,)."""
        return (np.asarray(self.horizon), np.asarray(self.error), np.asarray(self.spread),
                np.asarray(self.group))

    def direction(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(|error|, quantile) (S,) of one of DIRECTIONS (m)."""
        err, q = {"along": (self.along, self.along_q), "cross": (self.cross, self.cross_q),
                  "vert": (self.up, self.vert_q), "3d": (self.error, self.spread)}[name]
        return np.abs(np.asarray(err, dtype=float)), np.asarray(q, dtype=float)


@dataclasses.dataclass(frozen=True)
class Kept:
    """One prediction at the scored horizons: the rows of its (T,) arrays at each H (H,)."""

    uid: str
    t0: float
    horizons: np.ndarray
    mean: np.ndarray  # (H, 3)
    prev: np.ndarray  # (H, 3) the mean one sample earlier
    s_mean: np.ndarray
    spread_q: np.ndarray
    along_q: np.ndarray
    cross_q: np.ndarray
    vert_q: np.ndarray
    along_pair_q: np.ndarray
    speed: np.ndarray  # (H,) m/s

    @classmethod
    def of(cls, uid: str, t0: float, p: Prediction) -> "Kept | None":
        t_rel = p.t - t0
        idx = [int(np.argmin(np.abs(t_rel - hz))) for hz in HORIZONS_S]
        ok = [j for j, hz in zip(idx, HORIZONS_S) if abs(t_rel[j] - hz) <= SAMPLE_TOL_S and j > 0]
        if not ok:
            return None
        j = np.asarray(ok)
        speed = np.abs(p.s_mean[j] - p.s_mean[j - 1]) / (t_rel[j] - t_rel[j - 1])
        return cls(uid, t0, t_rel[j], p.mean[j], p.mean[j - 1], p.s_mean[j], p.spread_q[j],
                   p.along_q_m[j], p.cross_q_m[j], p.vert_q_m[j], p.along_pair_m[j], speed)


def fly_open(scenario: Scenario, seed: int, particles: int | None = None,
             gust: GustCalibration | None = None) -> tuple[list[Kept], dict]:
    """Fly one scenario with the planner off and keep its predictions (every period_s).

    Args:
        scenario: the scenario (its turbulence already set).
        seed: the run's seed; truth, GPS and particles derive from it as in the loop.
        particles: particles per UAV (default: the scenario's).
        gust: the gust factors of the filters' process noise (None: those fitted for the
            scenario's speed law).
    """
    n_particles = scenario.predictor.particles if particles is None else int(particles)
    pr = scenario.predictor
    fleet = Fleet(scenario, seed)
    tracker = FleetTracker(scenario, fleet, seed, n_particles, gust)
    kept: list[Kept] = []
    next_pred = 0.0
    while fleet.t_s < scenario.duration_s - TIME_TOL_S and not fleet.finished:
        t = fleet.t_s
        tracker.measure()
        if t >= next_pred - TIME_TOL_S:
            tracked = tracker.tracked()
            if tracked:
                tracker.catch_up(tracked)
                # only the scored horizons are predicted (ring_4_wide's own horizon is 60 s)
                preds = predict_horizon_batch([tracker.filters[i] for i in tracked], max(HORIZONS_S),
                                              pr.sample_s, [fleet.profiles[i] for i in tracked],
                                              n_keep=1, cache=tracker.propagators)
                kept.extend(k for k in (Kept.of(u, t, p) for u, p in zip(tracked, preds)) if k)
            next_pred += pr.period_s
        fleet.step()
    return kept, {uid: tr.arrays() for uid, tr in fleet.tracks.items()}


def fly_closed(scenario: Scenario, seed: int, particles: int | None = None
               ) -> tuple[list[Kept], dict, dict[str, np.ndarray]]:
    """Fly one scenario closed loop (the planner on) and keep the loop's own predictions; also
    the times (s) each UAV got a new profile."""
    kept: list[Kept] = []

    def observe(t: float, preds: dict[str, Prediction]) -> None:
        kept.extend(k for k in (Kept.of(u, t, p) for u, p in preds.items()) if k)

    out = simulate(scenario, seed, particles=particles, rrd=False, write=False, observe=observe)
    changes = {u.id: np.array([t for t, uid in out.log.profile_changes if uid == u.id])
               for u in scenario.uavs}
    return kept, out.tracks, changes


def score(scenario: Scenario, seed: int, kept: list[Kept], tracks: dict,
          changes: dict[str, np.ndarray] | None = None) -> Samples:
    """Score kept predictions against the truth tracks ({uid: TruthTrack.arrays()}); a
    prediction of a UAV that got a new profile at some t_c in [t0, t0 + H] (`changes`: the times
    per UAV, s) is not scored at H."""
    out = Samples()
    changes = changes or {}
    geoms = {u.id: path_geometry(u.waypoints_array) for u in scenario.uavs}
    for k in kept:
        tr = tracks[k.uid]
        if k.t0 - tr["t"][0] < WARMUP_S - TIME_TOL_S:
            continue
        ue, un = leg_normals([geoms[k.uid]], k.s_mean[:, None].astype(np.float32))
        replanned = changes.get(k.uid, np.empty(0))
        replanned = replanned[replanned >= k.t0 - TIME_TOL_S]
        for i, hz in enumerate(k.horizons):
            if replanned.size and replanned.min() <= k.t0 + hz + TIME_TOL_S:
                continue  # flying another plan by then
            at = int(np.searchsorted(tr["t"], k.t0 + hz - SAMPLE_TOL_S))
            if at >= tr["t"].shape[0] or abs(tr["t"][at] - (k.t0 + hz)) > SAMPLE_TOL_S:
                continue  # arrived (or the run ended) before t0 + H
            d = tr["pos"][at] - k.mean[i]
            out.horizon.append(float(round(hz, 6)))
            out.group.append(f"{scenario.name}/{k.uid}/s{seed}")
            out.age.append(k.t0 - tr["t"][0])
            out.error.append(float(np.linalg.norm(d)))
            out.spread.append(float(k.spread_q[i]))
            out.along.append(float(tr["s"][at] - k.s_mean[i]))
            out.cross.append(float(d[0] * un[i, 0] - d[1] * ue[i, 0]))
            out.up.append(float(d[2]))
            out.along_q.append(float(k.along_q[i]))
            out.cross_q.append(float(k.cross_q[i]))
            out.vert_q.append(float(k.vert_q[i]))
            out.along_pair_q.append(float(k.along_pair_q[i]))
            out.t0.append(float(k.t0))
            out.speed.append(float(k.speed[i]))
    return out


def fly(scenario: Scenario, seed: int, particles: int | None = None, duration_s: float | None = None,
        gust: GustCalibration | None = None, mode: str = "open") -> Samples:
    """Fly one scenario in `mode` ("open" or "closed") and score its predictions.

    duration_s: simulated time (default: the scenario's). The gust factors apply to the open
    mode only (the closed loop builds its filters with the fitted ones); None: those fitted
    for the scenario's speed law (`fitted_gust`).
    """
    if duration_s is not None:
        scenario = dataclasses.replace(scenario, duration_s=float(duration_s))
    if mode == "open":
        return score(scenario, seed, *fly_open(scenario, seed, particles, gust))
    if mode == "closed":
        return score(scenario, seed, *fly_closed(scenario, seed, particles))
    raise ValueError(f"mode must be one of {MODES}, got {mode!r}")


def summarise(samples: Samples, prefix: str = "") -> dict[str, dict[str, float]]:
    """Per horizon: n, and per direction the coverage, the p95 of the true |error| and the mean
    predicted quantile (m); the 3-D figures also under their old names (coverage,
    error_mean_m, error_p95_m, spread_q_mean_m). prefix: only the groups starting with it."""
    hz = np.asarray(samples.horizon)
    grp = np.asarray(samples.group).astype(str)
    keep = np.char.startswith(grp, prefix) if prefix else np.ones(hz.shape, bool)
    dirs = {d: samples.direction(d) for d in DIRECTIONS}
    res = {}
    for h in HORIZONS_S:
        sel = (hz == h) & keep
        if not sel.any():
            continue
        row: dict[str, float] = {"n": int(sel.sum())}
        for d, (err, q) in dirs.items():
            e, s = err[sel], q[sel]
            row[f"{d}_coverage"] = float(np.mean(e <= s))
            row[f"{d}_error_p95_m"] = float(np.quantile(e, 0.95))
            row[f"{d}_q_mean_m"] = float(s.mean())
        row["coverage"] = row["3d_coverage"]
        row["error_mean_m"] = float(dirs["3d"][0][sel].mean())
        row["error_p95_m"] = row["3d_error_p95_m"]
        row["spread_q_mean_m"] = row["3d_q_mean_m"]
        res[f"{h:g}"] = row
    return res


MIN_SPEED_MPS = 1.0
"""A prediction whose mean moves slower than this at the horizon (m/s) is left out of the pair
figures (an arrived UAV has no time error)."""


def pair_summary(samples: Samples) -> dict[str, dict[str, float]]:
    """Per horizon: the pair coverage of the module docstring over every ordered pair of UAVs of
    one flight predicted at the same time (n_pairs of them), each share's own coverage
    (share_coverage) and the correlation of the two errors over their shares (error_corr)."""
    hz = np.asarray(samples.horizon)
    run = np.array([g.rsplit("/", 2)[0] + "/" + g.rsplit("/", 1)[1] for g in samples.group], dtype=object)
    t0, v = np.asarray(samples.t0), np.asarray(samples.speed)
    along, q = np.asarray(samples.along, dtype=float), np.asarray(samples.along_pair_q, dtype=float)
    res = {}
    for h in HORIZONS_S:
        sel = np.flatnonzero((hz == h) & (v > MIN_SPEED_MPS) & (q > 0))
        if sel.size == 0:
            continue
        keys: dict[tuple, list[int]] = {}
        for i in sel.tolist():
            keys.setdefault((run[i], t0[i]), []).append(i)
        lag, lead, width, zi, zj = [], [], [], [], []
        for rows in keys.values():
            for i in rows:
                for j in rows:
                    if i != j:
                        a, b = q[i] / v[i], q[j] / v[j]
                        lag.append(-along[i] / v[i])
                        lead.append(along[j] / v[j])
                        width.append(np.sqrt(2.0 * (a * a + b * b)))
                        zi.append(along[i] / q[i])
                        zj.append(along[j] / q[j])
        if not lag:
            continue
        cover = np.asarray(lag) + np.asarray(lead) <= np.asarray(width)
        res[f"{h:g}"] = {"n_pairs": int(cover.size), "pair_coverage": float(cover.mean()),
                         "share_coverage": float(np.mean(np.abs(along[sel]) <= q[sel])),
                         "error_corr": float(np.corrcoef(zi, zj)[0, 1]) if len(zi) > 2 else float("nan")}
    return res


def print_pairs(res: dict[str, dict[str, float]]) -> None:
    print(f"{'H s':>4} {'pairs':>7} {'pair cov':>9} {'share cov':>10} {'corr':>6}")
    for h, r in res.items():
        print(f"{h:>4} {r['n_pairs']:>7} {r['pair_coverage']:>9.3f} {r['share_coverage']:>10.3f} {r['error_corr']:>6.2f}")


def cooperative_along_p95(samples: Samples, horizon: float) -> float | None:
    """The 95th percentile of the true |along-track error| (m) at one horizon over the flights of
    cooperative UAVs only (None without any): a non-cooperative aircraft flies no schedule of
    ours, so it measures neither speed law."""
    grp = np.asarray(samples.group).astype(str)
    coop = {}
    for g in set(grp.tolist()):
        name, uid, _ = g.split("/")
        coop[g] = load_scenario(name).uav(uid).cooperative
    sel = (np.asarray(samples.horizon) == horizon) & np.array([coop[g] for g in grp], dtype=bool)
    err, _ = samples.direction("along")
    return float(np.quantile(err[sel], 0.95)) if sel.any() else None


@dataclasses.dataclass(frozen=True)
class Job:
    """One flight of the benchmark."""

    scenario: str
    level: str
    mode: str
    tracking: str
    seed: int
    particles: int | None
    gust: GustCalibration | None
    """the filters' gust factors; None: those fitted for the flight's speed law"""
    gain_per_s: float | None = None
    max_correction_mps: float | None = None
    cross_track: str | None = None
    """predictor.cross_track for the flight ("gust" or "hold"); None: the scenario's own"""


def run_job(job: Job) -> Samples:
    sc = load_scenario(job.scenario)
    pl = dataclasses.replace(sc.planner, tracking=job.tracking)
    if job.gain_per_s is not None:
        pl = dataclasses.replace(pl, tracking_gain_per_s=job.gain_per_s)
    if job.max_correction_mps is not None:
        pl = dataclasses.replace(pl, tracking_max_correction_mps=job.max_correction_mps)
    pr = sc.predictor if job.cross_track is None else dataclasses.replace(sc.predictor, cross_track=job.cross_track)
    sc = dataclasses.replace(sc, environment=dataclasses.replace(sc.environment, turbulence=job.level),
                             planner=pl, predictor=pr)
    return fly(sc, job.seed, job.particles, gust=job.gust, mode=job.mode)


def run_all(jobs: list[Job], n_procs: int) -> list[Samples]:
    """The jobs' samples in order, on n_procs processes, with a progress line."""
    out: list[Samples] = []
    t0 = time.perf_counter()
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(n_procs) if n_procs > 1 else _Serial() as pool:
        for i, s in enumerate(pool.imap(run_job, jobs)):
            out.append(s)
            print(f"\r  {i + 1}/{len(jobs)} flights, {time.perf_counter() - t0:.0f} s",
                  end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    return out


class _Serial:
    """The Pool interface, in this process."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def imap(self, fn, items):
        return map(fn, items)


def print_table(title: str, res: dict[str, dict[str, float]]) -> None:
    print(f"\n{title}")
    print(f"{'H s':>4} {'n':>6} " + " ".join(f"{d + ' cov':>10} {'p95 m':>7} {'q m':>7}" for d in DIRECTIONS))
    for h, r in res.items():
        print(f"{h:>4} {r['n']:>6} " + " ".join(
            f"{r[d + '_coverage']:>10.3f} {r[d + '_error_p95_m']:>7.1f} {r[d + '_q_mean_m']:>7.1f}"
            for d in DIRECTIONS))


def parse(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", nargs="+", default=None)
    ap.add_argument("--levels", nargs="+", default=None, choices=LEVELS)
    ap.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    ap.add_argument("--seeds", nargs="+", type=int, default=None)
    ap.add_argument("--particles", type=int, default=None, help="per UAV (default: the scenario's)")
    ap.add_argument("--jobs", type=int, default=1, help="processes (default 1)")
    ap.add_argument("--quick", action="store_true", help="two never-fitted scenarios, 3 seeds, "
                    "moderate and severe")
    ap.add_argument("--fit", action="store_true", help="the fitting scenarios and seeds")
    ap.add_argument("--gain", type=float, default=None,
                    help="tracking_gain_per_s instead of the scenarios' (1/s)")
    ap.add_argument("--max-correction", type=float, default=None,
                    help="tracking_max_correction_mps instead of the scenarios' (m/s)")
    ap.add_argument("--factors", nargs=2, type=float, metavar=("SIGMA", "TAU"), default=None,
                    help="gust factors (open mode, both speed laws) instead of the fitted ones "
                    "(GustCalibration() under schedule tracking, SPEED_HOLD_GUST under speed hold)")
    ap.add_argument("--cross-factor", type=float, default=None, metavar="C",
                    help="the gust's cross-path std over its along-path std (open mode) instead "
                    "of the fitted factors' (1: isotropic)")
    ap.add_argument("--cross-track", choices=("gust", "hold"), default=None,
                    help="predictor.cross_track of every flight instead of the scenarios' own: "
                    "the particles' gust (the default) or the airframe's measured cross-track hold")
    args = ap.parse_args(argv)
    sc, seeds, levels = SCORE_SCENARIOS, SCORE_SEEDS, LEVELS
    if args.fit:
        sc, seeds = FIT_SCENARIOS, FIT_SEEDS
    if args.quick:
        sc, seeds, levels = QUICK_SCENARIOS, QUICK_SEEDS, ("moderate", "severe")
    args.scenarios = args.scenarios or list(sc)
    args.seeds = args.seeds if args.seeds is not None else list(seeds)
    args.levels = args.levels or list(levels)
    return args


def gust_factors(args: argparse.Namespace, tracking: str) -> GustCalibration:
    """The open mode's gust factors under speed law `tracking`: those fitted for it
    (`fitted_gust`) unless --factors / --cross-factor replace them."""
    gust = fitted_gust(tracking) if args.factors is None else GustCalibration(*args.factors)
    if args.cross_factor is not None:
        gust = dataclasses.replace(gust, cross_factor=args.cross_factor)
    return gust


def main(argv: list[str] | None = None) -> dict:
    args = parse(argv)
    combos = [(lv, m, "schedule") for lv in args.levels for m in args.modes]
    if "moderate" in args.levels and "open" in args.modes:
        combos.append(("moderate", "open", "speed"))
    gusts = {tr: gust_factors(args, tr) for tr in ("schedule", "speed")}
    jobs = [Job(name, lv, m, tr, seed, args.particles, gusts[tr], args.gain, args.max_correction, args.cross_track)
            for lv, m, tr in combos for name in args.scenarios for seed in args.seeds]
    print(f"{len(jobs)} flights: {', '.join(args.scenarios)}; seeds {args.seeds}; "
          f"levels {args.levels}; modes {args.modes}", file=sys.stderr)
    results = run_all(jobs, args.jobs)
    gust = gusts["schedule"]
    out: dict = {"scenarios": args.scenarios, "seeds": args.seeds, "particles": args.particles,
                 "gust_sigma_factor": gust.sigma_factor, "gust_tau_factor": gust.tau_factor,
                 "gust_cross_factor": gust.cross_factor,
                 "gust_speed_hold": dataclasses.asdict(gusts["speed"]),
                 "cross_track": args.cross_track or "scenario", "results": {}}
    covs, coop = [], {}
    for lv, m, tr in combos:
        s = Samples()
        for job, r in zip(jobs, results):
            if (job.level, job.mode, job.tracking) == (lv, m, tr):
                s.extend(r)
        coop[(lv, m, tr)] = cooperative_along_p95(s, 30.0) if s.horizon else None
        res = summarise(s)
        key = f"{lv}/{m}/{tr}"
        print_table(f"{key}: {len(set(s.group))} UAV flights", res)
        by_sc = {name: summarise(s, name + "/") for name in args.scenarios}
        pairs = pair_summary(s)
        print_pairs(pairs)
        out["results"][key] = {"horizons": res, "by_scenario": by_sc, "pairs": pairs}
        covs += [r[f"{d}_coverage"] for r in res.values() for d in DIRECTIONS]
        covs += [r["pair_coverage"] for r in pairs.values()]
    out["coverage95_min"] = min(covs)
    out["coverage95_max"] = max(covs)
    pick = lambda key, field: out["results"].get(key, {}).get("horizons", {}).get("30", {}).get(field)  # noqa: E731
    out["along95_30s_m"] = pick("moderate/open/schedule", "along_error_p95_m")
    out["along95_30s_m_speed"] = pick("moderate/open/speed", "along_error_p95_m")
    out["cross95_30s_m"] = pick("moderate/open/schedule", "cross_error_p95_m")
    out["along95_30s_m_coop"] = coop.get(("moderate", "open", "schedule"))
    out["along95_30s_m_speed_coop"] = coop.get(("moderate", "open", "speed"))
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
