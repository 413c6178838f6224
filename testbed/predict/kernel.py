"""The propagator's model steps compiled with numba: `FleetPropagator`'s arithmetic, particle by
particle, in blocks that stay in the cache.

`testbed.predict.propagate.FleetPropagator._integrate` (numpy, one array operation per term
over all particles) is the readable reference; this module computes the same float32
operations in the same order, per particle, so the two differ only where a transcendental
function is evaluated (here `testbed.predict.trig32`'s polynomials and the C library's exp,
there numpy's): by float32 rounding, which tests/test_predict_kernel.py bounds. The data are
packed by `testbed.predict.compiled` (rows of 2-D float32 arrays, named by the constants
below); every array is indexed [row, particle].

Structure of one model step for the particles b0..b1 (`guide_step`, then under schedule
tracking `track`, the speed law, then `move_step`): loops without calls or rare branches,
which LLVM vectorises, and for the few particles that switch legs, saturate the heading rate
or the speed channel's limits, scalar loops with the exact solutions of testbed.predict.model and speed_channel. Loops over a
block run over unsigned indices (`range(np.uint64(b0), np.uint64(b1))`): with a signed start
numba tests each index for wraparound and LLVM does not vectorise the loop (6x slower here).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from testbed.predict import threads  # noqa: F401  (the threading layer, before any parallel loop)
from testbed.predict.trig32 import asin32, atan32, sincos32

F32 = np.float32
JIT = dict(cache=True, error_model="numpy", nogil=True)
BLOCK = 512
"""Particles advanced together through all steps (their rows fit the cache)."""

# rows of the state S (float32)
E, NO, UP, CL, PSI, V, VC, DE, DN, SN, CS, GE, GN, GIE, GIN, DBE, DBN, HWE, HWN, WE, WN = range(21)
N_STATE = 21
# rows of the leg cache L (float32; the same rows index the per-leg table)
SE, SNN, UE, UN, LEN, LSW, CHI, S0, Z0, DZ = range(10)
N_LEG = 10
# rows of the per-particle constants C (float32): as the reference's operations use them
(LEAD_H, OMLH, LHR, LIN, THR, NEG_A, RATE, INV_C, CH, WMAG, WPHI, KAP, DEC, AV, VCONST, TOFF,
 P11, P12, P21, P22, VMIN, VMAX, ASTEP) = range(23)
N_CONST = 23
# rows of the float64 constants C64: the speed channel's limits and lag in float64
AV64, ACC64, DEC64 = range(3)
# rows of the per-step scratch W (float32)
HEAD, ALT, SLEAD, VCMD, FRAC, HOLD, DPSI, VMEAN, V0 = range(9)
N_WORK = 9
# rows of the per-step flags Fl (uint8)
F_SW, F_SAT, F_LIM = range(3)

_ZERO, _HALF, _ONE = F32(0.0), F32(0.5), F32(1.0)
_TWO_PI, _PI, _INV_TWO_PI = F32(2 * np.pi), F32(np.pi), F32(1 / (2 * np.pi))
_ERROR_FLOOR = F32(1e-30)


@nb.njit(inline="always", **JIT)
def _wrap(x):
    """model.wrap_pi32 of one float32 angle."""
    return x - _TWO_PI * np.floor((x + _PI) * _INV_TWO_PI)


@nb.njit(inline="always", **JIT)
def _decay(ab, neg_a, thr, inv_c, ch, hh):
    """model.heading_decay_factor of one error |e| = ab over a step hh (s): thr = c / a,
    inv_c = 1 / c, ch = c hh, neg_a = -a, each as the reference's operations round them."""
    t1 = min(max((ab - thr) * inv_c, _ZERO), hh)
    left = min(ab, max(ab - ch, thr))
    return left / max(ab, _ERROR_FLOOR) * F32(math.exp(neg_a * (hh - t1)))


@nb.njit(inline="always", **JIT)
def _heading(chi, ue, un, rel_e, rel_n, v, wmag, wphi, cfg):
    """StackedGuidance._heading for one particle: the law's heading command (rad). Without
    branches: in calm air (wmag = 0) the crab term is asin(0) = 0 exactly, and the clip of the
    crab ratio acts only where the reference's does (StackedGuidance.crab_clip)."""
    cross = rel_e * un - rel_n * ue
    course = chi - cfg.gain * atan32(cfg.k_path * cross)
    w_right = wmag * sincos32(course + wphi)[1]
    r = min(max(w_right / max(v, cfg.v_floor), -cfg.crab_max), cfg.crab_max)
    return course - asin32(r)


