"""What the predictor hands on: `Prediction`, one vehicle's particle set propagated to the
horizon, and the statistics that summarise a propagated set (`set_statistics`).

The set is unweighted (the prediction resamples a weighted set first), so its mean is the plain
mean. Spreads are order statistics of the particles' deviations from the mean: the 3-D distance
(the draft's isotropic radius), and the along-track, cross-track and vertical deviations
(`direction_quantiles`), so that a detector can use time windows along the path instead of
spheres. The along-track spread comes at two orders: the `quantile` one (`along_q_m`, what
the calibration scores) and each vehicle's share of a pair's joint quantile (`along_pair_m`,
`pair_share_quantile`), which the detector widens time windows by (plan/windows.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist
from typing import NamedTuple

import numpy as np

from testbed.contracts import Trajectory
from testbed.guidance import PathGeometry
from testbed.predict import order_stats

PATH_END_TOL_M = 1e-6
"""An along-path query further than this beyond the path's end has no arrival time (m)."""
ARRIVED_TOL_M = 0.01
"""A particle within this of its path's end (m) has arrived."""


@dataclass(frozen=True)
class Prediction:
    """One vehicle's particle set propagated to the horizon without measurements.

    Attributes:
        vehicle: the UAV id.
        t: (T,) absolute sample times (s), t[0] = the time of the prediction.
        mean: (T, 3) mean ENU position (m).
        particles: (T, m, 3) float32 subsample of the particles (every `stride`-th one).
        stride: the subsampling stride.
        spread_max: (T,) greatest distance of a particle from the mean (m).
        spread_q: (T,) the `quantile` order statistic of that distance (m).
        along_q_m, cross_q_m, vert_q_m: (T,) the `quantile` order statistics (m) of the
            particles' deviation from the mean by direction: along the path |s - s_mean|; across
            it, |the horizontal offset from the mean position normal to the leg at s_mean|;
            vertically |up - mean up| (`direction_quantiles`), combined by
            `predict_horizon_batch` with the altitude-hold error the model leaves out
            (`ProcessNoise.alt_sigma_m`).
        quantile: the quantile used for spread_q and the directional spreads (e.g. 0.95).
        s_mean: (T,) mean along-path distance (m).
        s_particles: (T, M) float32 along-path distance of every particle (m), non-decreasing.
        path_m: total length of the vehicle's path (m).
        along_pair_m: (T,) the order statistic of |s - s_mean| at pair_share_quantile(quantile)
            (m): this vehicle's share of a pair's joint along-track quantile (plan/windows.py).
    """

    vehicle: str
    t: np.ndarray
    mean: np.ndarray
    particles: np.ndarray
    stride: int
    spread_max: np.ndarray
    spread_q: np.ndarray
    along_q_m: np.ndarray
    cross_q_m: np.ndarray
    vert_q_m: np.ndarray
    quantile: float
    s_mean: np.ndarray
    s_particles: np.ndarray
    path_m: float
    along_pair_m: np.ndarray

    @property
    def sigma_max(self) -> float:
        """The draft's sigma_max,i: greatest particle distance from the mean over the horizon (m)."""
        return float(self.spread_max.max())

    @property
    def arrived_fraction(self) -> np.ndarray:
        """(T,) fraction of the particles that have reached the path's end (within ARRIVED_TOL_M)."""
        return np.mean(self.s_particles >= self.path_m - ARRIVED_TOL_M, axis=1)

    def arrival_times(self, s_query: float) -> np.ndarray:
        """(M,) each particle's time of reaching along-path distance s_query (s).

        Linear between samples; t[0] for a particle already past s_query; beyond the horizon
        extrapolated with the particle's last along-path speed (inf if it has stopped); NaN for
        every particle when s_query lies beyond the path's end.
        """
        s = self.s_particles
        m = s.shape[1]
        if s_query > self.path_m + PATH_END_TOL_M:
            return np.full(m, np.nan)
        k = np.sum(s < s_query, axis=0)
        out = np.empty(m)
        t = self.t
        out[k == 0] = t[0]
        inside = (k > 0) & (k < s.shape[0])
        if inside.any():
            cols = np.nonzero(inside)[0]
            kk = k[cols]
            s0 = s[kk - 1, cols].astype(float)
            s1 = s[kk, cols].astype(float)
            out[cols] = t[kk - 1] + (s_query - s0) / (s1 - s0) * (t[kk] - t[kk - 1])
        late = k == s.shape[0]
        if late.any():
            if s.shape[0] < 2:
                out[late] = np.inf
            else:
                rate = (s[-1, late].astype(float) - s[-2, late]) / (t[-1] - t[-2])
                with np.errstate(divide="ignore"):
                    out[late] = np.where(rate > 0, t[-1] + (s_query - s[-1, late]) / rate, np.inf)
        return out

    def arrival_stats(self, s_query) -> tuple[np.ndarray, np.ndarray]:
        """Mean and std (s) of the particles' arrival times at along-path positions s_query.

        These are mu and sigma of the planner's eq. 10. s_query: scalar or (Q,); returns two
        arrays of its shape. Particles that never arrive (stopped) are left out; NaN when none
        arrives.
        """
        q = np.atleast_1d(np.asarray(s_query, dtype=float))
        mu = np.full(q.shape, np.nan)
        sd = np.full(q.shape, np.nan)
        for i, sq in enumerate(q):
            at = self.arrival_times(float(sq))
            at = at[np.isfinite(at)]
            if at.size:
                mu[i] = at.mean()
                sd[i] = at.std()
        if np.ndim(s_query) == 0:
            return mu[0], sd[0]
        return mu, sd

    def to_trajectory(self, vehicle: str | None = None, v_min: float = 15.0,
                      v_max: float = 40.0, cooperative: bool = True,
                      mode: str = "time") -> Trajectory:
        """The detector's input.

        mode "time" (the default): spread_m is the spread across the path, the hypotenuse of the
        cross-track and vertical quantiles (conservative for the quantile of their radius), and
        along_m the vehicle's share of a pair's along-track quantile (along_pair_m), which the
        detector turns into time windows;
        "encounter": spread_m is the per-time 3-D quantile spread; "paper": the draft's single
        value per iteration, sigma_max over the horizon, repeated.
        """
        along = None
        if mode == "time":
            spread = np.hypot(self.cross_q_m, self.vert_q_m).astype(float)
            along = self.along_pair_m.astype(float)
        elif mode == "encounter":
            spread = self.spread_q.astype(float)
        elif mode == "paper":
            spread = np.full(self.t.shape, self.sigma_max)
        else:
            raise ValueError(f"mode must be 'time', 'encounter' or 'paper', got {mode!r}")
        return Trajectory(vehicle=vehicle if vehicle is not None else self.vehicle,
                          t=self.t.copy(), pos=self.mean.copy(),
                          s=np.maximum.accumulate(self.s_mean), spread_m=spread,
                          v_min=float(v_min), v_max=float(v_max), cooperative=cooperative, along_m=along)


