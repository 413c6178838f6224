"""`testbed.guidance.guide` over the stacked particles of several vehicles, in float32.

All vehicles' particles are stacked along one axis (vehicle 0's particles first, then vehicle
1's, ...); vehicle i's path is the i-th block of a `testbed.guidance.stack_paths` stack.

The float64 `guide` costs about 1.4 ms per call for 10 000 particles, more than the whole step
budget; `StackedGuidance` restates it in float32 with each particle's active-leg data cached
between steps. tests/test_predict_model.py checks that both give the same commands (to float32
rounding) across leg switches, arrival and crab-angle correction. A model step in which a
particle crosses its leg's end plane is split at the crossing (see `StackedGuidance.__call__`
and `testbed.predict.propagate`).
"""

from __future__ import annotations

import math

import numpy as np

from testbed.guidance import DEFAULT_CHI_INF_RAD, DEFAULT_K_PATH, stack_paths
from testbed.predict.model import F32, ParticleVehicle

CRAB_RATIO_MAX = 0.95
"""`guide`'s clip of the crab ratio (crosswind over airspeed)."""
AIRSPEED_FLOOR_MPS = 1e-3
"""`guide`'s floor on the airspeed it divides by (m/s)."""
MIN_STEP_ALONG_M = 1e-6
"""Floor (m) on a step's along-leg advance when locating the crossing of a leg's end inside it."""

_CRAB_MAX = F32(CRAB_RATIO_MAX)
_V_FLOOR = F32(AIRSPEED_FLOOR_MPS)
_MIN_STEP_ALONG = F32(MIN_STEP_ALONG_M)

class StackedGuidance:
    """`testbed.guidance.guide` over stacked paths in float32, with per-particle leg caches.

    Args:
        vehicles: the vehicles (their `geom` is stacked in this order).
        counts: (V,) particles per vehicle.
        chi_inf, k_path: the law's gains (as in `guide`).
    """

    def __init__(self, vehicles: list[ParticleVehicle], counts: np.ndarray,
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
        self.crab_clip = any(math.hypot(*v.wind_estimate) >= CRAB_RATIO_MAX * v.v_min
                             for v in vehicles)
        self.west = np.repeat(west, self.counts)
        self.wnest = np.repeat(wnest, self.counts)
        # west cos(c) - wnest sin(c) = |w| cos(c + phi_w): one cosine instead of two trig calls
        self.wmag = np.repeat(np.hypot(west, wnest), self.counts)
        self.wphi = np.repeat(np.arctan2(wnest, west), self.counts)
        self.set_lookahead(0.0)
        self.gleg = np.zeros(int(self.counts.sum()), dtype=np.int64)
        self.c = {}
        self.switched: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        """Set by each call: None, or the particles that switched legs inside the step (see
        `__call__`)."""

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
            r = np.minimum(np.maximum(w_right / np.maximum(v, _V_FLOOR), -_CRAB_MAX), _CRAB_MAX)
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
                frac = (c["L"][idx] - a_start) / np.maximum(a_end - a_start, _MIN_STEP_ALONG)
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
