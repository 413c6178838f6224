"""Propagation of particle sets of several vehicles in one array (the predictor's inner loop).

All vehicles' particles are stacked along one axis (vehicle 0's particles first, then vehicle
1's, ...); vehicle i's path is the i-th block of a `testbed.guidance.stack_paths` stack.

The guidance law is `testbed.guidance.guide`, restated here in float32 with each particle's
active-leg data cached between steps (`StackedGuidance`): the float64 `guide` costs about
1.4 ms per call for 10 000 particles, more than the whole step budget. tests/test_predict_model.py
checks that both give the same commands (to float32 rounding) across leg switches, arrival
and crab-angle correction. A model step in which a particle crosses its leg's end plane is
split at the crossing (see `StackedGuidance.__call__` and `FleetPropagator.run`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from testbed.guidance import DEFAULT_CHI_INF_RAD, DEFAULT_K_PATH, PathGeometry, stack_paths
from testbed.predict.model import (
    F32,
    ModelParams,
    ParticleState,
    ProcessNoise,
    altitude_transition,
    heading_decay_factor,
    wrap_pi32,
)
from testbed.profile import SpeedProfile

PROFILE_DS_M = 0.5
"""Grid step (m) on which non-constant speed profiles are tabulated for the inner loop."""


@dataclass(frozen=True)
class VehicleModel:
    """What the propagation needs to know about one vehicle.

    Attributes:
        geom: the vehicle's single (unstacked) path.
        params: its model parameters.
        noise: its wind/gust noise.
        v_min, v_max: airspeed limits (m/s).
        wind_estimate: (2,) wind (east, north) that its autopilot uses for the crab angle (m/s).
    """

    geom: PathGeometry
    params: ModelParams
    noise: ProcessNoise
    v_min: float
    v_max: float
    wind_estimate: tuple[float, float] = (0.0, 0.0)


def _spread(values: list[float], counts: np.ndarray):
    """A Python float when all vehicles share the value, else a (N,) float32 array."""
    if all(v == values[0] for v in values):
        return float(values[0])
    return np.repeat(np.asarray(values, dtype=F32), counts)


class StackedGuidance:
    """`testbed.guidance.guide` over stacked paths in float32, with per-particle leg caches.

    Args:
        vehicles: the vehicles (their `geom` is stacked in this order).
        counts: (V,) particles per vehicle.
        chi_inf, k_path: the law's gains (as in `guide`).
    """

    def __init__(self, vehicles: list[VehicleModel], counts: np.ndarray,
                 chi_inf: float = DEFAULT_CHI_INF_RAD, k_path: float = DEFAULT_K_PATH):
        geom, first = stack_paths([v.geom for v in vehicles])
        self.geom = geom
        self.first = first
        self.counts = np.asarray(counts, dtype=np.int64)
        self.vid = np.repeat(np.arange(len(vehicles)), self.counts)
        self.k_path = float(k_path)
        self.gain = float(chi_inf * 2.0 / np.pi)
        g = geom
        switch = np.where(np.arange(g.n_legs) < g.last_leg, g.length_h, np.inf)
        # per-leg tables (float32), gathered per particle on a leg change
        self._tab = {
            "se": g.start[:, 0], "sn": g.start[:, 1], "ue": g.unit_h[:, 0], "un": g.unit_h[:, 1],
            "L": g.length_h, "Lsw": switch, "chi": g.course, "s0": g.s0, "z0": g.start[:, 2],
            "dz": g.end[:, 2] - g.start[:, 2],
        }
        self._tab = {k: np.asarray(v, dtype=F32) for k, v in self._tab.items()}
        self.flat = bool(np.all(self._tab["dz"] == 0))
        west = np.array([v.wind_estimate[0] for v in vehicles], dtype=F32)
        wnest = np.array([v.wind_estimate[1] for v in vehicles], dtype=F32)
        self.calm = bool(np.all(west == 0) and np.all(wnest == 0))
        # guide() clips the crab ratio to +-0.95 and the airspeed to >= 1 mm/s; a propagated
        # airspeed never leaves [v_min, v_max], so when every wind estimate is below
        # 0.95 v_min neither clip can act and both are skipped (same result, fewer passes)
        self.crab_clip = any(math.hypot(*v.wind_estimate) >= 0.95 * v.v_min for v in vehicles)
        self.west = np.repeat(west, self.counts)
        self.wnest = np.repeat(wnest, self.counts)
        # west cos(c) - wnest sin(c) = |w| cos(c + phi_w): one cosine instead of two trig calls
        self.wmag = np.repeat(np.hypot(west, wnest), self.counts)
        self.wphi = np.repeat(np.arctan2(wnest, west), self.counts)
        self.set_lookahead(0.0)
        self.gleg = np.zeros(int(self.counts.sum()), dtype=np.int64)
        self.c = {}

    def set_lookahead(self, reach_m: float) -> None:
        """Bound (m) on how far past its lead point a particle gets within one step: legs are
        only tested for a switch inside the step when a particle is that close to an end."""
        self._tab["Lpre"] = (self._tab["Lsw"] - F32(reach_m)).astype(F32)

    def attach(self, local_leg: np.ndarray) -> None:
        """Set each particle's active leg from its local leg index (N,) and fill the caches."""
        self.gleg = self.first[self.vid] + np.asarray(local_leg, dtype=np.int64)
        self.c = {k: t[self.gleg] for k, t in self._tab.items()}

    def local_leg(self) -> np.ndarray:
        return self.gleg - self.first[self.vid]

    def _advance(self, idx: np.ndarray, east: np.ndarray, north: np.ndarray) -> None:
        """Switch the particles idx to their next leg, and on while (east, north) is past it."""
        c = self.c
        for _ in range(self.geom.n_legs):
            if idx.size == 0:
                return
            self.gleg[idx] += 1
            gl = self.gleg[idx]
            for k, t in self._tab.items():
                c[k][idx] = t[gl]
            # only the particles that just switched can be past their new leg's end too
            a = (east[idx] - c["se"][idx]) * c["ue"][idx] + (north[idx] - c["sn"][idx]) * c["un"][idx]
            idx = idx[a >= c["Lsw"][idx]]

    def s_at(self, east: np.ndarray, north: np.ndarray) -> np.ndarray:
        """(N,) along-path distance (m) of the particles on their cached legs (no switching)."""
        c = self.c
        along = (east - c["se"]) * c["ue"] + (north - c["sn"]) * c["un"]
        return c["s0"] + np.minimum(np.maximum(along, F32(0)), c["L"])

    def _heading(self, c: dict, rel_e, rel_n, v, wmag, wphi):
        """The law's heading command from leg caches c and positions relative to the legs."""
        cross = rel_e * c["un"] - rel_n * c["ue"]
        course = c["chi"] - self.gain * np.arctan(self.k_path * cross)
        if self.calm:
            return course
        w_right = wmag * np.cos(course + wphi)
        if self.crab_clip:
            r = np.minimum(np.maximum(w_right / np.maximum(v, F32(1e-3)), F32(-0.95)), F32(0.95))
        else:
            r = w_right / v
        return course - np.arcsin(r)

    def __call__(self, east: np.ndarray, north: np.ndarray, v: np.ndarray, step=None):
        """Commands for the particles at (east, north) (N,) flying at airspeed v (N,).

        Args:
            east, north, v: (N,) float32 positions (m) and airspeeds (m/s).
            step: None (switch legs at this position, as `guide`), or (d_e, d_n, lead_h) when
                (east, north) is the lead point of a model step whose displacement is about
                (d_e, d_n) (N,) and which lies lead_h of the way through the step. Legs then
                switch when the end of the step is past the end plane, and for those particles
                `switched` holds (idx, fraction of the step at the crossing, heading command of
                the old leg), so the step can be split at the crossing.

        Returns (heading_c, altitude_c, s): (N,) float32 commanded heading (rad, not wrapped),
        commanded height (m) and along-path distance (m), as `guide` gives them.
        """
        c = self.c
        rel_e = east - c["se"]
        rel_n = north - c["sn"]
        along = rel_e * c["ue"] + rel_n * c["un"]
        self.switched = None
        if step is None:
            test = along
        elif np.any(along >= c["Lpre"]):
            d_e, d_n, lead_h = step
            test = along + (d_e * c["ue"] + d_n * c["un"]) * F32(1.0 - lead_h)
        else:
            test = None  # no particle within reach of its leg's end
        if test is not None and np.any(test >= c["Lsw"]):
            idx = np.nonzero(test >= c["Lsw"])[0]
            if step is None:
                end_e, end_n = east, north
            else:
                a_lead, a_end = along[idx], test[idx]
                lh = lead_h[idx] if isinstance(lead_h, np.ndarray) else lead_h
                a_start = a_lead - (a_end - a_lead) * (lh / (1.0 - lh))
                frac = (c["L"][idx] - a_start) / np.maximum(a_end - a_start, F32(1e-6))
                frac = np.minimum(np.maximum(frac, F32(0)), F32(1))
                old = {k: c[k][idx] for k in ("un", "ue", "chi")}
                head_old = self._heading(old, rel_e[idx], rel_n[idx], v[idx], self.wmag[idx],
                                         self.wphi[idx])
                self.switched = (idx, frac, head_old)
                end_e = east + d_e * F32(1.0 - lead_h)
                end_n = north + d_n * F32(1.0 - lead_h)
            self._advance(idx, end_e, end_n)
            rel_e = east - c["se"]
            rel_n = north - c["sn"]
            along = rel_e * c["ue"] + rel_n * c["un"]
        heading = self._heading(c, rel_e, rel_n, v, self.wmag, self.wphi)
        clipped = np.minimum(np.maximum(along, F32(0)), c["L"])
        s = c["s0"] + clipped
        if self.flat:
            alt = c["z0"]
        else:
            alt = c["z0"] + (clipped / c["L"]) * c["dz"]
        return heading, alt, s


