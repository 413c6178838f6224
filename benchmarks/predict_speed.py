"""Speed of the particle predictor: 10 UAVs x 1000 particles x 30 s horizon.

Compares `predict_horizon_batch` (all vehicles in one float32 array, exact lag steps, the
compiled engine) with the same prediction by the numpy reference engine (measured alternately
with it, A B A B, so that both see the same load: `reference_ratio` = the reference's median over
the compiled one's) and with a plain float64 numpy loop at 0.1 s steps (Euler, the shared `guide`
on the stacked paths, fresh gust noise every step). Prints a table and, as its last line, a JSON
object with predict_ms (median over repeated predictions of all vehicles), reference_ms,
reference_ratio, naive_ms and speedup.

`--tracking schedule` runs the fast predictor's particles under the schedule-tracking law
(gain TRACKING_GAINS, acceleration limit MAX_ACCEL_MPS2, each UAV's schedule issued at t = 0 at
the start of its path); the naive loop always holds the profile's speed.

    python benchmarks/predict_speed.py [--repeats 30] [--dt 0.5] [--tracking speed|schedule]
"""

from __future__ import annotations

import argparse
import json
import math
import time

import testbed  # noqa: F401  (before numpy: it sets numpy's CPU features, testbed/numerics.py)
import numpy as np

from testbed.guidance import guide, path_geometry, stack_paths
from testbed.predict.filter import ParticleFilter, predict_horizon_batch
from testbed.predict.model import ModelParams, ProcessNoise
from testbed.predict.propagate import PropagatorCache
from testbed.profile import SpeedProfile
from testbed.schedule_tracking import PlannedSchedule, TrackingGains

N_UAV = 10
N_PART = 1000
HORIZON_S = 30.0
WIND = (1.0, 1.0)
TRACKING_GAINS = TrackingGains(gain_per_s=0.15, max_correction_mps=3.0)
"""The schedule law's gains of `--tracking schedule` (the scenario defaults)."""
MAX_ACCEL_MPS2 = 2.0


def fleet(dt_model: float, seed: int = 0, tracking: str = "speed") -> list[ParticleFilter]:
    """Ten UAVs on a 600 m ring converging on its centre, each with a dog-leg and a climb;
    every other one flies a non-constant speed profile (a planner's slow-down). tracking:
    "speed" (speed hold) or "schedule" (the schedule law, schedules issued at t = 0)."""
    out = []
    for i in range(N_UAV):
        a = 2 * math.pi * i / N_UAV
        start = np.array([-600 * math.sin(a), -600 * math.cos(a), 100.0])
        mid = np.array([40.0 * math.cos(a), -40.0 * math.sin(a), 100.0 + 2 * i])
        end = np.array([600 * math.sin(a), 600 * math.cos(a), 110.0])
        geom = path_geometry(np.array([start, mid, end]))
        if i % 2:
            prof = SpeedProfile(np.array([0.0, 300.0, 500.0, 900.0]),
                                np.array([22.0, 17.0, 17.0, 25.0]))
        else:
            prof = SpeedProfile.constant(20.0)
        law = {}
        if tracking == "schedule":
            law = dict(tracking=TRACKING_GAINS, max_accel_mps2=MAX_ACCEL_MPS2,
                       schedule=PlannedSchedule.issue(prof, 0.0, 0.0, float(np.dot(WIND, geom.unit_h[0]))))
        f = ParticleFilter(geom, np.random.default_rng([seed, i]), n_particles=N_PART,
                           noise=ProcessNoise.for_turbulence("moderate"), v_min=15.0,
                           v_max=35.0, wind_mean=WIND, profile=prof, dt_model=dt_model,
                           vehicle=f"UAV{i + 1}", **law)
        d = (mid - start) / np.linalg.norm(mid - start)
        f.initialize(start, 20.0 * d + np.array([*WIND, 0.0]))
        out.append(f)
    # a few filter cycles so that the sets are resampled, realistic ones
    rng = np.random.default_rng(99)
    for _ in range(3):
        for f in out:
            f.predict(1.0)
            f.update(f.mean() + rng.normal(0, 2.0, 3), None)
    return out


