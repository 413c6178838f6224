"""Waypoint guidance: straight legs, a vector-field cross-track law and leg switching.

Written once on numpy arrays so that the truth autopilot (one row per UAV) and the particle
predictor (one row per particle) evaluate exactly the same law.

Conventions (used everywhere in the testbed):
- positions are local east-north-up (ENU) metres around the scenario origin, shape (N, 3);
- headings and courses are radians clockwise from north (aviation convention), so a vehicle
  with heading psi and airspeed v moves by (v sin psi, v cos psi) in (east, north);
- along-path distance s is measured in metres from the first waypoint along the legs.

The horizontal law is the straight-line vector field of Beard & McLain ("Small Unmanned
Aircraft", ch. 10): commanded course chi_c = chi_leg - chi_inf * 2/pi * atan(k * e), e being the
signed cross-track error (positive right of the leg). A vehicle switches to the next leg when it
crosses the plane through the leg's end point normal to the leg (the half-plane test). The
commanded heading then removes the crab angle of a wind estimate, so that the ground course
follows the vector field. Altitude is commanded by interpolating the leg's end heights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_CHI_INF_RAD = np.deg2rad(60.0)
"""Approach angle far from the leg (rad)."""
DEFAULT_K_PATH = 0.05
"""Vector-field gain (1/m): the cross-track error at which the approach angle is half-way."""


@dataclass(frozen=True)
class PathGeometry:
    """Precomputed legs of one waypoint path, or of a stack of several vehicles' paths.

    Attributes (L = number of legs):
        start: (L, 3) leg start points, ENU metres.
        end: (L, 3) leg end points.
        unit_h: (L, 2) horizontal unit direction (east, north) of each leg.
        length_h: (L,) horizontal length of each leg (m); along-path distance is horizontal.
        course: (L,) course of each leg (rad, clockwise from north).
        s0: (L,) along-path distance at the start of each leg, from its path's start (m).
        last_leg: (L,) int index of the last leg of the path each leg belongs to. A stack of
            several paths (`stack_paths`) is evaluated in one `guide` call with global leg indices.
        total_m: (L,) total horizontal length of the path each leg belongs to (m).
    """

    start: np.ndarray
    end: np.ndarray
    unit_h: np.ndarray
    length_h: np.ndarray
    course: np.ndarray
    s0: np.ndarray
    last_leg: np.ndarray
    total_m: np.ndarray

    @property
    def n_legs(self) -> int:
        return int(self.length_h.shape[0])

    @property
    def length_m(self) -> float:
        """Total horizontal length (m) of a single path (the first one of a stack)."""
        return float(self.total_m[0])

    def point_at(self, s: np.ndarray) -> np.ndarray:
        """ENU points (..., 3) at along-path distances s (...,) (m) on a single path, clipped to it."""
        n = int(self.last_leg[0]) + 1
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length_m)
        leg = np.clip(np.searchsorted(self.s0[:n], s, side="right") - 1, 0, n - 1)
        frac = (s - self.s0[leg]) / self.length_h[leg]
        return self.start[leg] + (self.end[leg] - self.start[leg]) * frac[..., None]


def path_geometry(waypoints: np.ndarray) -> PathGeometry:
    """Build the legs of a path from its (W, 3) ENU waypoints (W >= 2, no zero-length leg)."""
    wp = np.asarray(waypoints, dtype=float)
    if wp.ndim != 2 or wp.shape[1] != 3 or wp.shape[0] < 2:
        raise ValueError(f"waypoints must have shape (W>=2, 3), got {wp.shape}")
    d = np.diff(wp, axis=0)
    length = np.hypot(d[:, 0], d[:, 1])
    if np.any(length <= 1e-6):
        raise ValueError("every leg must have a horizontal length above zero")
    unit = d[:, :2] / length[:, None]
    course = np.arctan2(unit[:, 0], unit[:, 1])
    s0 = np.concatenate([[0.0], np.cumsum(length)[:-1]])
    n = length.shape[0]
    return PathGeometry(wp[:-1].copy(), wp[1:].copy(), unit, length, course, s0,
                        np.full(n, n - 1, dtype=np.int64), np.full(n, float(length.sum())))


def stack_paths(paths: list[PathGeometry]) -> tuple[PathGeometry, np.ndarray]:
    """Concatenate several single paths so that one `guide` call serves several vehicles.

    Returns:
        The stacked geometry and (P,) the global index of each path's first leg: a vehicle on
        path p starts at leg `first[p]`.
    """
    first = np.cumsum([0] + [g.n_legs for g in paths[:-1]]).astype(np.int64)
    cat = lambda name: np.concatenate([getattr(g, name) for g in paths])  # noqa: E731
    geom = PathGeometry(cat("start"), cat("end"), cat("unit_h"), cat("length_h"), cat("course"),
                        cat("s0"), np.concatenate([g.last_leg + f for g, f in zip(paths, first)]),
                        cat("total_m"))
    return geom, first


@dataclass(frozen=True)
class GuidanceCommand:
    """Output of one guidance evaluation for N vehicles or particles.

    Attributes:
        heading: (N,) commanded heading (rad, clockwise from north), wind-corrected.
        course: (N,) commanded ground course of the vector field (rad).
        altitude: (N,) commanded height (ENU up, m).
        leg: (N,) int index of the active leg after switching.
        s: (N,) along-path distance of the vehicle's projection on its leg (m).
        cross_track: (N,) signed horizontal cross-track error, positive right of the leg (m).
        arrived: (N,) bool, True once the last leg's end plane has been crossed.
    """

    heading: np.ndarray
    course: np.ndarray
    altitude: np.ndarray
    leg: np.ndarray
    s: np.ndarray
    cross_track: np.ndarray
    arrived: np.ndarray


def wrap_pi(angle: np.ndarray) -> np.ndarray:
    """Wrap angles (rad) to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def crab_heading(course: np.ndarray, airspeed: np.ndarray, wind_en: np.ndarray) -> np.ndarray:
    """Heading (rad) whose air velocity plus the wind gives a ground track along `course`.

    Args:
        course: (N,) desired ground course (rad, clockwise from north).
        airspeed: (N,) or scalar true airspeed (m/s), > 0.
        wind_en: (2,) or (N, 2) wind (east, north) m/s.
    """
    wind_en = np.asarray(wind_en, dtype=float)
    right_e = np.cos(course)
    right_n = -np.sin(course)
    w_right = wind_en[..., 0] * right_e + wind_en[..., 1] * right_n
    ratio = np.clip(w_right / np.maximum(airspeed, 1e-3), -0.95, 0.95)
    return wrap_pi(course - np.arcsin(ratio))