@nb.njit(**JIT)
def record(b0, b1, j, S, L, rec_e, rec_n, rec_u, rec_s, with_up):
    """Sample j of the records: positions and along-path distance on the cached legs (made
    non-decreasing), as propagate._record_sample."""
    for i in range(np.uint64(b0), np.uint64(b1)):
        e, n = S[E, i], S[NO, i]
        rec_e[j, i] = e
        rec_n[j, i] = n
        along = (e - L[SE, i]) * L[UE, i] + (n - L[SNN, i]) * L[UN, i]
        s = L[S0, i] + min(max(along, _ZERO), L[LEN, i])
        rec_s[j, i] = max(s, rec_s[j - 1, i]) if j > 0 else s
        if with_up:
            rec_u[j, i] = S[UP, i]


@nb.njit(**JIT)
def _advance(i, end_e, end_n, L, gleg, T):
    """StackedGuidance._advance for particle i: its next leg, and on while (end_e, end_n) is
    past that one's end plane too."""
    for _ in range(T.shape[1]):
        g = gleg[i] + 1
        gleg[i] = g
        for r in range(N_LEG):
            L[r, i] = T[r, g]
        a = (end_e - L[SE, i]) * L[UE, i] + (end_n - L[SNN, i]) * L[UN, i]
        if a < L[LSW, i]:
            return


@nb.njit(**JIT)
def guide_step(b0, b1, S, L, gleg, T, C, W, Fl, table, cfg):
    """StackedGuidance.__call__ at each particle's lead point with the step's displacement:
    W[HEAD], W[ALT], W[SLEAD] the commands and along-path distance, W[VCMD] the profile's speed
    there (speed hold: the command); Fl[F_SW], W[FRAC], W[HOLD] the particles that switch legs
    inside the step, where, and their old leg's heading command."""
    n_sw = 0
    for i in range(np.uint64(b0), np.uint64(b1)):
        lh = C[LEAD_H, i]
        de, dn = S[DE, i], S[DN, i]
        east = S[E, i] + de * lh
        north = S[NO, i] + dn * lh
        along = (east - L[SE, i]) * L[UE, i] + (north - L[SNN, i]) * L[UN, i]
        test = along + (de * L[UE, i] + dn * L[UN, i]) * C[OMLH, i]
        sw = test >= L[LSW, i]
        Fl[F_SW, i] = sw
        W[FRAC, i] = test  # the along-leg distance at the end of the step, for the switch below
        n_sw += sw
    if n_sw:
        for i in range(np.uint64(b0), np.uint64(b1)):
            if Fl[F_SW, i]:
                _switch(i, S, L, gleg, T, C, W, cfg)
    flat = cfg.flat
    for i in range(np.uint64(b0), np.uint64(b1)):
        east = S[E, i] + S[DE, i] * C[LEAD_H, i]
        north = S[NO, i] + S[DN, i] * C[LEAD_H, i]
        rel_e = east - L[SE, i]
        rel_n = north - L[SNN, i]
        along = rel_e * L[UE, i] + rel_n * L[UN, i]
        W[HEAD, i] = _heading(L[CHI, i], L[UE, i], L[UN, i], rel_e, rel_n, S[V, i], C[WMAG, i],
                              C[WPHI, i], cfg)
        clipped = min(max(along, _ZERO), L[LEN, i])
        s = L[S0, i] + clipped
        W[SLEAD, i] = s
        alt = L[Z0, i] + (clipped / L[LEN, i]) * L[DZ, i]
        W[ALT, i] = L[Z0, i] if flat else alt
    if cfg.has_table:
        for i in range(np.uint64(b0), np.uint64(b1)):
            W[VCMD, i] = table[np.intp(W[SLEAD, i] * cfg.inv_ds + C[TOFF, i])]
    else:
        for i in range(np.uint64(b0), np.uint64(b1)):
            W[VCMD, i] = C[VCONST, i]