def naive_predict(filters: list[ParticleFilter], rng: np.random.Generator, dt: float = 0.1,
                  horizon_s: float = HORIZON_S) -> np.ndarray:
    """The straightforward version: float64, Euler at dt, guide() every step, per-step noise.

    Returns the (T, N, 3) positions sampled every second.
    """
    p = ModelParams()
    geom, first = stack_paths([f.geom for f in filters])
    st = [f.state for f in filters]
    cat = lambda name: np.concatenate([getattr(s, name) for s in st]).astype(float)  # noqa: E731
    e, n, u, climb, psi, v = (cat(k) for k in ("east", "north", "up", "climb", "psi", "v"))
    we, wn, ge, gn = (cat(k) for k in ("wind_e", "wind_n", "gust_e", "gust_n"))
    counts = [f.m for f in filters]
    leg = np.concatenate([s.leg + f0 for s, f0 in zip(st, first)])
    profiles = [f.profile for f in filters]
    bounds = np.cumsum([0] + counts)
    wind_est = np.repeat(np.array([f.particle_vehicle.wind_estimate for f in filters]), counts, axis=0)
    v_min = np.repeat([f.v_min for f in filters], counts)
    v_max = np.repeat([f.v_max for f in filters], counts)
    noise = filters[0].noise
    phi = math.exp(-dt / noise.gust_tau)
    q = noise.gust_sigma * math.sqrt(1 - phi * phi)
    steps = int(round(horizon_s / dt))
    every = int(round(1.0 / dt))
    out = []
    for k in range(steps + 1):
        if k % every == 0:
            out.append(np.stack([e, n, u], axis=1))
        if k == steps:
            break
        cmd = guide(geom, np.stack([e, n, u], axis=1), leg, v, wind_est)
        leg = cmd.leg
        v_c = np.empty_like(v)
        for i, prof in enumerate(profiles):
            sl = slice(bounds[i], bounds[i + 1])
            v_c[sl] = prof.speed_at(cmd.s[sl])
        v_c = np.clip(v_c, v_min, v_max)
        err = (cmd.heading - psi + np.pi) % (2 * np.pi) - np.pi
        dpsi = np.clip(p.a_psi * err, -p.turn_rate_max, p.turn_rate_max)
        dv = p.a_v * (v_c - v)
        dclimb = -p.a_hdot * climb + p.a_h * (cmd.altitude - u)
        ge = phi * ge + q * rng.standard_normal(e.shape)
        gn = phi * gn + q * rng.standard_normal(e.shape)
        e = e + dt * (v * np.sin(psi) + we + ge)
        n = n + dt * (v * np.cos(psi) + wn + gn)
        u = u + dt * climb
        psi = psi + dt * dpsi
        v = v + dt * dv
        climb = climb + dt * dclimb
    return np.array(out)


def timed(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def timed_ab(fn_a, fn_b, repeats: int) -> tuple[list[float], list[float]]:
    """Wall times (ms) of fn_a and fn_b called alternately, repeats times each."""
    out_a, out_b = [], []
    for _ in range(repeats):
        out_a += timed(fn_a, 1)
        out_b += timed(fn_b, 1)
    return out_a, out_b


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--naive-repeats", type=int, default=3)
    ap.add_argument("--dt", type=float, default=0.5, help="model step of the fast predictor (s)")
    ap.add_argument("--tracking", choices=("speed", "schedule"), default="speed",
                    help="the fast predictor's speed law (the naive loop holds the speed)")
    args = ap.parse_args()

    rows = []
    cache = PropagatorCache()  # as a run's FleetTracker.propagators
    ref_cache = PropagatorCache(engine="numpy")
    fast = fleet(args.dt, tracking=args.tracking)
    predict_horizon_batch(fast, cache=cache)  # warm-up (and the kernel's compilation or load)
    predict_horizon_batch(fast, cache=ref_cache)
    t_fast, t_ref = timed_ab(lambda: predict_horizon_batch(fast, cache=cache),
                             lambda: predict_horizon_batch(fast, cache=ref_cache), args.repeats)
    rows.append((f"batched float32, exact steps of {args.dt:g} s (compiled)", t_fast))
    rows.append(("the same, numpy reference engine (A B A B)", t_ref))
    coarse = fleet(1.0, tracking=args.tracking)
    t_coarse = timed(lambda: predict_horizon_batch(coarse, cache=cache), max(5, args.repeats // 3))
    rows.append(("batched float32, exact steps of 1 s", t_coarse))
    one = fleet(args.dt, tracking=args.tracking)
    t_loop = timed(lambda: [f.predict_horizon() for f in one], max(3, args.repeats // 5))
    rows.append((f"one vehicle at a time ({args.dt:g} s)", t_loop))
    naive = fleet(args.dt)
    rng = np.random.default_rng(5)
    t_naive = timed(lambda: naive_predict(naive, rng), args.naive_repeats)
    rows.append(("naive float64 loop, Euler 0.1 s, per-step noise", t_naive))

    print(f"{N_UAV} UAVs x {N_PART} particles x {HORIZON_S:g} s horizon, sampled every 1 s, "
          f"{args.tracking} tracking")
    print(f"{'method':52s} {'median ms':>10s} {'min ms':>8s} {'runs':>5s}")
    for name, ts in rows:
        print(f"{name:52s} {np.median(ts):10.1f} {np.min(ts):8.1f} {len(ts):5d}")
    predict_ms = float(np.median(t_fast))
    ref_ms = float(np.median(t_ref))
    naive_ms = float(np.median(t_naive))
    print(json.dumps({"predict_ms": round(predict_ms, 2), "reference_ms": round(ref_ms, 2),
                      "reference_ratio": round(ref_ms / predict_ms, 2), "naive_ms": round(naive_ms, 2),
                      "speedup": round(naive_ms / predict_ms, 2),
                      "predict_min_ms": round(float(np.min(t_fast)), 2),
                      "predict_1s_ms": round(float(np.median(t_coarse)), 2),
                      "dt_model_s": args.dt, "tracking": args.tracking, "uavs": N_UAV, "particles": N_PART,
                      "horizon_s": HORIZON_S}))


if __name__ == "__main__":
    main()
