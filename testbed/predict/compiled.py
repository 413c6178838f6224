"""The compiled propagation of a `FleetPropagator` (`run_compiled`): its constants and a
`ParticleState` packed into the arrays of testbed/predict/kernel.py, the steps, the results
unpacked again.

Every constant is stored as the float32 (or float64) value the reference's numpy operation
uses: a Python float combined with a float32 array is rounded to float32 first (numpy's weak
scalars), a per-vehicle constant that differs between vehicles is already a float32 array.
So the kernel's operations are the reference's, bit for bit, apart from its transcendental
functions.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from testbed.errors import InternalError
from testbed.predict import kernel as K
from testbed.predict.model import F32, ParticleState, ProcessNoise, altitude_transition
from testbed.predict.stacked_guidance import (AIRSPEED_FLOOR_MPS, CRAB_RATIO_MAX,
                                              MIN_STEP_ALONG_M)
from testbed.schedule_tracking import TrackingGains


class KernelConfig(NamedTuple):
    """Scalars of a propagation (float32 unless named 64; bools select code paths)."""

    h: np.float32
    h64: float
    half_h: np.float32
    gain: np.float32
    k_path: np.float32
    inv_ds: np.float32
    v_floor: np.float32
    crab_max: np.float32
    min_step_along: np.float32
    calm: bool
    crab_clip: bool
    flat: bool
    limited: bool
    gust_on: bool
    has_table: bool
    tracking: bool
    track_gain: np.float32
    track_dv_max: np.float32


class GustData(NamedTuple):
    """The gust of one run (`wind.GustWind`'s data): start (n_steps,) int64 the knot interval
    that starts at each step or -1; dec, q (K, V) float64 the OU transition's decay and noise
    std per interval and vehicle; xi (K, 2, N) float32 its normals (`wind.gust_plan`); h_span
    (K,) float32 h / span; h float32 the step (s); vid (N,) int64 each particle's vehicle;
    aniso: whether the normals are along and across the heading (an anisotropic gust) rather
    than east and north; cross (N,) float32 each particle's cross-heading std over its
    along-heading one (read only when aniso)."""

    start: np.ndarray
    dec: np.ndarray
    q: np.ndarray
    xi: np.ndarray
    h_span: np.ndarray
    h: np.float32
    vid: np.ndarray
    aniso: bool
    cross: np.ndarray


class Constants(NamedTuple):
    """What a propagator hands to every run: C (N_CONST, N) float32, C64 (3, N) float64, the
    per-leg table T (N_LEG, legs) float32, the profile table (float32), the config."""

    C: np.ndarray
    C64: np.ndarray
    T: np.ndarray
    table: np.ndarray
    cfg: KernelConfig


def _row(value, n: int, dtype=F32) -> np.ndarray:
    """A constant as the reference's operations use it: a Python float (rounded to dtype) or
    an (n,) array, as an (n,) array of dtype."""
    return np.broadcast_to(np.asarray(value, dtype=dtype), (n,))


def constants(prop, profile_ds_m: float) -> Constants:
    """The per-propagator constants of a `FleetPropagator` (its heading lag, speed lag,
    altitude transition, guidance, speed profiles and speed law)."""
    g, lag, n = prop.guid, prop.speed_lag, int(prop.counts.sum())
    C = np.empty((K.N_CONST, n), dtype=F32)
    lead_h, rate, a_psi = prop.lead_h, prop.rate, prop.a_psi
    for row, val in ((K.LEAD_H, lead_h), (K.OMLH, 1.0 - lead_h), (K.LHR, lead_h / (1.0 - lead_h)),
                     (K.LIN, prop.lin), (K.THR, prop.thr), (K.NEG_A, -a_psi), (K.RATE, rate),
                     (K.INV_C, 1.0 / rate), (K.CH, rate * prop.h), (K.WMAG, g.wmag),
                     (K.WPHI, g.wphi), (K.KAP, lag.kap), (K.DEC, lag.dec), (K.AV, lag.a_v)):
        C[row] = _row(val, n)
    C[K.VCONST] = 0.0 if prop.v_const is None else prop.v_const
    C[K.TOFF] = 0.0 if prop.t_off is None else prop.t_off
    for row, val in zip((K.P11, K.P12, K.P21, K.P22), prop.phi):
        C[row] = _row(val, n)
    # the schedule law's limits, and its rate limit a_max h as tracking_command forms it
    C[K.VMIN], C[K.VMAX] = _row(prop.v_min, n), _row(prop.v_max, n)
    C[K.ASTEP] = _row(prop.a_max, n) * F32(prop.h)
    C64 = np.empty((3, n))
    # the reference compares a_v |dv| (float32) with np.where(dv < 0, a_max, d_max): float64
    # when the limits are Python floats, float32 when they differ between vehicles
    for row, val in ((K.AV64, lag.a_v), (K.ACC64, lag.accel_max), (K.DEC64, lag.decel_max)):
        C64[row] = _row(val, n, np.float64) if isinstance(val, float) else val
    tab = g._tab
    names = ("se", "sn", "ue", "un", "L", "Lsw", "chi", "s0", "z0", "dz")
    T = np.ascontiguousarray(np.stack([tab[k] for k in names]), dtype=F32)
    cfg = KernelConfig(F32(prop.h), float(prop.h), F32(0.5 * prop.h), F32(g.gain), F32(g.k_path),
                       F32(1.0 / profile_ds_m), F32(AIRSPEED_FLOOR_MPS), F32(CRAB_RATIO_MAX),
                       F32(MIN_STEP_ALONG_M), g.calm, g.crab_clip, g.flat, lag.limited, False,
                       prop.table is not None, *_law(prop.tracking))
    table = prop.table if prop.table is not None else np.zeros(1, dtype=F32)
    return Constants(C, C64, T, table, cfg)


def _law(gains: TrackingGains | None) -> tuple[bool, np.float32, np.float32]:
    """KernelConfig's tracking, track_gain, track_dv_max: the gains as tracking_command rounds
    them (float32), or speed hold (False, 0, 0)."""
    if gains is None:
        return False, F32(0.0), F32(0.0)
    return True, F32(gains.gain_per_s), F32(gains.max_correction_mps)


def state(st: ParticleState) -> np.ndarray:
    """(N_STATE, N) float32 rows of the state (the derived rows are set by `kernel.start`)."""
    S = np.empty((K.N_STATE, len(st)), dtype=F32)
    for row, a in ((K.E, st.east), (K.NO, st.north), (K.UP, st.up), (K.CL, st.climb),
                   (K.PSI, st.psi), (K.V, st.v), (K.VC, st.v_cmd), (K.GE, st.gust_e),
                   (K.GN, st.gust_n), (K.WE, st.wind_e), (K.WN, st.wind_n)):
        S[row] = a
    return S


def gust(noises: list[ProcessNoise], counts: np.ndarray, h: float, n_steps: int, plan) -> GustData:
    """The gust data of a run from `wind.gust_plan`'s result `plan` (None: no gust)."""
    vid = np.repeat(np.arange(len(noises)), counts)
    start = np.full(max(n_steps, 1), -1, dtype=np.int64)
    if plan is None:
        empty = np.zeros((0, len(noises)))
        return GustData(start, empty, empty, np.zeros((0, 2, 1), dtype=F32),
                        np.zeros(0, dtype=F32), F32(h), vid, False, np.zeros(1, dtype=F32))
    knots, xi, cross = plan[0], plan[1], plan[4]
    span = np.diff(knots).astype(float)[:, None]
    sig = np.asarray([nz.gust_sigma if nz.gust_on else 0.0 for nz in noises])
    tau = np.asarray([nz.gust_tau for nz in noises])
    dec = np.exp(-span * h / tau)
    q = sig * np.sqrt(1.0 - dec * dec)
    start[knots[:-1]] = np.arange(len(knots) - 1)
    h_span = np.asarray([F32(h / s) for s in np.diff(knots)], dtype=F32)
    aniso = cross is not None
    cross = np.ascontiguousarray(cross, dtype=F32) if aniso else np.zeros(1, dtype=F32)
    return GustData(start, dec, q, np.ascontiguousarray(xi), h_span, F32(h), vid, aniso, cross)


def vertical(vehicles, counts, h: float, n_steps: int, n_rec: int, every: int):
    """The closed-form altitude coefficients (propagate's `_vertical_closed_form`): rows (n_rec,
    2, V) float32 of Phi(h)^(j every) for the records, and (4, V) float32 Phi(h)^n_steps."""
    mats = np.stack([altitude_transition(v.params.a_h, v.params.a_hdot, h) for v in vehicles])
    rows = np.empty((max(n_rec, 1), 2, len(vehicles)), dtype=F32)
    if n_rec:
        step = np.linalg.matrix_power(mats, every)
        p = np.broadcast_to(np.eye(2), mats.shape).copy()
        for j in range(n_rec):
            rows[j, 0], rows[j, 1] = p[:, 0, 0], p[:, 0, 1]
            p = p @ step
    fin = np.linalg.matrix_power(mats, n_steps)
    final = np.stack([fin[:, 0, 0], fin[:, 0, 1], fin[:, 1, 0], fin[:, 1, 1]]).astype(F32)
    return rows, final


def unpack(S: np.ndarray, st: ParticleState) -> None:
    """Write the kernel's state rows back into st (fresh arrays)."""
    st.east, st.north, st.up, st.climb = (S[r].copy() for r in (K.E, K.NO, K.UP, K.CL))
    st.psi, st.v, st.v_cmd = (S[r].copy() for r in (K.PSI, K.V, K.VC))
    st.gust_e, st.gust_n = S[K.GE].copy(), S[K.GN].copy()


def run_compiled(prop, st: ParticleState, n_steps: int, plan, rec, sample_every, s_plan) -> None:
    """FleetPropagator.run's propagation by the compiled kernel: advances st in place (its
    leg, v_cmd and gust too) and fills the records rec (None, or the (T, N) east, north, up
    and s arrays of `run`). plan: `wind.gust_plan`'s; s_plan: None (speed hold) or
    `s_plan_table`'s (n_steps, V) float32 (schedule tracking: the kernel's `track_law`, equal to
    `tracking_command`). Either way the steps are one compiled call."""
    kc = prop.kernel_constants()
    g, cfg, n = prop.guid, kc.cfg, len(st)
    cfg = cfg._replace(gust_on=plan is not None)
    S = state(st)
    L = np.empty((K.N_LEG, n), dtype=F32)
    gleg = (g.first[g.vid] + np.asarray(st.leg, dtype=np.int64)).astype(np.int64)
    K.start(S, L, gleg, kc.T, cfg.h)
    gd = gust([v.noise for v in prop.vehicles], prop.counts, prop.h, n_steps, plan)
    if cfg.flat:
        z_cmd = L[K.Z0].copy()
        dz0, climb0 = S[K.UP] - z_cmd, S[K.CL].copy()
    W = np.empty((K.N_WORK, n), dtype=F32)
    Fl = np.zeros((3, n), dtype=np.uint8)
    every = 0 if rec is None else int(sample_every)
    recs = rec if rec is not None else (np.empty((1, 1), dtype=F32),) * 4
    args = (S, L, gleg, kc.T, kc.C, kc.C64, W, Fl, kc.table)
    if cfg.tracking != (s_plan is not None):
        raise InternalError("the planned distances s_plan are given exactly under schedule tracking")
    s_plan = np.zeros((1, 1), dtype=F32) if s_plan is None else np.ascontiguousarray(s_plan, dtype=F32)
    K.run_steps(*args, gd, s_plan, cfg, n_steps, every, *recs)
    if cfg.flat:
        rows, final = vertical(prop.vehicles, prop.counts, prop.h, n_steps,
                               recs[0].shape[0] if rec is not None else 0, every or 1)
    else:
        z_cmd = dz0 = climb0 = S[K.UP]
        rows, final = np.zeros((1, 2, 1), dtype=F32), np.zeros((4, 1), dtype=F32)
    K.finish(S, L, gleg, kc.T, rec is not None, *recs, cfg.flat, z_cmd, dz0, climb0, rows,
             final, gd.vid)
    unpack(S, st)
    st.leg = gleg - g.first[g.vid]