@nb.njit(**JIT)
def _switch(i, S, L, gleg, T, C, W, cfg):
    """A particle whose step ends past its leg's end plane: the fraction of the step at the
    crossing (W[FRAC]), the old leg's heading command (W[HOLD]), then the leg switch."""
    lh = C[LEAD_H, i]
    de, dn = S[DE, i], S[DN, i]
    east = S[E, i] + de * lh
    north = S[NO, i] + dn * lh
    rel_e = east - L[SE, i]
    rel_n = north - L[SNN, i]
    a_lead = rel_e * L[UE, i] + rel_n * L[UN, i]
    a_end = W[FRAC, i]
    a_start = a_lead - (a_end - a_lead) * C[LHR, i]
    frac = (L[LEN, i] - a_start) / max(a_end - a_start, cfg.min_step_along)
    W[FRAC, i] = min(max(frac, _ZERO), _ONE)
    W[HOLD, i] = _heading(L[CHI, i], L[UE, i], L[UN, i], rel_e, rel_n, S[V, i], C[WMAG, i],
                          C[WPHI, i], cfg)
    _advance(i, east + de * C[OMLH, i], north + dn * C[OMLH, i], L, gleg, T)


@nb.njit(inline="always", **JIT)
def track_law(v_prof, s_plan, s, gain, dv_max, v_min, v_max, v_prev, a_step):
    """schedule_tracking.tracking_command for one particle, in float32 and in its order:
    corr = clip(gain (s_plan - s), -dv_max, dv_max), v = clip(v_prof + corr, v_min, v_max),
    then clip(v, v_prev - a_step, v_prev + a_step), a_step = a_max h (inf: no rate limit).
    Every argument is float32 as tracking_command rounds it (gain, dv_max and the limits as
    numpy rounds a Python float combined with float32 arrays). tests/test_predict_kernel.py
    checks it bit for bit against tracking_command."""
    corr = min(max(gain * (s_plan - s), -dv_max), dv_max)
    v = min(max(v_prof + corr, v_min), v_max)
    return min(max(v, v_prev - a_step), v_prev + a_step)


@nb.njit(**JIT)
def track(b0, b1, k, s_plan, vid, S, C, W, cfg):
    """The schedule-tracking command of step k: W[VCMD] (the profile's speed at the lead point,
    from `guide_step`) becomes `track_law` of it, the vehicle's planned distance s_plan[k, vid]
    ((n_steps, V) float32, FleetPropagator.s_plan_table), W[SLEAD] and the last command S[VC]."""
    gain, dv_max = cfg.track_gain, cfg.track_dv_max
    for i in range(np.uint64(b0), np.uint64(b1)):
        W[VCMD, i] = track_law(W[VCMD, i], s_plan[k, vid[i]], W[SLEAD, i], gain, dv_max,
                               C[VMIN, i], C[VMAX, i], S[VC, i], C[ASTEP, i])


@nb.njit(**JIT)
def move_step(b0, b1, k, S, L, C, C64, W, Fl, gust, cfg):
    """One model step with the commands of `guide_step` and the speed command W[VCMD]: heading
    and speed lags, the altitude transition (unless the paths are level), position, wind."""
    n_fix = 0
    for i in range(np.uint64(b0), np.uint64(b1)):
        err = W[HEAD, i] - S[PSI, i]
        W[DPSI, i] = err * C[LIN, i]
        sat = abs(err) > C[THR, i]
        Fl[F_SAT, i] = sat
        v0, v_c = S[V, i], W[VCMD, i]
        W[V0, i] = v0
        dv = v0 - v_c
        W[VMEAN, i] = v_c + dv * C[KAP, i]
        S[V, i] = v_c + dv * C[DEC, i]
        S[VC, i] = v_c
        lim = C64[ACC64, i] if dv < _ZERO else C64[DEC64, i]  # inf: no limit
        limited = np.float64(C[AV, i] * abs(dv)) > lim
        Fl[F_LIM, i] = limited
        n_fix += sat + limited + Fl[F_SW, i]
        # on level paths this is overwritten by `finish`'s closed form (no branch here)
        dh = S[UP, i] - W[ALT, i]
        S[UP, i] = W[ALT, i] + (C[P11, i] * dh + C[P12, i] * S[CL, i])
        S[CL, i] = C[P21, i] * dh + C[P22, i] * S[CL, i]
    if n_fix:
        for i in range(np.uint64(b0), np.uint64(b1)):
            if Fl[F_SAT, i] or Fl[F_SW, i] or Fl[F_LIM, i]:
                _fix(i, S, C, C64, W, Fl, cfg)
    knot = gust.start[k]
    if knot >= 0:
        for i in range(np.uint64(b0), np.uint64(b1)):
            _gust_knot(i, knot, S, gust)
    half_h = cfg.half_h
    for i in range(np.uint64(b0), np.uint64(b1)):
        psi = S[PSI, i] + W[DPSI, i]
        S[PSI, i] = psi
        sn1, cs1 = sincos32(psi)
        v_mean_hh = W[VMEAN, i] * half_h
        w_e, w_n = S[GIE, i], S[GIN, i]  # without gust: h wind, and no change (DB = 0)
        S[GIE, i] = w_e + S[DBE, i]
        S[GIN, i] = w_n + S[DBN, i]
        de = v_mean_hh * (S[SN, i] + sn1) + w_e
        dn = v_mean_hh * (S[CS, i] + cs1) + w_n
        S[DE, i] = de
        S[DN, i] = dn
        S[E, i] = S[E, i] + de
        S[NO, i] = S[NO, i] + dn
        S[SN, i] = sn1
        S[CS, i] = cs1


