"""Propagation of particle sets of several vehicles in one array (the predictor's inner loop).

All vehicles' particles are stacked along one axis (vehicle 0's particles first, then vehicle
1's, ...); vehicle i's path is the i-th block of a `testbed.guidance.stack_paths` stack, and the
guidance law is `StackedGuidance` (testbed/predict/stacked_guidance.py), `testbed.guidance.guide`
in float32. A model step in which a particle crosses its leg's end plane is split at the
crossing (see `StackedGuidance.__call__` and `FleetPropagator._heading_change`).

The speed command is the profile's speed at the particle (the draft's speed hold) or, when the
propagator is given `TrackingGains`, the schedule-tracking law of the truth's autopilot,
`testbed.schedule_tracking.tracking_command`, on the particle's own state: see
`FleetPropagator.speed_command` (the numpy engine's; the compiled engine's is the kernel's
`track_law`, the same float32 operations, tested bit for bit equal to tracking_command).

Two engines compute the steps: "compiled" (the default; testbed/predict/kernel.py, numba, run by
`testbed.predict.compiled.run_compiled`) and "numpy" (`FleetPropagator._integrate`, the
readable reference, one array operation per term over all particles). They do the same float32
operations in the same order and differ by the rounding of their transcendental functions
(tests/test_predict_kernel.py; docs/predictor.md, "Speed").
"""

from __future__ import annotations

import math

import numpy as np

from testbed.predict import compiled
from testbed.predict.model import (
    F32,
    ParticleState,
    ParticleVehicle,
    altitude_transition,
    heading_decay_factor,
    wrap_pi32,
)
from testbed.predict.speed_channel import SpeedLag, per_particle, speed_step
from testbed.predict.stacked_guidance import StackedGuidance
from testbed.predict.wind import GustWind, SteadyWind, gust_plan
from testbed.profile import SpeedProfile
from testbed.schedule_tracking import PlannedSchedule, TrackingGains, tracking_command

PROFILE_DS_M = 0.5
"""Grid step (m) on which non-constant speed profiles are tabulated for the inner loop."""
ENGINES = ("compiled", "numpy")
"""The propagator's engines: the compiled kernel, and the numpy reference it is tested against."""


