"""The predicted 95 % radius against the JSBSim truth: a small version of benchmarks/calibration.py."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from testbed.scenario import load_scenario

_SPEC = importlib.util.spec_from_file_location(
    "calibration_bench", Path(__file__).resolve().parents[1] / "benchmarks" / "calibration.py")
calibration = importlib.util.module_from_spec(_SPEC)
sys.modules[_SPEC.name] = calibration  # dataclasses look their module up there
_SPEC.loader.exec_module(calibration)

SCENARIO = "ring_4_wide"  # the 1500 m ring the factors were fitted on (ring_4 is now 800 m)
SEEDS = (0, 1)
PARTICLES = 1000  # the loop's count: with 200 the filter's wind samples are less diverse and
                  # the radius comes out a little narrower than the one calibrated


def effective_count(samples, horizon: float) -> float:
    """Independent predictions at one horizon (an upper bound): per UAV flight, the span of
    scored prediction times divided by the horizon, plus one.

    Predictions made less than H apart share most of the truth's flight between them, so their
    hits and misses are correlated; windows H apart share none of it (the fast part of the
    truth's ground-speed deviation decorrelates within about 5 s). Slower parts (a flight's own
    mean offset) correlate them further, which `coverage_se` accounts for.
    """
    hz = np.asarray(samples.horizon)
    groups = np.asarray(samples.group)
    n = 0.0
    for g in set(samples.group):
        k = int(np.sum((hz == horizon) & (groups == g)))
        if k:
            n += (k - 1) * 1.0 / horizon + 1.0  # predictions are 1 s apart
    return n


def coverage_se(samples, horizon: float, p: float = 0.95, direction: str = "3d") -> float:
    """Standard error of the coverage at one horizon: the larger of the binomial std of p over
    `effective_count` windows and the cluster-robust std over UAV flights (each flight's hits
    minus coverage times its count; flights are independent: every UAV has its own turbulence
    stream, every seed its own run), which includes any correlation within a flight."""
    hz, grp = np.asarray(samples.horizon), np.asarray(samples.group)
    err, spr = samples.direction(direction)
    sel = hz == horizon
    cov = float(np.mean(err[sel] <= spr[sel]))
    resid, total = [], 0
    for g in set(grp[sel].tolist()):
        m = sel & (grp == g)
        k = int(np.sum(err[m] <= spr[m]))
        n = int(m.sum())
        resid.append(k - cov * n)
        total += n
    f = len(resid)
    cluster = math.sqrt(f / (f - 1) * float(np.sum(np.square(resid)))) / total
    return max(math.sqrt(p * (1 - p) / effective_count(samples, horizon)), cluster)


def fly_seeds(sc):
    """The scored predictions of `sc` flown (open mode) with each of SEEDS."""
    out = calibration.Samples()
    for seed in SEEDS:
        out.extend(calibration.fly(sc, seed))
    return out


@pytest.fixture(scope="module")
def flights():
    sc = load_scenario(SCENARIO)  # moderate turbulence, calm mean wind, 4 UAVs at 25 m/s
    assert sc.environment.turbulence == "moderate"
    return fly_seeds(sc)


@pytest.fixture(scope="module")
def hold_flights():
    """The same flights with the airframes' cross-track hold (`predictor.cross_track = "hold"`)."""
    sc = load_scenario(SCENARIO)
    return fly_seeds(dataclasses.replace(sc, predictor=dataclasses.replace(sc.predictor, cross_track="hold")))


def test_predicted_95_radius_covers_the_truth(flights):
    """Coverage of spread_q at 10, 20 and 30 s: ring_4_wide, moderate turbulence, 2 seeds, 1000 particles.

    Too narrow: the coverage of an honest 95 % radius must not fall more than 3 standard errors
    below 0.95 (a false failure about once in 700 per horizon). The standard error
    (`coverage_se`) is the larger of the binomial one over the independent windows (about 94
    at 10 s and 31 at 30 s here: 8 UAV flights of about 110 s scored) and the cluster-robust
    one over the 8 flights; the bounds come out at 0.88 (10 s), 0.86 (20 s) and 0.83 (30 s).
    Measured with these seeds under schedule tracking and the factors (1.6, 0.28): 0.961 /
    0.957 / 0.967 (`python benchmarks/calibration.py --scenarios ring_4_wide --seeds 0 1 --levels
    moderate --modes open`). Under speed hold with the first factors (1.2, 0.5): 0.944 / 0.944 /
    0.953; the draft's gust-free `ProcessNoise.paper()` (its spread collapses to about 1 m in
    the calm mean wind) covered below 0.01 and failed; the uncalibrated Milspec gust (factors 1:
    0.870 / 0.905 / 0.946) failed only just, at 10 s: telling such calibrations apart is the
    benchmark's job.

    Too wide (one-sided, the narrow side is the coverage check): the truth's error is
    along-track and close to Gaussian, so for an honest radius r = 1.96 sigma the ratio
    error / r is |Z| / 1.96 with median 0.6745 / 1.96 = 0.344. The sample median over n_eff
    independent values has std 1 / (2 f sqrt(n_eff)) / 1.96, f = 0.636 the density of |Z| at
    its median; with n_eff the 10 s count (the ratio is scale-free, pooled over the horizons)
    that is 0.041, and the median must be at least 0.344 - 3 std = 0.22. Measured under speed
    hold with the first factors: 0.354; 0.179 with twice the gust sigma (coverage 1.000), which
    fails.
    """
    samples = flights
    res = calibration.summarise(samples)
    hz, err, spr, _ = samples.arrays()
    for h in calibration.HORIZONS_S:
        r = res[f"{h:g}"]
        se = coverage_se(samples, h)
        assert se <= 0.04, f"too few independent predictions at {h} s: se {se:.3f}"
        assert r["coverage"] >= 0.95 - 3.0 * se, (h, r, se)
    n10 = effective_count(samples, 10.0)
    sd = 1.0 / (2.0 * 0.636 * math.sqrt(n10)) / 1.96
    ratio = float(np.median(err / spr))
    assert ratio >= 0.6745 / 1.96 - 3.0 * sd, (ratio, sd)