class FleetPropagator:
    """Propagates the stacked particles of several vehicles with the simplified model.

    Args:
        vehicles: (V) vehicle models.
        counts: (V,) particles per vehicle.
        h: model step (s).
        profiles: (V) speed profiles (the commanded airspeed over along-path distance).
    """

    def __init__(self, vehicles: list[VehicleModel], counts, h: float,
                 profiles: list[SpeedProfile]):
        if len(profiles) != len(vehicles):
            raise ValueError("one speed profile per vehicle")
        if not (h > 0 and math.isfinite(h)):
            raise ValueError(f"model step must be > 0, got {h!r}")
        self.vehicles = vehicles
        self.counts = np.asarray(counts, dtype=np.int64)
        self.h = float(h)
        self.guid = StackedGuidance(vehicles, self.counts)
        cnt = self.counts
        ps = [v.params for v in vehicles]
        self.dec_v = _spread([math.exp(-p.a_v * h) for p in ps], cnt)
        # mean of the speed lag's response over a step: v_c + (v0 - v_c) * kap_v
        self.kap_v = _spread([(1.0 - math.exp(-p.a_v * h)) / (p.a_v * h) for p in ps], cnt)
        self.a_psi = _spread([p.a_psi for p in ps], cnt)
        self.rate = _spread([p.turn_rate_max for p in ps], cnt)
        phis = [altitude_transition(p.a_h, p.a_hdot, h) for p in ps]
        self.phi = [_spread([float(m[i, j]) for m in phis], cnt) for i in (0, 1) for j in (0, 1)]
        self.v_min = _spread([v.v_min for v in vehicles], cnt)
        self.v_max = _spread([v.v_max for v in vehicles], cnt)
        self._setup_profiles(profiles)
        self._pos_buf = None

    def _setup_profiles(self, profiles: list[SpeedProfile]) -> None:
        cnt = self.counts
        vmin = [v.v_min for v in self.vehicles]
        vmax = [v.v_max for v in self.vehicles]
        if all(p.is_constant for p in profiles):
            vals = [min(max(float(p.v_mps[0]), lo), hi) for p, lo, hi in zip(profiles, vmin, vmax)]
            self.v_const = np.repeat(np.asarray(vals, dtype=F32), cnt)
            self.table = None
            return
        # nearest-node lookup on a PROFILE_DS_M grid: error <= slope * PROFILE_DS_M / 2. The
        # guidance clips s to [0, path length], so with one spare node at the end the index
        # never leaves the vehicle's block and needs no clipping.
        tables, offs = [], []
        off = 0
        for p, veh, lo, hi in zip(profiles, self.vehicles, vmin, vmax):
            n = int(math.ceil(veh.geom.length_m / PROFILE_DS_M)) + 2
            grid = np.arange(n) * PROFILE_DS_M
            tables.append(np.clip(p.speed_at(grid), lo, hi))
            offs.append(off + 0.5)
            off += n
        self.v_const = None
        self.table = np.concatenate(tables).astype(F32)
        self.t_off = np.repeat(np.asarray(offs, dtype=F32), cnt)

    def v_command(self, s: np.ndarray) -> np.ndarray:
        """(N,) commanded airspeed (m/s), clipped to each vehicle's limits, at s (N,) (m)."""
        if self.table is None:
            return self.v_const
        return self.table.take((s * F32(1.0 / PROFILE_DS_M) + self.t_off).astype(np.intp))

    def _vertical_closed_form(self, z_cmd, dz0, climb0, n_steps, rec_up, sample_every):
        """Height (and climb) under a constant command: (h - h_c, climb)(k h) = Phi(h)^k x0.

        Fills rec_up (T, N) at every sample_every-th step when given; returns the final
        (up, climb), each (N,) float32.
        """
        mats = np.stack([altitude_transition(v.params.a_h, v.params.a_hdot, self.h)
                         for v in self.vehicles])  # (V, 2, 2)

        def apply(p):  # p (V, 2, 2): rows of the transition for each vehicle's particles
            r = [np.repeat(p[:, 0, i].astype(F32), self.counts) for i in (0, 1)]
            r += [np.repeat(p[:, 1, i].astype(F32), self.counts) for i in (0, 1)]
            return z_cmd + (r[0] * dz0 + r[1] * climb0), r[2] * dz0 + r[3] * climb0

        if rec_up is not None:
            step = np.linalg.matrix_power(mats, sample_every)
            p = np.broadcast_to(np.eye(2), mats.shape).copy()
            for j in range(rec_up.shape[0]):
                rec_up[j] = apply(p)[0]
                p = p @ step
        return apply(np.linalg.matrix_power(mats, n_steps))

    def _gust_plan(self, n_steps: int, rngs: list[np.random.Generator]):
        """Knot steps and the gust values at the knots: (knots,), (K+1, N) east and north."""
        noises = [v.noise for v in self.vehicles]
        if not any(nz.gust_on for nz in noises):
            return None
        step = max(1, int(round(noises[0].gust_step_s / self.h)))
        knots = list(range(0, n_steps, step)) + [n_steps]
        n_int = len(knots) - 1
        xi = []
        for nz, m, rng in zip(noises, self.counts, rngs):
            if nz.gust_on:
                xi.append(rng.standard_normal((n_int, 2, int(m)), dtype=F32))
            else:
                xi.append(np.zeros((n_int, 2, int(m)), dtype=F32))
        xi = np.concatenate(xi, axis=2)
        sig = np.repeat(np.asarray([nz.gust_sigma if nz.gust_on else 0.0 for nz in noises]),
                        self.counts)
        tau = np.repeat(np.asarray([nz.gust_tau for nz in noises]), self.counts)
        return knots, xi, sig, tau

    def run(self, st: ParticleState, n_steps: int, rngs: list[np.random.Generator],
            sample_every: int | None = None, reuse_positions: bool = False):
        """Advance `st` (stacked, modified in place) by n_steps model steps.

        Args:
            st: the stacked particle state; its `leg` is the local leg of each particle.
            n_steps: number of steps of length h.
            rngs: one Generator per vehicle (gust noise is drawn from the vehicle's own).
            sample_every: record the positions and along-path distance every so many steps
                (including the start and the end); None records nothing.
            reuse_positions: record the positions into buffers kept by the propagator and
                overwritten by its next run (the s record is always a new array).

        Returns:
            None, or a tuple (east, north, up, s) of (T, N) float32 arrays,
            T = n_steps // sample_every + 1; s is made non-decreasing over the samples.
        """
        g = self.guid
        h = self.h
        dec_v, a_psi, rate = self.dec_v, self.a_psi, self.rate
        kap_v = self.kap_v
        p11, p12, p21, p22 = self.phi
        per_a = isinstance(a_psi, np.ndarray) or isinstance(rate, np.ndarray)
        lin = (1.0 - np.exp(-a_psi * h)).astype(F32) if per_a else 1.0 - math.exp(-a_psi * h)
        thr = (rate / a_psi).astype(F32) if per_a else rate / a_psi
        # Commands are held over a step. Evaluating the guidance at the position the particle
        # reaches `lead` seconds into the step, lead = h / (1 - exp(-a h)) - 1 / a (about h/2),
        # makes the held command give the exact lag response to a command that varies linearly
        # in time. (Leg switches inside a step split the step instead: see `switched`.)
        lead = h / lin - 1.0 / a_psi
        if per_a:
            lead = lead.astype(F32)
        rec = None
        if sample_every is not None:
            if n_steps % sample_every:
                raise ValueError("n_steps must be a multiple of sample_every")
            n_rec = n_steps // sample_every + 1
            shape = (n_rec, len(st))
            if reuse_positions:
                # fresh memory costs page faults on first touch (about 0.3 ms per array here)
                if self._pos_buf is None or self._pos_buf[0].shape != shape:
                    self._pos_buf = tuple(np.empty(shape, dtype=F32) for _ in range(3))
                rec = self._pos_buf + (np.empty(shape, dtype=F32),)
            else:
                rec = tuple(np.empty(shape, dtype=F32) for _ in range(4))
        plan = self._gust_plan(n_steps, rngs)
        # how far a particle can get past its lead point in one step (6 sigma of the gust)
        gust_sig = max((v.noise.gust_sigma for v in self.vehicles if v.noise.gust_on), default=0.0)
        speed_max = (max(v.v_max for v in self.vehicles)
                     + float(np.hypot(st.wind_e, st.wind_n).max())
                     + float(np.abs(st.gust_e).max() + np.abs(st.gust_n).max()) + 6.0 * gust_sig)
        g.set_lookahead(speed_max * h * (1.0 - float(np.min(lead)) / h) * 1.5 + 1.0)
        g.attach(st.leg)
        # On level paths the altitude command is a constant per particle and the vertical
        # channel does not feed back into the horizontal one: solve it in closed form at the
        # recorded steps only, instead of stepping it.
        level = g.flat
        e, n, up, climb, psi, v = st.east, st.north, st.up, st.climb, st.psi, st.v
        if level:
            z_cmd = g.c["z0"].copy()
            dz0, climb0 = up - z_cmd, climb
        we, wn, ge, gn = st.wind_e, st.wind_n, st.gust_e, st.gust_n
        h_we, h_wn = we * F32(h), wn * F32(h)
        sn, cs = np.sin(psi), np.cos(psi)
        # displacement of the last step, for the lead position (the first: from the state)
        de = (v * sn + we + ge) * F32(h)
        dn = (v * cs + wn + gn) * F32(h)
        lead_h = lead / h
        half_h = 0.5 * h
        ki = 0
        db_e = db_n = gi_e = gi_n = None
        for k in range(n_steps):
            if rec is not None and k % sample_every == 0:
                # before this step's guidance call, which may already switch legs for a
                # crossing later in the step
                j = k // sample_every
                rec[0][j], rec[1][j] = e, n
                rec[3][j] = g.s_at(e, n)
                if j:
                    np.maximum(rec[3][j], rec[3][j - 1], out=rec[3][j])
                if not level:
                    rec[2][j] = up
            heading_c, alt_c, s_lead = g(e + de * lead_h, n + dn * lead_h, v, (de, dn, lead_h))
            v_c = self.v_command(s_lead)
            # heading: the linear lag for all, then the exact rate-limited solution for the
            # (few) particles whose error exceeds c / a_psi. Only those can need wrapping:
            # an error below c / a_psi < pi is already in [-pi, pi).
            err = heading_c - psi
            dpsi = err * lin
            sat = np.abs(err) > thr
            if sat.any():
                idx = np.nonzero(sat)[0]
                a_s = a_psi[idx] if isinstance(a_psi, np.ndarray) else a_psi
                c_s = rate[idx] if isinstance(rate, np.ndarray) else rate
                e_s = wrap_pi32(err[idx])
                dpsi[idx] = e_s * (1.0 - heading_decay_factor(np.abs(e_s), a_s, c_s, h))
            if g.switched is not None:
                # a leg switch inside the step: the old leg's command up to the crossing, the
                # new one after it, both phases exact
                idx, frac, head_old = g.switched
                a_s = a_psi[idx] if isinstance(a_psi, np.ndarray) else a_psi
                c_s = rate[idx] if isinstance(rate, np.ndarray) else rate
                h1 = frac * F32(h)
                p_i = psi[idx]
                e1 = wrap_pi32(head_old - p_i)
                p_i = p_i + e1 * (1.0 - heading_decay_factor(np.abs(e1), a_s, c_s, h1))
                e2 = wrap_pi32(heading_c[idx] - p_i)
                p_i = p_i + e2 * (1.0 - heading_decay_factor(np.abs(e2), a_s, c_s, F32(h) - h1))
                dpsi[idx] = p_i - psi[idx]
            psi = psi + dpsi
            # speed: exact end value, and its exact mean over the step for the distance flown
            dv = v - v_c
            v_mean_hh = (v_c + dv * kap_v) * F32(half_h)
            v = v_c + dv * dec_v
            if not level:
                dh = up - alt_c
                up = alt_c + (p11 * dh + p12 * climb)
                climb = p21 * dh + p22 * climb
            sn1, cs1 = np.sin(psi), np.cos(psi)
            # position: exact mean airspeed along the mean of the start and end directions
            # (trapezoid on the direction only), plus the wind, plus the gust's exact integral
            if plan is not None:
                knots, xi, sig, tau = plan
                if k == knots[ki]:
                    # exact OU transition to the next knot; in between the gust is linear, so
                    # the wind-plus-gust displacement of step k_a + j is
                    # h (wind + g_a) + db (j + 1/2), db the gust's change per step times h
                    span = knots[ki + 1] - knots[ki]
                    dec = np.exp(-span * h / tau)
                    q = sig * np.sqrt(1.0 - dec * dec)
                    gb_e = (dec * ge + q * xi[ki, 0]).astype(F32)
                    gb_n = (dec * gn + q * xi[ki, 1]).astype(F32)
                    db_e = (gb_e - ge) * F32(h / span)
                    db_n = (gb_n - gn) * F32(h / span)
                    gi_e = ge * F32(h) + h_we + db_e * F32(0.5)
                    gi_n = gn * F32(h) + h_wn + db_n * F32(0.5)
                    ge, gn = gb_e, gb_n
                    ki += 1
                de = v_mean_hh * (sn + sn1) + gi_e
                dn = v_mean_hh * (cs + cs1) + gi_n
                gi_e = gi_e + db_e
                gi_n = gi_n + db_n
            else:
                de = v_mean_hh * (sn + sn1) + h_we
                dn = v_mean_hh * (cs + cs1) + h_wn
            e = e + de
            n = n + dn
            sn, cs = sn1, cs1
        if level:
            up, climb = self._vertical_closed_form(z_cmd, dz0, climb0, n_steps,
                                                   rec[2] if rec is not None else None,
                                                   sample_every)
        psi = wrap_pi32(psi)  # only sin/cos of psi matter; keep it from drifting by turns of 2 pi
        st.east, st.north, st.up, st.climb, st.psi, st.v = e, n, up, climb, psi, v
        st.gust_e, st.gust_n = ge, gn
        if rec is not None:
            g(e, n, v)  # leg switches up to the final position
            rec[0][-1], rec[1][-1], rec[2][-1] = e, n, up
            np.maximum(g.s_at(e, n), rec[3][-2], out=rec[3][-1])
        st.leg = g.local_leg()
        return rec