class SetStatistics(NamedTuple):
    """Statistics of V particle sets of M particles over T samples (`set_statistics`).

    Attributes:
        mean: (T, V, 3) mean ENU position (m).
        spread_max, spread_q: (T, V) greatest and `quantile` order statistic of the 3-D
            distance from the mean (m).
        along_q, cross_q, vert_q: (T, V) the directional spreads (m), `direction_quantiles`.
        along_pair: (T, V) the along-track spread at pair_share_quantile(quantile) (m).
        s_mean: (T, V) mean along-path distance (m).
        particles: (T, V, m, 3) float32 subsample of the positions (every `stride`-th).
        s: (T, V, M) float32 along-path distances (m), the input.
        stride: the subsampling stride.
    """

    mean: np.ndarray
    spread_max: np.ndarray
    spread_q: np.ndarray
    along_q: np.ndarray
    cross_q: np.ndarray
    vert_q: np.ndarray
    along_pair: np.ndarray
    s_mean: np.ndarray
    particles: np.ndarray
    s: np.ndarray
    stride: int

    def vehicle(self, i: int) -> "SetStatistics":
        """The statistics of set i alone, without the V axis ((T, ...) arrays)."""
        return SetStatistics(*(x[:, i] for x in self[:-1]), self.stride)


def pair_share_quantile(quantile: float) -> float:
    """The order of |along deviation| that is one vehicle's share of a pair's joint quantile.

    Two vehicles' along-track errors X_a, X_b (independent, Gaussian, std sigma_a, sigma_b) keep
    an order whenever the leader's lag plus the follower's lead stays below the pair's buffer;
    that sum is exceeded with probability 1 - quantile when the buffer is z sqrt(sigma_a^2 +
    sigma_b^2), z the one-sided normal quantile of `quantile` (1.645 at 0.95). Each vehicle's
    window is widened by c sigma, c = z / sqrt(2) (1.163), and the pair adds what sqrt falls short
    of (windows.joint_extra_s, >= 0, zero for equal spreads). c sigma is the order statistic of
    |X| at 2 Phi(c) - 1: 0.755 at 0.95.
    """
    z = NormalDist().inv_cdf(min(quantile, 1.0 - 1e-12))
    return 2.0 * NormalDist().cdf(z / math.sqrt(2.0)) - 1.0


def order_index(quantile: float, m: int) -> int:
    """Index of the `quantile` order statistic of m values: the smallest value with at least
    quantile * m of the values at or below it."""
    return max(0, math.ceil(quantile * m) - 1)


