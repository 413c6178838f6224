"""The truth fleet: one JSBSim FDM per UAV in one process, under the shared waypoint guidance.

Python evaluates the guidance law (`testbed.guidance.guide`, vectorised over all flying UAVs)
at `guidance_hz`, writes the autopilot set-points, then steps each FDM for a block of JSBSim
steps; the inner loops run inside JSBSim (the aircraft's systems XML).

A UAV appears at its first waypoint at its `start_s`, heading for the second waypoint at its
initial speed; when it crosses the end plane of its last leg it has arrived and leaves the
simulation (it is no longer stepped nor checked for separation).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from testbed.guidance import GuidanceCommand, guide, path_geometry, stack_paths
from testbed.profile import SpeedProfile
from testbed.scenario import Scenario
from testbed.schedule_tracking import PlannedSchedule, TrackingGains, tracking_command_scalar
from testbed.seeding import seed_streams
from testbed.sim.fdm import FdmState, UavFdm
from testbed.sim.navigation import AlongPathFix, project_fix

DEFAULT_DT_S = 1.0 / 100.0
DEFAULT_GUIDANCE_HZ = 5.0
"""Guidance rate (Hz); the inner loops run in JSBSim at 1/dt_s."""


@dataclass
class TruthTrack:
    """The recorded truth of one UAV at the guidance rate (arrays built by `arrays`)."""

    uav_id: str
    t: list[float] = field(default_factory=list)
    pos: list[np.ndarray] = field(default_factory=list)
    vel: list[np.ndarray] = field(default_factory=list)
    airspeed: list[float] = field(default_factory=list)
    airspeed_cmd: list[float] = field(default_factory=list)
    heading: list[float] = field(default_factory=list)
    bank: list[float] = field(default_factory=list)
    cross_track: list[float] = field(default_factory=list)
    s: list[float] = field(default_factory=list)
    s_plan: list[float] = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        """The track as arrays: t (T,), pos (T, 3), vel (T, 3) and (T,) scalars; s_plan is where
        the plan being flown puts the UAV along its path (m) at each sample."""
        out = {k: np.asarray(getattr(self, k), dtype=float) for k in
               ("t", "airspeed", "airspeed_cmd", "heading", "bank", "cross_track", "s", "s_plan")}
        out["pos"] = np.asarray(self.pos, dtype=float).reshape(-1, 3)
        out["vel"] = np.asarray(self.vel, dtype=float).reshape(-1, 3)
        return out


class Fleet:
    """All UAVs of a scenario flown by JSBSim.

    Args:
        scenario: the validated scenario.
        seed: the run's seed (turbulence seeds are derived from it, one per UAV).
        dt_s: JSBSim integration step (s).
        guidance_hz: rate of the guidance law and of the recorded truth (Hz); 1/dt_s must be a
            whole multiple of it.

    Speed commands follow `scenario.planner.tracking`: "speed" holds the profile's speed at the
    guidance's along-path distance (the draft); "schedule" runs the schedule-tracking law
    (testbed/schedule_tracking.py) on the UAV's navigation estimate (`navigation_fix`), against
    the schedule of the profile it was last given (`set_profile`).
    """

    def __init__(self, scenario: Scenario, seed: int, dt_s: float = DEFAULT_DT_S,
                 guidance_hz: float = DEFAULT_GUIDANCE_HZ):
        steps = round(1.0 / (dt_s * guidance_hz))
        if steps < 1 or abs(steps * dt_s * guidance_hz - 1.0) > 1e-9:
            raise ValueError("1/dt_s must be a whole multiple of guidance_hz")
        self.scenario = scenario
        self.dt_s = dt_s
        self.block_steps = steps
        self.period_s = steps * dt_s
        self.ids = [u.id for u in scenario.uavs]
        self._uavs = {u.id: u for u in scenario.uavs}
        self.geoms = {u.id: path_geometry(u.waypoints_array) for u in scenario.uavs}
        self._stack, first = stack_paths([self.geoms[i] for i in self.ids])
        self._first_leg = {i: int(f) for i, f in zip(self.ids, first)}
        self._leg = dict(self._first_leg)
        self.profiles: dict[str, SpeedProfile] = {
            u.id: SpeedProfile.constant(u.nominal_speed_mps) for u in scenario.uavs}
        turb = seed_streams(seed)["turbulence"].spawn(len(self.ids))
        self._turb_seed = {i: int(ss.generate_state(1)[0] % 2**31) for i, ss in zip(self.ids, turb)}
        origin = (scenario.origin.lat_deg, scenario.origin.lon_deg, scenario.origin.ground_m)
        self._origin = origin
        self.fdms: dict[str, UavFdm] = {}
        self.state: dict[str, FdmState] = {}
        self.command: dict[str, GuidanceCommand] = {}
        self.arrival_s: dict[str, float | None] = {i: None for i in self.ids}
        self.tracks = {i: TruthTrack(i) for i in self.ids}
        self.t_s = 0.0
        self._wind = np.asarray(scenario.environment.wind_mps, dtype=float)
        pl = scenario.planner
        self.gains: TrackingGains | None = (TrackingGains(pl.tracking_gain_per_s, pl.tracking_max_correction_mps)
                                            if pl.tracking == "schedule" else None)
        self.schedules: dict[str, PlannedSchedule] = {}
        self._nav: dict[str, AlongPathFix] = {}
        self._v_cmd: dict[str, float] = {}
        self._spawn_due()

    # --- queries ---------------------------------------------------------------------------

    @property
    def active(self) -> list[str]:
        """Ids of the UAVs flying now, in scenario order."""
        return [i for i in self.ids if i in self.fdms and self.arrival_s[i] is None]

    @property
    def finished(self) -> bool:
        """True when every UAV has arrived."""
        return all(a is not None for a in self.arrival_s.values())

    def leg_of(self, uav_id: str) -> int:
        """Index of the active leg of UAV `uav_id` on its own path (0 = first leg)."""
        return self._leg[uav_id] - self._first_leg[uav_id]

    def wind_along_mps(self, uav_id: str) -> float:
        """The steady wind's component (m/s) along the active leg of UAV `uav_id`."""
        geom = self.geoms[uav_id]
        return float(self._wind[:2] @ geom.unit_h[min(self.leg_of(uav_id), geom.n_legs - 1)])

    def set_profile(self, uav_id: str, profile: SpeedProfile, t_s: float | None = None,
                    s_m: float | None = None) -> None:
        """Make UAV `uav_id` follow a new airspeed profile over its along-path distance, issued at
        time t_s (s, default now) to the UAV at s_m (m, default its navigation estimate): its
        schedule starts there."""
        self.profiles[uav_id] = profile
        self.schedules[uav_id] = self.schedule_for(uav_id, profile, t_s, s_m)

    def schedule_for(self, uav_id: str, profile: SpeedProfile, t_s: float | None = None,
                     s_m: float | None = None) -> PlannedSchedule:
        """The schedule `set_profile` would give UAV `uav_id` for `profile` issued at t_s (s,
        default now) at s_m (m, default its navigation estimate), without setting it."""
        t = self.t_s if t_s is None else float(t_s)
        s = self.navigation_s(uav_id) if s_m is None else float(s_m)
        return PlannedSchedule.issue(profile, t, s, self.wind_along_mps(uav_id))

    def navigation_fix(self, uav_id: str, t_s: float, pos_m: np.ndarray, vel_mps: np.ndarray) -> None:
        """A GPS fix of UAV `uav_id` (ENU position (3,) m, velocity (3,) m/s at t_s): its own
        navigation estimate from now on."""
        geom = self.geoms[uav_id]
        self._nav[uav_id] = project_fix(geom, min(self.leg_of(uav_id), geom.n_legs - 1), t_s, pos_m, vel_mps)

    def navigation_s(self, uav_id: str) -> float:
        """The UAV's own estimate of its along-path distance now (m); the truth's before its first fix."""
        fix = self._nav.get(uav_id)
        if fix is not None:
            return fix.s_at(self.t_s)
        tr = self.tracks[uav_id]
        return tr.s[-1] if tr.s else 0.0

    # --- stepping --------------------------------------------------------------------------

    def _spawn_due(self) -> None:
        for uid in self.ids:
            u = self._uavs[uid]
            if uid in self.fdms or u.start_s > self.t_s + 1e-9:
                continue
            geom = self.geoms[uid]
            fdm = UavFdm(u.aircraft, self._origin, dt_s=self.dt_s)
            fdm.initialise(geom.start[0], float(geom.course[0]), u.initial_speed_mps,
                           wind_enu_mps=tuple(self._wind), turbulence=self.scenario.environment.turbulence,
                           seed=self._turb_seed[uid])
            self.fdms[uid] = fdm
            self.state[uid] = fdm.state()
            self.schedules[uid] = PlannedSchedule.issue(self.profiles[uid], u.start_s, 0.0, self.wind_along_mps(uid))

    def step(self) -> None:
        """Advance the fleet by one guidance period: guidance, set-points, a block of steps."""
        active = self.active
        if active:
            pos = np.array([self.state[i].pos_enu_m for i in active])
            airspeed = np.array([self.state[i].airspeed_mps for i in active])
            leg = np.array([self._leg[i] for i in active])
            cmd = guide(self._stack, pos, leg, airspeed, self._wind[:2])
            for k, uid in enumerate(active):
                self._leg[uid] = int(cmd.leg[k])
                s_plan = self.schedules[uid].s_at_scalar(self.t_s)
                v_cmd = self._speed_command(uid, float(cmd.s[k]), s_plan)
                self._record(uid, self.state[uid], cmd, k, v_cmd, s_plan)
                if cmd.arrived[k]:
                    self.arrival_s[uid] = self.t_s
                    continue
                self.fdms[uid].set_commands(float(cmd.heading[k]), float(cmd.altitude[k]), v_cmd)
                self.fdms[uid].run(self.block_steps)
                self.state[uid] = self.fdms[uid].state()
        self.t_s = round(self.t_s + self.period_s, 9)
        self._spawn_due()

    def _speed_command(self, uid: str, s_guidance: float, s_plan: float) -> float:
        """The airspeed set-point (m/s): the profile's speed (speed hold) or the tracking law."""
        if self.gains is None:
            return self.profiles[uid].speed_at_scalar(s_guidance)
        u = self._uavs[uid]
        s_nav = self.navigation_s(uid) if uid in self._nav else s_guidance
        v_prev = self._v_cmd.get(uid)
        v = tracking_command_scalar(self.profiles[uid].speed_at_scalar(s_nav), s_plan, s_nav, self.gains,
                                    u.min_speed_mps, u.max_speed_mps, v_prev_mps=v_prev,
                                    a_max_mps2=u.max_accel_mps2, dt_s=self.period_s)
        self._v_cmd[uid] = v
        return v

    def _record(self, uid: str, st: FdmState, cmd: GuidanceCommand, k: int, v_cmd: float, s_plan: float) -> None:
        tr = self.tracks[uid]
        tr.t.append(self.t_s)
        tr.pos.append(st.pos_enu_m)
        tr.vel.append(st.vel_enu_mps)
        tr.airspeed.append(st.airspeed_mps)
        tr.airspeed_cmd.append(v_cmd)
        tr.heading.append(st.heading_rad)
        tr.bank.append(st.bank_rad)
        tr.cross_track.append(float(cmd.cross_track[k]))
        tr.s.append(float(cmd.s[k]))
        tr.s_plan.append(s_plan)

    def run_until(self, t_end_s: float) -> None:
        """Step until the simulation time reaches t_end_s (s) or every UAV has arrived."""
        while self.t_s < t_end_s - 1e-9 and not self.finished:
            self.step()