def guide(
    geom: PathGeometry,
    pos: np.ndarray,
    leg: np.ndarray,
    airspeed: np.ndarray | float,
    wind_en: np.ndarray | None = None,
    chi_inf: float = DEFAULT_CHI_INF_RAD,
    k_path: float = DEFAULT_K_PATH,
) -> GuidanceCommand:
    """Evaluate the waypoint guidance law.

    Args:
        geom: the path.
        pos: (N, 3) ENU positions (m).
        leg: (N,) int active leg of each vehicle (from the previous call; 0 at start).
        airspeed: (N,) or scalar airspeed (m/s), for the crab-angle correction.
        wind_en: (2,) or (N, 2) wind estimate (east, north) m/s; None means calm.
        chi_inf: approach angle far from the leg (rad), in (0, pi/2].
        k_path: vector-field gain (1/m).

    Returns:
        A GuidanceCommand with (N,) arrays.
    """
    pos = np.asarray(pos, dtype=float)
    leg = np.asarray(leg, dtype=np.int64).copy()
    # Leg switching: advance while the vehicle is past the end plane of its leg. A vehicle
    # can cross at most a few short legs between two calls, so a short loop suffices.
    for _ in range(geom.n_legs):
        rel = pos[:, :2] - geom.start[leg, :2]
        along = np.einsum("ij,ij->i", rel, geom.unit_h[leg])
        passed = along >= geom.length_h[leg]
        advance = passed & (leg < geom.last_leg[leg])
        if not advance.any():
            break
        leg = leg + advance
    rel = pos[:, :2] - geom.start[leg, :2]
    u = geom.unit_h[leg]
    along = rel[:, 0] * u[:, 0] + rel[:, 1] * u[:, 1]
    # right-hand normal of (sin c, cos c) in (east, north) is (cos c, -sin c) = (u_n, -u_e)
    cross = rel[:, 0] * u[:, 1] - rel[:, 1] * u[:, 0]
    arrived = (leg == geom.last_leg[leg]) & (along >= geom.length_h[leg])
    chi_leg = geom.course[leg]
    course = wrap_pi(chi_leg - chi_inf * (2.0 / np.pi) * np.arctan(k_path * cross))
    if wind_en is None:
        heading = course
    else:
        heading = crab_heading(course, np.asarray(airspeed, dtype=float), wind_en)
    frac = np.clip(along / geom.length_h[leg], 0.0, 1.0)
    z0 = geom.start[leg, 2]
    z1 = geom.end[leg, 2]
    altitude = z0 + frac * (z1 - z0)
    s = geom.s0[leg] + np.clip(along, 0.0, geom.length_h[leg])
    return GuidanceCommand(heading, course, altitude, leg, s, cross, arrived)
