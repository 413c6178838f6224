"""The particles' wind per model step: each particle's steady wind sample plus, in the
"gauss_markov" mode of `ProcessNoise`, a horizontal Gauss-Markov (Ornstein-Uhlenbeck) gust.

Used by `testbed.predict.propagate.FleetPropagator.run`: `gust_plan` draws the gust's random
numbers for a run (from each vehicle's own Generator), `SteadyWind` or `GustWind` gives each
step's wind displacement (m).
"""

from __future__ import annotations

import numpy as np

from testbed.predict.model import F32, ParticleState, ProcessNoise


def heading_to_enu(along: np.ndarray, across: np.ndarray, sn, cs) -> tuple[np.ndarray, np.ndarray]:
    """East and north components of a horizontal vector given along a direction (sine sn and
    cosine cs of its heading from north, scalars or arrays) and across it, to the right."""
    return along * sn + across * cs, along * cs - across * sn


def gust_plan(noises: list[ProcessNoise], counts: np.ndarray, h: float, n_steps: int,
              rngs: list[np.random.Generator]):
    """The gust's knots and the normals of its transitions for a run of n_steps steps of h (s),
    or None when no gust is on.

    Args:
        noises: (V) each vehicle's noise; counts: (V,) its particles; rngs: (V) its Generator.

    Returns (knots, xi, sig, tau, cross): the knot steps (K+1 ints, 0 first, n_steps last),
    xi (K, 2, N) float32 standard normals of the K knot-to-knot transitions, drawn from each
    vehicle's own Generator (zeros for a vehicle without gust), sig (N,) the stationary gust
    std along the heading (m/s, 0 without gust), tau (N,) its correlation time (s), and cross:
    None when every vehicle's gust is isotropic (xi then east and north), else (N,) float32
    each particle's cross-heading std over sig (xi then along and across the heading).
    """
    if not any(nz.gust_on for nz in noises):
        return None
    step = max(1, int(round(noises[0].gust_step_s / h)))
    knots = list(range(0, n_steps, step)) + [n_steps]
    n_int = len(knots) - 1
    xi = []
    for nz, m, rng in zip(noises, counts, rngs):
        if nz.gust_on:
            xi.append(rng.standard_normal((n_int, 2, int(m)), dtype=F32))
        else:
            xi.append(np.zeros((n_int, 2, int(m)), dtype=F32))
    xi = np.concatenate(xi, axis=2)
    sig = np.repeat(np.asarray([nz.gust_sigma if nz.gust_on else 0.0 for nz in noises]), counts)
    tau = np.repeat(np.asarray([nz.gust_tau for nz in noises]), counts)
    cross = None
    if any(nz.gust_cross_factor != 1.0 for nz in noises):
        cross = np.repeat(np.asarray([nz.gust_cross_factor for nz in noises], dtype=F32), counts)
    return knots, xi, sig, tau, cross


class SteadyWind:
    """Each particle's wind displacement per step when no gust is on: h (wind_e, wind_n).

    Attributes:
        gust_e, gust_n: (N,) float32 gust (m/s), unchanged (the state's).
    """

    def __init__(self, st: ParticleState, h: float):
        self.gust_e, self.gust_n = st.gust_e, st.gust_n
        self._step = (st.wind_e * F32(h), st.wind_n * F32(h))

    def step(self, k: int, sn: np.ndarray, cs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N,) float32 east and north displacement (m) of wind over step k (the headings'
        sine and cosine sn, cs (N,) are not needed without gust)."""
        return self._step


class GustWind:
    """Each particle's wind-plus-gust displacement per step, with a Gauss-Markov gust.

    The gust takes an exact OU transition from knot to knot (`gust_plan`); in
    between it is linear, so the wind-plus-gust displacement of step k_a + j is
    h (wind + g_a) + db (j + 1/2), db the gust's change per step times h. With an
    anisotropic gust (`cross` not None) each transition's innovation is drawn along and
    across the particle's heading at the knot, with stds sig and cross sig: on a straight
    leg the gust is then stationary with those stds along and across the path.

    Args:
        st: the state at the start (wind and gust (N,) float32, m/s).
        h: model step (s).
        knots, xi, sig, tau, cross: as `gust_plan` returns them.

    Attributes:
        gust_e, gust_n: (N,) float32 gust (m/s) at the latest knot reached: after the last
            step, the gust at the end.
    """

    def __init__(self, st: ParticleState, h: float, knots: list[int], xi: np.ndarray,
                 sig: np.ndarray, tau: np.ndarray, cross: np.ndarray | None = None):
        self.gust_e, self.gust_n = st.gust_e, st.gust_n
        self._h = h
        self._h_wind = (st.wind_e * F32(h), st.wind_n * F32(h))
        self._knots, self._xi, self._sig, self._tau = knots, xi, sig, tau
        self._cross = cross
        self._ki = 0
        self._db = self._gi = None

    def step(self, k: int, sn: np.ndarray, cs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N,) float32 east and north displacement (m) of wind and gust over step k (steps
        are taken in order from 0); sn, cs (N,) the sine and cosine of each particle's heading
        at the step's start (they orient an anisotropic gust's innovation at a knot)."""
        if k == self._knots[self._ki]:
            self._next_knot(sn, cs)
        out = self._gi
        self._gi = (self._gi[0] + self._db[0], self._gi[1] + self._db[1])
        return out

    def _next_knot(self, sn: np.ndarray, cs: np.ndarray) -> None:
        """Draw the gust at the next knot (exact OU transition) and set the per-step increments."""
        h, ki, ge, gn = self._h, self._ki, self.gust_e, self.gust_n
        span = self._knots[ki + 1] - self._knots[ki]
        dec = np.exp(-span * h / self._tau)
        q = self._sig * np.sqrt(1.0 - dec * dec)
        x_e, x_n = self._xi[ki, 0], self._xi[ki, 1]
        if self._cross is not None:
            x_e, x_n = heading_to_enu(x_e, self._cross * x_n, sn, cs)
        gb_e = (dec * ge + q * x_e).astype(F32)
        gb_n = (dec * gn + q * x_n).astype(F32)
        db_e = (gb_e - ge) * F32(h / span)
        db_n = (gb_n - gn) * F32(h / span)
        self._gi = (ge * F32(h) + self._h_wind[0] + db_e * F32(0.5),
                    gn * F32(h) + self._h_wind[1] + db_n * F32(0.5))
        self._db = (db_e, db_n)
        self.gust_e, self.gust_n = gb_e, gb_n
        self._ki = ki + 1
