"""The predicted 95 % radius against the JSBSim truth: a small version of benchmarks/calibration.py."""

from __future__ import annotations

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

SEEDS = (0, 1, 2, 3)
PARTICLES = 200


def effective_count(samples, horizon: float) -> float:
    """Independent predictions at one horizon (conservative): per UAV flight, the span of scored
    prediction times divided by the horizon, plus one.

    Predictions made less than H apart share most of the truth's flight between them, so their
    hits and misses are correlated; windows H apart share nothing of it (the truth's ground-speed
    deviation decorrelates within about 5 s, far less than H).
    """
    hz = np.asarray(samples.horizon)
    groups = np.asarray(samples.group)
    n = 0.0
    for g in set(samples.group):
        k = int(np.sum((hz == horizon) & (groups == g)))
        if k:
            n += (k - 1) * 1.0 / horizon + 1.0  # predictions are 1 s apart
    return n


@pytest.fixture(scope="module")
def ring4_moderate():
    sc = load_scenario("ring_4")  # moderate turbulence, calm mean wind, 4 UAVs at 25 m/s
    assert sc.environment.turbulence == "moderate"
    out = calibration.Samples()
    for seed in SEEDS:
        out.extend(calibration.fly(sc, seed, PARTICLES))
    return out


def test_predicted_95_radius_covers_the_truth(ring4_moderate):
    """Coverage of spread_q at 10, 20 and 30 s in ring_4, moderate turbulence, 4 seeds, 200 particles.

    Too narrow: the coverage of an honest 95 % radius estimated from n_eff independent windows
    is binomial with std sqrt(0.95 * 0.05 / n_eff); n_eff (`effective_count`) is about 96 at
    10 s and 32 at 30 s here (16 UAV flights of about 64 s), so the bound 0.95 - 3 std is about
    0.88 at 10 s and 0.84 at 30 s (a false failure about once in 700 per horizon). Measured
    with these seeds: calibrated 0.947 / 0.927 / 0.908; the uncalibrated Milspec gust (both
    factors 1) 0.861 at 10 s and the draft's gust-free `ProcessNoise.paper()` (its spread
    collapses to about 1 m in the calm mean wind) 0.00 both fail.

    Too wide: the truth's error is along-track and close to Gaussian, so for an honest radius
    r = 1.96 sigma the ratio error / r is |Z| / 1.96 with median 0.6745 / 1.96 = 0.344. The
    sample median over n_eff(10 s) windows has std 1 / (2 f sqrt(n_eff)) / 1.96, f = 0.636 the
    density of |Z| at its median (0.041 here). The median ratio, pooled over the three
    horizons (it is scale-free), must lie within 3 std of 0.344. Measured: 0.38 calibrated;
    0.185 with twice the gust sigma (coverage 1.000), which fails.
    """
    samples = ring4_moderate
    res = calibration.summarise(samples)
    hz, err, spr, _ = samples.arrays()
    for h in calibration.HORIZONS_S:
        r = res[f"{h:g}"]
        n_eff = effective_count(samples, h)
        assert n_eff >= 10, f"too few independent predictions at {h} s: {n_eff}"
        lower = 0.95 - 3.0 * math.sqrt(0.95 * 0.05 / n_eff)
        assert r["coverage"] >= lower, (h, r, lower)
    n10 = effective_count(samples, 10.0)
    sd = 1.0 / (2.0 * 0.636 * math.sqrt(n10)) / 1.96
    ratio = float(np.median(err / spr))
    assert abs(ratio - 0.6745 / 1.96) <= 3.0 * sd, (ratio, sd)


def test_errors_grow_with_the_horizon_and_stay_along_track(ring4_moderate):
    """The truth leaves the prediction along its path, not across it (guidance corrects the
    cross-track error in both), and the error grows with the horizon."""
    samples = ring4_moderate
    res = calibration.summarise(samples)
    e = [res[f"{h:g}"]["error_mean_m"] for h in calibration.HORIZONS_S]
    assert e[0] < e[1] < e[2]
    hz = np.asarray(samples.horizon)
    sel = hz == 30.0
    along = np.std(np.asarray(samples.along)[sel])
    cross = np.std(np.asarray(samples.cross)[sel])
    assert cross < 0.25 * along, (along, cross)