class FleetPropagator:
    """Propagates the stacked particles of several vehicles with the simplified model.

    Args:
        vehicles: (V) the vehicles (`ParticleVehicle`).
        counts: (V,) particles per vehicle.
        h: model step (s).
        profiles: (V) speed profiles (the commanded airspeed over along-path distance).
        tracking: None flies each profile's speed (speed hold); gains: every particle runs the
            schedule-tracking law with them, and `run` needs each vehicle's schedule.
        max_accel: (V) the law's acceleration limits (m/s^2), default none (inf).
        engine: "compiled" (testbed/predict/kernel.py) or "numpy" (`_integrate`, the reference).
    """

    def __init__(self, vehicles: list[ParticleVehicle], counts, h: float,
                 profiles: list[SpeedProfile], tracking: TrackingGains | None = None,
                 max_accel: list[float] | None = None, engine: str = "compiled"):
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
        if len(profiles) != len(vehicles):
            raise ValueError("one speed profile per vehicle")
        if max_accel is not None and len(max_accel) != len(vehicles):
            raise ValueError("one acceleration limit per vehicle")
        if not (h > 0 and math.isfinite(h)):
            raise ValueError(f"model step must be > 0, got {h!r}")
        self.vehicles = vehicles
        self.counts = np.asarray(counts, dtype=np.int64)
        self.h = float(h)
        self.guid = StackedGuidance(vehicles, self.counts)
        cnt = self.counts
        ps = [v.params for v in vehicles]
        self.speed_lag = SpeedLag.of(ps, cnt, h)
        self.a_psi = per_particle([p.a_psi for p in ps], cnt)
        self.rate = per_particle([p.turn_rate_max for p in ps], cnt)
        phis = [altitude_transition(p.a_h, p.a_hdot, h) for p in ps]
        self.phi = [per_particle([float(m[i, j]) for m in phis], cnt) for i in (0, 1) for j in (0, 1)]
        self.v_min = per_particle([v.v_min for v in vehicles], cnt)
        self.v_max = per_particle([v.v_max for v in vehicles], cnt)
        self.tracking = tracking
        self.a_max = per_particle([math.inf] * len(vehicles) if max_accel is None else list(max_accel), cnt)
        self._setup_profiles(profiles)
        self._setup_heading_lag()
        self._pos_buf: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        """(T, N) float32 east, north and up records kept for `run(reuse_positions=True)`."""
        self.engine = engine
        self._kernel_constants: compiled.Constants | None = None

    def kernel_constants(self) -> compiled.Constants:
        """The compiled engine's constants of this propagator (built on first use)."""
        if self._kernel_constants is None:
            self._kernel_constants = compiled.constants(self, PROFILE_DS_M)
        return self._kernel_constants

    def _setup_profiles(self, profiles: list[SpeedProfile]) -> None:
        """The profiles' speed as `v_command` looks it up: v_const (N,) float32 (m/s) when
        every profile is constant, else `table`, the profiles on a PROFILE_DS_M grid, one block
        per vehicle, and `t_off` (N,) each particle's block offset (grid nodes, plus 0.5 to
        round to the nearest node). Under speed hold the speeds are clipped to the limits here;
        the schedule law takes the profile's own speed and clips after its correction."""
        cnt = self.counts
        vmin = [v.v_min for v in self.vehicles]
        vmax = [v.v_max for v in self.vehicles]
        if self.tracking is not None:
            vmin, vmax = [-math.inf] * len(vmin), [math.inf] * len(vmax)
        if all(p.is_constant for p in profiles):
            vals = [min(max(float(p.v_mps[0]), lo), hi) for p, lo, hi in zip(profiles, vmin, vmax)]
            self.v_const = np.repeat(np.asarray(vals, dtype=F32), cnt)
            self.table = self.t_off = None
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

    def _setup_heading_lag(self) -> None:
        """Per-step constants of the heading lag and of the lead point, each a Python float when
        all vehicles share a_psi and c, else (N,) float32.

        lin = 1 - exp(-a_psi h): the share of the error the linear lag closes in one step.
        thr = c / a_psi (rad): the error above which the rate limit c acts.
        lead (s), lead_h = lead / h: commands are held over a step. Evaluating the guidance at
        the position the particle reaches `lead` seconds into the step,
        lead = h / (1 - exp(-a h)) - 1 / a (about h/2), makes the held command give the exact
        lag response to a command that varies linearly in time. (Leg switches inside a step
        split the step instead: see `_heading_change`.)
        """
        h, a_psi, rate = self.h, self.a_psi, self.rate
        per_a = isinstance(a_psi, np.ndarray) or isinstance(rate, np.ndarray)
        self.lin = (1.0 - np.exp(-a_psi * h)).astype(F32) if per_a else 1.0 - math.exp(-a_psi * h)
        self.thr = (rate / a_psi).astype(F32) if per_a else rate / a_psi
        lead = h / self.lin - 1.0 / a_psi
        if per_a:
            lead = lead.astype(F32)
        self.lead = lead
        self.lead_h = lead / h
        self.lead_s = [h / (1.0 - math.exp(-v.params.a_psi * h)) - 1.0 / v.params.a_psi
                       for v in self.vehicles]
        """(V) each vehicle's lead (s), in float64: the time into a step of its commands."""

    def v_command(self, s: np.ndarray) -> np.ndarray:
        """(N,) the profiles' speed (m/s) at s (N,) (m); under speed hold, the commanded
        airspeed (clipped to each vehicle's limits)."""
        if self.table is None:
            return self.v_const
        return self.table.take((s * F32(1.0 / PROFILE_DS_M) + self.t_off).astype(np.intp))

    def s_plan_table(self, schedules: list[PlannedSchedule], t0_s: list[float],
                     n_steps: int) -> np.ndarray:
        """(n_steps, V) float32 planned along-path distance (m) of each vehicle at the lead
        point of each step (absolute time t0_s[i] + k h + lead_s[i], s), where the schedule law
        compares it with the particle's own along-path distance."""
        if len(schedules) != len(self.vehicles) or len(t0_s) != len(self.vehicles):
            raise ValueError("schedule tracking needs one schedule and one start time per vehicle")
        k = np.arange(n_steps) * self.h
        return np.stack([sch.s_at(float(t0) + lead + k) for sch, t0, lead
                         in zip(schedules, t0_s, self.lead_s)], axis=1).astype(F32)

    def speed_command(self, s: np.ndarray, s_plan: np.ndarray | None,
                      v_prev: np.ndarray) -> np.ndarray:
        """(N,) float32 airspeed command (m/s) of particles at along-path distance s (N,) (m).

        Speed hold (no tracking gains): the profile's speed, clipped to the limits. Schedule
        tracking: `tracking_command` with the vehicle's planned distance s_plan (V,) (m), the
        particle's previous command v_prev (N,) (m/s) and the acceleration limit over one step.
        """
        v_prof = self.v_command(s)
        if self.tracking is None:
            return v_prof
        return tracking_command(v_prof, np.repeat(s_plan, self.counts), s, self.tracking, self.v_min,
                                self.v_max, v_prev_mps=v_prev, a_max_mps2=self.a_max, dt_s=self.h)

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

    def run(self, st: ParticleState, n_steps: int, rngs: list[np.random.Generator],
            sample_every: int | None = None, reuse_positions: bool = False,
            schedules: list[PlannedSchedule] | None = None, t0_s: list[float] | None = None):
        """Advance `st` (stacked, modified in place) by n_steps model steps.

        Args:
            st: the stacked particle state; its `leg` is the local leg of each particle, its
                `v_cmd` the last speed command (set to the last step's command on return).
            n_steps: number of steps of length h.
            rngs: one Generator per vehicle (gust noise is drawn from the vehicle's own).
            sample_every: record the positions and along-path distance every so many steps
                (including the start and the end); None records nothing.
            reuse_positions: record the positions into buffers kept by the propagator and
                overwritten by its next run (the s record is always a new array).
            schedules, t0_s: under schedule tracking (required then, ignored otherwise), each
                vehicle's schedule and the absolute time (s) its particles are at now.

        Returns:
            None, or a tuple (east, north, up, s) of (T, N) float32 arrays,
            T = n_steps // sample_every + 1; s is made non-decreasing over the samples.
        """
        g = self.guid
        rec = self._records(n_steps, len(st), sample_every, reuse_positions)
        plan = gust_plan([v.noise for v in self.vehicles], self.counts, self.h, n_steps, rngs)
        s_plan = None
        if self.tracking is not None:
            if schedules is None or t0_s is None:
                raise ValueError("schedule tracking needs each vehicle's schedule and start time")
            s_plan = self.s_plan_table(schedules, t0_s, n_steps)
        if self.engine == "compiled":
            compiled.run_compiled(self, st, n_steps, plan, rec, sample_every, s_plan)
            return rec
        wind = SteadyWind(st, self.h) if plan is None else GustWind(st, self.h, *plan)
        self._prepare_guidance(st)
        # On level paths the altitude command is a constant per particle and the vertical
        # channel does not feed back into the horizontal one: solve it in closed form at the
        # recorded steps only, instead of stepping it.
        if g.flat:
            z_cmd = g.c["z0"].copy()
            dz0, climb0 = st.up - z_cmd, st.climb
        e, n, up, climb, psi, v = self._integrate(st, n_steps, wind, rec, sample_every, s_plan)
        if g.flat:
            up, climb = self._vertical_closed_form(z_cmd, dz0, climb0, n_steps,
                                                   rec[2] if rec is not None else None,
                                                   sample_every)
        psi = wrap_pi32(psi)  # only sin/cos of psi matter; keep it from drifting by turns of 2 pi
        st.east, st.north, st.up, st.climb, st.psi, st.v = e, n, up, climb, psi, v
        st.gust_e, st.gust_n = wind.gust_e, wind.gust_n
        if rec is not None:
            g(e, n, v)  # leg switches up to the final position
            _record_end(rec, e, n, up, g.s_at(e, n))
        st.leg = g.local_leg()
        return rec

    def _records(self, n_steps: int, n: int, sample_every: int | None,
                 reuse_positions: bool) -> tuple[np.ndarray, ...] | None:
        """The (T, n) float32 east, north, up and s records of `run`, or None (sample_every None)."""
        if sample_every is None:
            return None
        if n_steps % sample_every:
            raise ValueError("n_steps must be a multiple of sample_every")
        shape = (n_steps // sample_every + 1, n)
        if reuse_positions:
            # fresh memory costs page faults on first touch (about 0.3 ms per array here)
            if self._pos_buf is None or self._pos_buf[0].shape != shape:
                self._pos_buf = tuple(np.empty(shape, dtype=F32) for _ in range(3))
            return self._pos_buf + (np.empty(shape, dtype=F32),)
        return tuple(np.empty(shape, dtype=F32) for _ in range(4))

    def _prepare_guidance(self, st: ParticleState) -> None:
        """Attach the guidance to the particles' legs, with a lookahead (m) bounding how far a
        particle gets past its lead point in one step (its fastest ground speed, the gust at
        6 sigma, times the rest of the step, with a margin)."""
        g, h = self.guid, self.h
        gust_sig = max((v.noise.gust_sigma for v in self.vehicles if v.noise.gust_on), default=0.0)
        speed_max = (max(v.v_max for v in self.vehicles)
                     + float(np.hypot(st.wind_e, st.wind_n).max())
                     + float(np.abs(st.gust_e).max() + np.abs(st.gust_n).max()) + 6.0 * gust_sig)
        g.set_lookahead(speed_max * h * (1.0 - float(np.min(self.lead)) / h) * 1.5 + 1.0)
        g.attach(st.leg)

    def _integrate(self, st: ParticleState, n_steps: int, wind, rec, sample_every, s_plan):
        """The model steps of `run`: returns the final east, north, up, climb, psi, v (N,)
        float32 (up and climb unchanged on level paths, solved afterwards in closed form) and
        sets st.v_cmd to the last command. s_plan: None, or `s_plan_table`'s (n_steps, V)."""
        g, h = self.guid, self.h
        level = g.flat
        lag, lead_h = self.speed_lag, self.lead_h
        p11, p12, p21, p22 = self.phi
        e, n, up, climb, psi, v = st.east, st.north, st.up, st.climb, st.psi, st.v
        sn, cs = np.sin(psi), np.cos(psi)
        # displacement of the last step, for the lead position (the first: from the state)
        de = (v * sn + st.wind_e + st.gust_e) * F32(h)
        dn = (v * cs + st.wind_n + st.gust_n) * F32(h)
        half_h = 0.5 * h
        v_c = st.v_cmd
        for k in range(n_steps):
            if rec is not None and k % sample_every == 0:
                # before this step's guidance call, which may already switch legs for a
                # crossing later in the step
                _record_sample(rec, k // sample_every, e, n, None if level else up, g.s_at(e, n))
            heading_c, alt_c, s_lead = g(e + de * lead_h, n + dn * lead_h, v, (de, dn, lead_h))
            v_c = self.speed_command(s_lead, None if s_plan is None else s_plan[k], v_c)
            psi = psi + self._heading_change(heading_c, psi)
            # speed: exact end value, and its exact mean over the step for the distance flown
            v, v_mean = speed_step(v, v_c, lag)
            v_mean_hh = v_mean * F32(half_h)
            if not level:
                dh = up - alt_c
                up = alt_c + (p11 * dh + p12 * climb)
                climb = p21 * dh + p22 * climb
            sn1, cs1 = np.sin(psi), np.cos(psi)
            # position: exact mean airspeed along the mean of the start and end directions
            # (trapezoid on the direction only), plus the wind and gust displacement
            w_e, w_n = wind.step(k, sn, cs)
            de = v_mean_hh * (sn + sn1) + w_e
            dn = v_mean_hh * (cs + cs1) + w_n
            e = e + de
            n = n + dn
            sn, cs = sn1, cs1
        st.v_cmd = v_c.copy() if v_c is self.v_const else v_c
        return e, n, up, climb, psi, v

    def _heading_change(self, heading_c: np.ndarray, psi: np.ndarray) -> np.ndarray:
        """(N,) float32 heading change (rad) over one step toward the commands heading_c (N,).

        The linear lag for all, then the exact rate-limited solution for the (few) particles
        whose error exceeds c / a_psi. Only those can need wrapping: an error below
        c / a_psi < pi is already in [-pi, pi). Particles that switched legs inside the step
        (`StackedGuidance.switched`) follow the old leg's command up to the crossing and the
        new one after it, both phases exact.
        """
        a_psi, rate, h = self.a_psi, self.rate, self.h
        err = heading_c - psi
        dpsi = err * self.lin
        sat = np.abs(err) > self.thr
        if sat.any():
            idx = np.nonzero(sat)[0]
            a_s = a_psi[idx] if isinstance(a_psi, np.ndarray) else a_psi
            c_s = rate[idx] if isinstance(rate, np.ndarray) else rate
            e_s = wrap_pi32(err[idx])
            dpsi[idx] = e_s * (1.0 - heading_decay_factor(np.abs(e_s), a_s, c_s, h))
        if self.guid.switched is not None:
            idx, frac, head_old = self.guid.switched
            a_s = a_psi[idx] if isinstance(a_psi, np.ndarray) else a_psi
            c_s = rate[idx] if isinstance(rate, np.ndarray) else rate
            h1 = frac * F32(h)
            p_i = psi[idx]
            e1 = wrap_pi32(head_old - p_i)
            p_i = p_i + e1 * (1.0 - heading_decay_factor(np.abs(e1), a_s, c_s, h1))
            e2 = wrap_pi32(heading_c[idx] - p_i)
            p_i = p_i + e2 * (1.0 - heading_decay_factor(np.abs(e2), a_s, c_s, F32(h) - h1))
            dpsi[idx] = p_i - psi[idx]
        return dpsi


def _record_sample(rec: tuple[np.ndarray, ...], j: int, e: np.ndarray, n: np.ndarray,
                   up: np.ndarray | None, s: np.ndarray) -> None:
    """Write sample j of the (T, N) records from the (N,) positions (m) and along-path
    distances s (m), s kept non-decreasing; up None leaves the height record to the caller."""
    rec[0][j], rec[1][j] = e, n
    rec[3][j] = s
    if j:
        np.maximum(rec[3][j], rec[3][j - 1], out=rec[3][j])
    if up is not None:
        rec[2][j] = up


def _record_end(rec: tuple[np.ndarray, ...], e: np.ndarray, n: np.ndarray, up: np.ndarray,
                s: np.ndarray) -> None:
    """Write the last sample of the records from the final (N,) state (m)."""
    rec[0][-1], rec[1][-1], rec[2][-1] = e, n, up
    np.maximum(s, rec[3][-2], out=rec[3][-1])


class PropagatorCache:
    """FleetPropagators kept for reuse, keyed by the values they were built from.

    Building a FleetPropagator (stacked guidance tables, speed-profile tables) costs time, and
    its position buffers (`run(reuse_positions=True)`) save page faults only when reused. What
    it computes depends only on its vehicles, particle counts, step, profiles and speed law
    (tracking gains, acceleration limits; the schedules are arguments of each run), so one built
    from equal values (`ParticleVehicle.key`, the profiles' arrays; never identity) serves
    again; beyond `size` entries the least recently used one is dropped. The owner (a filter,
    the tracker of a run, a benchmark) passes it explicitly: there is no module-level cache.
    """

    def __init__(self, size: int = 8, engine: str = "compiled"):
        if size < 1:
            raise ValueError(f"cache size must be >= 1, got {size!r}")
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
        self.size = int(size)
        self.engine = engine
        """The engine of the propagators it builds (the benchmark's baseline uses "numpy")."""
        self._entries: list[tuple[tuple, FleetPropagator]] = []
        """(key, propagator), least recently used first."""

    def __len__(self) -> int:
        return len(self._entries)

    def get(self, vehicles: list[ParticleVehicle], counts, h: float,
            profiles: list[SpeedProfile], tracking: TrackingGains | None = None,
            max_accel: list[float] | None = None) -> FleetPropagator:
        """A FleetPropagator(vehicles, counts, h, profiles, tracking, max_accel, self.engine):
        the cached one built from equal values, else a new one (then cached)."""
        key = (tuple(v.key for v in vehicles), tuple(int(c) for c in counts), float(h),
               tuple(map(_profile_key, profiles)), tracking,
               None if max_accel is None else tuple(map(float, max_accel)))
        # a linear scan of a few entries compares the keys without hashing them: comparing a
        # vehicle's key with itself stops at identity, hashing it would walk its arrays' bytes
        for i in range(len(self._entries) - 1, -1, -1):
            if self._entries[i][0] == key:
                entry = self._entries.pop(i)
                self._entries.append(entry)
                return entry[1]
        prop = FleetPropagator(list(vehicles), counts, h, list(profiles), tracking,
                               None if max_accel is None else list(max_accel), self.engine)
        self._entries.append((key, prop))
        if len(self._entries) > self.size:
            del self._entries[0]
        return prop


def _profile_key(p: SpeedProfile) -> tuple:
    """A SpeedProfile's value as a hashable key (its arrays are 1-D float64 by construction)."""
    return p.s_m.tobytes(), p.v_mps.tobytes()