@nb.njit(**JIT)
def _fix(i, S, C, C64, W, Fl, cfg):
    """The exact solutions for particle i where the linear ones of `move_step` do not hold:
    rate-limited heading (FleetPropagator._heading_change), a step split at a leg switch, the
    speed channel's acceleration limits (speed_channel._rate_limited_speed, float64)."""
    h = cfg.h
    if Fl[F_SAT, i]:
        e_s = _wrap(W[HEAD, i] - S[PSI, i])
        ab = abs(e_s)
        W[DPSI, i] = e_s * (_ONE - _decay(ab, C[NEG_A, i], C[THR, i], C[INV_C, i], C[CH, i], h))
    if Fl[F_SW, i]:
        c, p0 = C[RATE, i], S[PSI, i]
        h1 = W[FRAC, i] * h
        e1 = _wrap(W[HOLD, i] - p0)
        p_i = p0 + e1 * (_ONE - _decay(abs(e1), C[NEG_A, i], C[THR, i], C[INV_C, i], c * h1, h1))
        h2 = h - h1
        e2 = _wrap(W[HEAD, i] - p_i)
        p_i = p_i + e2 * (_ONE - _decay(abs(e2), C[NEG_A, i], C[THR, i], C[INV_C, i], c * h2, h2))
        W[DPSI, i] = p_i - p0
    if Fl[F_LIM, i]:
        v0, v_c = np.float64(W[V0, i]), np.float64(W[VCMD, i])
        a_v = C64[AV64, i]
        lim = C64[ACC64, i] if v0 < v_c else C64[DEC64, i]
        gap = v_c - v0
        sgn, e = (1.0 if gap > 0 else -1.0), abs(gap)
        hd = cfg.h64
        t1 = min((e - lim / a_v) / lim, hd)
        left = e - lim * t1  # |v_c - v| when the limit lets go (lim / a_v), or at h
        rest = hd - t1
        w_end = left * math.exp(-a_v * rest)
        w_sum = e * t1 - 0.5 * lim * t1 * t1 - left * math.expm1(-a_v * rest) / a_v
        S[V, i] = F32(v_c - sgn * w_end)
        W[VMEAN, i] = F32(v_c - sgn * (w_sum / hd))


@nb.njit(**JIT)
def _gust_knot(i, knot, S, gust):
    """GustWind._next_knot for particle i: the gust at the next knot (exact OU transition, in
    float64 as the reference; an anisotropic gust's normals turned from the heading's axes to
    east and north in float32 as `wind.heading_to_enu`) and the wind-plus-gust displacement
    per step until the next."""
    vi = gust.vid[i]
    ge, gn = S[GE, i], S[GN, i]
    dec, q = gust.dec[knot, vi], gust.q[knot, vi]
    x_e, x_n = gust.xi[knot, 0, i], gust.xi[knot, 1, i]
    if gust.aniso:  # along and across the heading at the step's start (wind.heading_to_enu)
        across = gust.cross[i] * x_n
        x_e, x_n = x_e * S[SN, i] + across * S[CS, i], x_e * S[CS, i] - across * S[SN, i]
    gb_e = F32(dec * np.float64(ge) + q * np.float64(x_e))
    gb_n = F32(dec * np.float64(gn) + q * np.float64(x_n))
    hs = gust.h_span[knot]
    db_e = (gb_e - ge) * hs
    db_n = (gb_n - gn) * hs
    S[GIE, i] = ge * gust.h + S[HWE, i] + db_e * _HALF
    S[GIN, i] = gn * gust.h + S[HWN, i] + db_n * _HALF
    S[DBE, i] = db_e
    S[DBN, i] = db_n
    S[GE, i] = gb_e
    S[GN, i] = gb_n