def leg_normals(geoms: list[PathGeometry], s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The unit direction (east, north) of the leg at along-path distance s, per vehicle.

    Args:
        geoms: (V) each vehicle's single path.
        s: (T, V) along-path distances (m).

    Returns:
        ue, un: (T, V) float32 components of the leg's horizontal unit vector; the leg's normal
        (to the right of the path) is (un, -ue).
    """
    ue = np.empty(s.shape, dtype=np.float32)
    un = np.empty(s.shape, dtype=np.float32)
    for i, g in enumerate(geoms):
        n_legs = int(g.last_leg[0]) + 1
        leg = np.clip(np.searchsorted(g.s0[:n_legs], s[:, i], side="right") - 1, 0, n_legs - 1)
        ue[:, i], un[:, i] = g.unit_h[leg, 0], g.unit_h[leg, 1]
    return ue, un


def direction_quantiles(e, n, u, s, mean, s_mean, ue, un, quantile: float) -> np.ndarray:
    """(4, T, V) the `quantile` order statistics (m) of the |along|, |cross| and |vertical|
    deviations of V sets of M particles from their means, and that of |along| at
    pair_share_quantile(quantile).

    Args:
        e, n, u, s: (T, V, M) float32 east, north, up and along-path distance (m).
        mean: (T, V, 3) float32 mean position (m); s_mean: (T, V) float32 mean along-path
            distance (m). Along is s - s_mean, vertical u - mean up.
        ue, un: (T, V) float32 unit direction of the leg at s_mean (`leg_normals`): cross is
            the horizontal deviation along the leg's normal, (e - mean e) un - (n - mean n) ue.
        quantile: the order (e.g. 0.95).

    One direction at a time and in place, so that at most two (T, V, M) temporaries live at once.
    """
    kq = order_index(quantile, e.shape[2])
    kp = order_index(pair_share_quantile(quantile), e.shape[2])

    def order_statistic(dev: np.ndarray) -> np.ndarray:  # dev: a fresh array, overwritten
        np.abs(dev, out=dev)
        dev.partition(kq, axis=2)
        return dev[..., kq]

    out = np.empty((4,) + e.shape[:2])
    along = s - s_mean[..., None]
    np.abs(along, out=along)
    along.partition(kp, axis=2)
    out[3] = along[..., kp]
    if kq > kp:  # the kq-th lies above the kp-th: select it among the rest only (cheaper)
        rest = along[..., kp + 1:]
        rest.partition(kq - kp - 1, axis=2)
        out[0] = rest[..., kq - kp - 1]
    else:
        out[0] = np.partition(along, kq, axis=2)[..., kq]
    del along
    cross = e - mean[..., 0:1]
    cross *= un[..., None]
    north = n - mean[..., 1:2]
    north *= ue[..., None]
    cross -= north
    del north
    out[1] = order_statistic(cross)
    del cross
    out[2] = order_statistic(u - mean[..., 2:3])
    return out


def reference_order_statistics(e, n, u, s, mean, s_mean, ue, un, quantile: float) -> np.ndarray:
    """(6, T, V) the order statistics of `order_stats.deviation_order_statistics` (its rows),
    computed by numpy: the readable reference of the compiled one, equal to it bit for bit.
    Arguments as `direction_quantiles`'."""
    kq = order_index(quantile, e.shape[2])
    out = np.empty((order_stats.N_ROWS,) + e.shape[:2])
    d2 = (e - mean[..., 0:1]) ** 2 + (n - mean[..., 1:2]) ** 2 + (u - mean[..., 2:3]) ** 2
    out[order_stats.D2] = np.partition(d2, kq, axis=2)[..., kq]
    out[order_stats.D2_MAX] = d2.max(axis=2)
    del d2
    rows = (order_stats.ALONG, order_stats.CROSS, order_stats.VERT, order_stats.ALONG_PAIR)
    out[list(rows)] = direction_quantiles(e, n, u, s, mean, s_mean, ue, un, quantile)
    return out


def set_statistics(e, n, u, s, geoms: list[PathGeometry], quantile: float,
                   n_keep: int, compiled: bool = True) -> SetStatistics:
    """Statistics of particle sets given as (T, V, M) float32 arrays (V sets of M particles;
    east, north, up and along-path distance, m), each set on its vehicle's path geoms[i]; about
    n_keep particles are kept in the subsample. compiled: the order statistics by
    `order_stats.deviation_order_statistics` (else by `reference_order_statistics`, the same
    values)."""
    m = e.shape[2]
    mf = np.stack([e.mean(axis=2), n.mean(axis=2), u.mean(axis=2)], axis=2)  # float32, pairwise
    s_mean = s.mean(axis=2)
    ue, un = leg_normals(geoms, s_mean)
    if compiled:
        kq, kp = order_index(quantile, m), order_index(pair_share_quantile(quantile), m)
        o = order_stats.deviation_order_statistics(e, n, u, s, mf, s_mean, ue, un, kq, kp).astype(float)
    else:
        o = reference_order_statistics(e, n, u, s, mf, s_mean, ue, un, quantile)
    stride = max(1, m // max(1, n_keep))
    parts = np.stack([e[..., ::stride], n[..., ::stride], u[..., ::stride]], axis=3)
    return SetStatistics(mf.astype(float), np.sqrt(o[order_stats.D2_MAX]), np.sqrt(o[order_stats.D2]),
                         o[order_stats.ALONG], o[order_stats.CROSS], o[order_stats.VERT],
                         o[order_stats.ALONG_PAIR], s_mean.astype(float), parts, s, stride)