def _cross_coverage_holds(samples) -> None:
    hz = np.asarray(samples.horizon)
    err, q = samples.direction("cross")
    for h in calibration.HORIZONS_S:
        sel = hz == h
        se = coverage_se(samples, h, direction="cross")
        assert float(np.mean(err[sel] <= q[sel])) >= 0.95 - 3.0 * se, (h, se)


def test_cross_track_quantile_covers_the_truth(flights):
    """The default cross-track 95 % quantile (`Prediction.cross_q_m`, the particles' isotropic
    gust), same flights and bound as the 3-D radius above: coverage at least 0.95 - 3 standard
    errors at each horizon. This is the side that costs separation (the detector's neighbourhood
    is the spread across the path): a gust scaled by 0.3 across the path covered 0.73-0.76 here
    and failed. The default covers 1.000 at every horizon, wider than the truth needs (median
    |cross error| / cross_q 0.181 against 0.344 for an honest Gaussian quantile): the calibrated
    one is the hold's, below."""
    _cross_coverage_holds(flights)


def test_the_cross_track_hold_gives_an_honest_cross_track_quantile(hold_flights):
    """With the airframes' cross-track hold (`predictor.cross_track = "hold"`), both sides.

    Too narrow: coverage at least 0.95 - 3 standard errors at each horizon, as above. Without the
    hold and with no gust across the heading the quantile covers 0.15-0.17 here and fails.

    Too wide: the median of |cross error| / cross_q at least 0.344 - 3 std (0.22 here), as for
    the 3-D radius. The default isotropic gust gives a median of 0.181 on these flights and
    fails. Measured with the hold: coverage 0.994 / 0.995 / 0.990, median 0.269."""
    _cross_coverage_holds(hold_flights)
    hz = np.asarray(hold_flights.horizon)
    err, q = hold_flights.direction("cross")
    sd = 1.0 / (2.0 * 0.636 * math.sqrt(effective_count(hold_flights, 10.0))) / 1.96
    ratio = float(np.median(err / q))
    assert hz.size and ratio >= 0.6745 / 1.96 - 3.0 * sd, (ratio, sd)


def test_the_pairs_joint_buffer_covers_the_flown_pairs(flights):
    """The detector's time windows keep a pair's order when the first UAV's lag plus the second's
    lead (in time) stays within the pair's joint buffer, sqrt(2 (a^2 + b^2)) of the two UAVs'
    shares (`Prediction.along_pair_m`, plan/windows.py). Over every ordered pair of UAVs of these
    flights predicted at the same time (`calibration.pair_summary`), that holds at least 0.95 - 3
    standard errors of the along-track coverage at each horizon (a pair's hits are no more
    independent than its two UAVs' ones); and each share alone covers less than the 95 %
    quantile does (it is the smaller, 0.755 order statistic). Measured: 0.971 / 0.962 / 0.969 at
    10 / 20 / 30 s (2000-2500 pairs), bounds 0.882 / 0.854 / 0.832. The test is coarse (two
    seeds): shares at the |along| order statistic 0.5 instead of 0.755 cover 0.873 / 0.879 /
    0.884 and fail at 10 s only; benchmarks/calibration.py measures it on held-out flights."""
    samples = flights
    pairs = calibration.pair_summary(samples)
    hz = np.asarray(samples.horizon)
    err, q95 = samples.direction("along")
    for h in calibration.HORIZONS_S:
        r = pairs[f"{h:g}"]
        se = coverage_se(samples, h, direction="along")
        assert r["n_pairs"] > 100
        assert r["pair_coverage"] >= 0.95 - 3.0 * se, (h, r, se)
        assert r["share_coverage"] < float(np.mean(err[hz == h] <= q95[hz == h])), (h, r)