@nb.njit(**JIT)
def start(S, L, gleg, T, h):
    """Fill the leg cache from each particle's global leg and the derived state rows: sin and
    cos of the heading, the wind's displacement per step h (s) and the displacement of the
    step before (the first lead point's), as FleetPropagator._integrate starts."""
    for i in range(S.shape[1]):
        for r in range(N_LEG):
            L[r, i] = T[r, gleg[i]]
        sn, cs = sincos32(S[PSI, i])
        S[SN, i], S[CS, i] = sn, cs
        S[HWE, i] = S[WE, i] * h
        S[HWN, i] = S[WN, i] * h
        S[GIE, i], S[GIN, i] = S[HWE, i], S[HWN, i]  # the steady wind's step, until a gust knot
        S[DBE, i], S[DBN, i] = _ZERO, _ZERO
        S[DE, i] = (S[V, i] * sn + S[WE, i] + S[GE, i]) * h
        S[DN, i] = (S[V, i] * cs + S[WN, i] + S[GN, i]) * h


@nb.njit(parallel=True, **JIT)
def run_steps(S, L, gleg, T, C, C64, W, Fl, table, gust, s_plan, cfg, n_steps, every,
              rec_e, rec_n, rec_u, rec_s):
    """All n_steps model steps, block by block: the command is the profile's speed (speed
    hold) or, when cfg.tracking, the schedule law on s_plan (n_steps, V) float32 (`track`);
    every > 0 records every every-th step (before its guidance) into rec_* (T, N)."""
    n = S.shape[1]
    for b in nb.prange((n + BLOCK - 1) // BLOCK):
        b0 = b * BLOCK
        b1 = min(b0 + BLOCK, n)
        for k in range(n_steps):
            if every > 0 and k % every == 0:
                record(b0, b1, k // every, S, L, rec_e, rec_n, rec_u, rec_s, not cfg.flat)
            guide_step(b0, b1, S, L, gleg, T, C, W, Fl, table, cfg)
            if cfg.tracking:
                track(b0, b1, k, s_plan, gust.vid, S, C, W, cfg)
            move_step(b0, b1, k, S, L, C, C64, W, Fl, gust, cfg)


@nb.njit(**JIT)
def finish(S, L, gleg, T, with_rec, rec_e, rec_n, rec_u, rec_s, flat, z_cmd, dz0, climb0,
           vert_rows, vert_final, vid):
    """The end of a run (FleetPropagator.run after the steps): on level paths the height and
    climb in closed form, Phi^k (dz0, climb0) about z_cmd (N,), into the records too; with
    records the leg switches up to the final position and the last sample; psi wrapped."""
    n = S.shape[1]
    n_rec = rec_e.shape[0] if with_rec else 0
    for i in range(n):
        if flat:
            vi = vid[i]
            d0, c0, zc = dz0[i], climb0[i], z_cmd[i]
            for j in range(n_rec - 1):
                rec_u[j, i] = zc + (vert_rows[j, 0, vi] * d0 + vert_rows[j, 1, vi] * c0)
            S[UP, i] = zc + (vert_final[0, vi] * d0 + vert_final[1, vi] * c0)
            S[CL, i] = vert_final[2, vi] * d0 + vert_final[3, vi] * c0
        S[PSI, i] = _wrap(S[PSI, i])
        if with_rec:
            e, nn = S[E, i], S[NO, i]
            along = (e - L[SE, i]) * L[UE, i] + (nn - L[SNN, i]) * L[UN, i]
            if along >= L[LSW, i]:
                _advance(i, e, nn, L, gleg, T)
            j = n_rec - 1
            rec_e[j, i], rec_n[j, i], rec_u[j, i] = e, nn, S[UP, i]
            along = (e - L[SE, i]) * L[UE, i] + (nn - L[SNN, i]) * L[UN, i]
            s = L[S0, i] + min(max(along, _ZERO), L[LEN, i])
            rec_s[j, i] = max(s, rec_s[j - 1, i]) if j > 0 else s