@pytest.fixture(scope="module")
def speed_hold_flights():
    """The same flights as `flights` under the draft's speed hold."""
    sc = load_scenario(SCENARIO)
    return fly_seeds(dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, tracking="speed")))


def test_errors_grow_under_speed_hold_stay_along_track_and_schedule_tracking_bounds_them(
        flights, speed_hold_flights):
    """Speed hold (the draft): the truth leaves the prediction along its path, not across it
    (guidance corrects the cross-track error in both), and the error grows with the horizon.
    Schedule tracking (ring_4_wide's default): the law pulls the truth back to its plan, so the error
    30 s ahead is well under the speed-hold one (measured 12 m against 37 m mean)."""
    assert load_scenario(SCENARIO).planner.tracking == "schedule"
    hold = calibration.summarise(speed_hold_flights)
    e = [hold[f"{h:g}"]["error_mean_m"] for h in calibration.HORIZONS_S]
    assert e[0] < e[1] < e[2]
    hz = np.asarray(speed_hold_flights.horizon)
    sel = hz == 30.0
    along = np.std(np.asarray(speed_hold_flights.along)[sel])
    cross = np.std(np.asarray(speed_hold_flights.cross)[sel])
    assert cross < 0.25 * along, (along, cross)
    tracked = calibration.summarise(flights)
    assert tracked["30"]["error_mean_m"] < 0.5 * hold["30"]["error_mean_m"], (tracked["30"], hold["30"])


def test_gust_factors_reach_the_filters_as_a_parameter():
    """`--factors` travels as a GustCalibration through FleetTracker to each filter's noise;
    nothing module-level changes."""

    from testbed.predict.model import GustCalibration, ProcessNoise, load_params
    from testbed.resources import aircraft_dir
    from testbed.run.tracking import FleetTracker
    from testbed.sim.fleet import Fleet

    sc = load_scenario("crossing_two")
    sc = dataclasses.replace(sc, environment=dataclasses.replace(sc.environment, turbulence="light"))
    milspec = GustCalibration(1.0, 1.0)
    for gust in (milspec, GustCalibration()):
        tracker = FleetTracker(sc, Fleet(sc, 0), 0, 50, gust)
        assert tracker.measure()
        for uid, f in tracker.filters.items():
            u = sc.uav(uid)
            params = load_params(aircraft_dir() / u.aircraft)
            assert params.alt_hold_s > 0 and params.cross_hold_m > 0
            assert f.noise == ProcessNoise.for_turbulence("light", u.altitude_m, u.nominal_speed_mps,
                                                          gust, alt_hold_s=params.alt_hold_s)
    # predictor.cross_track = "hold": the airframe's hold, and no gust across the heading
    held = dataclasses.replace(sc, predictor=dataclasses.replace(sc.predictor, cross_track="hold"))
    tracker = FleetTracker(held, Fleet(held, 0), 0, 50, GustCalibration())
    assert tracker.measure()
    for uid, f in tracker.filters.items():
        u = held.uav(uid)
        params = load_params(aircraft_dir() / u.aircraft)
        assert f.noise == ProcessNoise.for_turbulence("light", u.altitude_m, u.nominal_speed_mps,
                                                      GustCalibration(cross_factor=0.0),
                                                      alt_hold_s=params.alt_hold_s,
                                                      cross_hold_m=params.cross_hold_m)
        assert f.noise.cross_sigma_m2ps > 0 and f.noise.gust_cross_factor == 0.0
    assert ProcessNoise.for_turbulence("light") != ProcessNoise.for_turbulence("light", gust=milspec)


def test_a_uav_under_speed_hold_gets_the_speed_hold_gust_factors():
    """The filters' default gust factors follow the scenario's speed law (`fitted_gust`): a
    schedule-tracking UAV the default GustCalibration(), one that holds its speed (the draft's
    law) SPEED_HOLD_GUST, fitted under speed hold alone; factors given explicitly win."""
    from testbed.predict.model import SPEED_HOLD_GUST, GustCalibration, ProcessNoise, fitted_gust, load_params
    from testbed.resources import aircraft_dir
    from testbed.run.tracking import FleetTracker
    from testbed.sim.fleet import Fleet

    assert SPEED_HOLD_GUST != GustCalibration()
    with pytest.raises(ValueError, match="tracking"):
        fitted_gust("hold")
    sc = load_scenario("crossing_two")
    speed = dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, tracking="speed"))
    for scenario, given, expected in ((sc, None, GustCalibration()), (speed, None, SPEED_HOLD_GUST),
                                      (speed, GustCalibration(), GustCalibration())):
        tracker = FleetTracker(scenario, Fleet(scenario, 0), 0, 50, given)
        assert tracker.measure()
        for uid, f in tracker.filters.items():
            u = scenario.uav(uid)
            params = load_params(aircraft_dir() / u.aircraft)
            assert f.noise == ProcessNoise.for_turbulence(scenario.environment.turbulence, u.altitude_m,
                                                          u.nominal_speed_mps, expected,
                                                          alt_hold_s=params.alt_hold_s)
