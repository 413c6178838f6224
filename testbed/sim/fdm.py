"""One JSBSim flight dynamics model per UAV, flown by its autopilot (a thin wrapper).

The airframe's autopilot is JSBSim systems XML (aircraft/<name>/autopilot.xml) and runs inside
JSBSim at every time step; Python only writes its set-points (at the guidance rate) and steps
the FDM in blocks. `run` does nothing per step but call JSBSim; `state` reads properties.

Frames and units: positions and velocities are local ENU metres around the scenario origin
(testbed.sim.frames); headings, courses, bank and pitch in radians (headings clockwise from
true north). Altitudes: `set_commands(altitude_m=...)` and `FdmState.altitude_m` are heights
above the origin's ground height h0 along the local vertical (the autopilot holds
h0 + altitude_m above the WGS84 ellipsoid); `FdmState.pos_enu_m[2]` is the exact ENU up
coordinate, which differs from altitude_m by the Earth's curvature, d^2 / (2 R): 0.08 m at
1 km from the origin, 2 m at 5 km.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jsbsim
import numpy as np

from testbed.errors import InputError
from testbed.scenario.catalogue import AirframeLimits, airframe_limits, available_aircraft, jsbsim_root
from testbed.sim.atmosphere import apply_turbulence, apply_wind, check_seed, check_turbulence
from testbed.sim.frames import LocalFrame
from testbed.units import FT_PER_M, M_PER_FT

__all__ = ["AirframeLimits", "FdmState", "UavFdm", "airframe_limits", "available_aircraft"]

_TWO_PI = 2.0 * math.pi

# the autopilot's set-point properties (aircraft/<name>/autopilot.xml)
AP_HEADING = "ap/heading-setpoint-rad"
AP_ALTITUDE = "ap/altitude-setpoint-m"
AP_AIRSPEED = "ap/airspeed-setpoint-mps"
AP_ENABLE = "ap/enable"

# Steps of propeller spin-up before trimming. JSBSim's trim time-marches the propeller with a
# 0.5 s step, which cannot start a propeller from rest (its first step divides the power by a
# unit angular speed and overshoots without bound); a short spin-up in normal time steps, then
# a reset of the airframe's initial conditions (which keeps the rotor speed), avoids that.
_SPINUP_STEPS = 150
_SPINUP_THROTTLE = 0.3


@dataclass(frozen=True)
class FdmState:
    """The truth state of one UAV at one instant.

    Attributes:
        t_s: simulation time (s) since the FDM was initialised.
        pos_enu_m: (3,) position, ENU metres around the origin.
        vel_enu_mps: (3,) ground velocity, ENU m/s.
        airspeed_mps: true airspeed (m/s).
        heading_rad: true heading in [0, 2 pi), clockwise from north.
        course_rad: ground-track course in (-pi, pi], clockwise from north.
        bank_rad: bank (roll) angle, positive right wing down.
        pitch_rad: pitch attitude, positive nose up.
        throttle: throttle position in [0, 1].
        altitude_m: height above the origin's ground height (m), as held by the autopilot.
    """

    t_s: float
    pos_enu_m: np.ndarray
    vel_enu_mps: np.ndarray
    airspeed_mps: float
    heading_rad: float
    course_rad: float
    bank_rad: float
    pitch_rad: float
    throttle: float
    altitude_m: float


class UavFdm:
    """One UAV: a JSBSim FGFDMExec with its airframe and autopilot.

    Args:
        aircraft: a folder of testbed.resources.aircraft_dir() (this project's airframes) or a
            stock JSBSim model name.
        origin: (lat_deg, lon_deg, ground_m) of the scenario's ENU frame; ground_m is the
            terrain height above the WGS84 ellipsoid ("sea level").
        dt_s: JSBSim time step (s).

    Raises:
        InputError: unknown aircraft, a model JSBSim cannot load, or a bad time step.
    """

    def __init__(self, aircraft: str, origin: tuple[float, float, float], dt_s: float = 1.0 / 100.0):
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and 0.0 < dt_s <= 0.05):
            raise InputError(f"dt_s must be in (0, 0.05] s, got {dt_s!r}", key="dt_s")
        root = jsbsim_root(aircraft)  # InputError naming the aircraft when unknown
        self.aircraft = aircraft
        self.frame = LocalFrame(float(origin[0]), float(origin[1]), float(origin[2]))
        self.dt_s = float(dt_s)
        self.limits: AirframeLimits | None = airframe_limits(aircraft)
        self._root = root
        self._fdm = self._load()
        self._has_autopilot = self._fdm.get_property_manager().hasNode(AP_ENABLE)
        self._bind()
        self._wind_ned_fps = (0.0, 0.0, 0.0)
        self._used = False  # True once the FDM has been stepped (initialise then reloads it)
        self._t0 = 0.0

    def _load(self) -> jsbsim.FGFDMExec:
        # JSBSim's console verbosity is process-wide (FGJSBBase::debug_lvl); 0 silences its
        # banner and trim chatter, which would otherwise interleave with the CLI's output
        jsbsim.FGJSBBase().debug_lvl = 0
        fdm = jsbsim.FGFDMExec(str(self._root))
        fdm.set_debug_level(0)
        if not fdm.load_model(self.aircraft):
            raise InputError(f"JSBSim cannot load aircraft {self.aircraft!r} from {self._root}",
                             key="aircraft")
        fdm.disable_output()
        fdm.set_dt(self.dt_s)
        return fdm

    def _bind(self) -> None:
        """Cache the property nodes read by state() and written by set_commands().

        A node's get/set is ~10x cheaper than a lookup by name, which keeps the per-block
        cost of the wrapper small next to JSBSim's own steps.
        """
        pm = self._fdm.get_property_manager()
        names = ("position/ecef-x-ft", "position/ecef-y-ft", "position/ecef-z-ft",
                 "position/h-sl-meters", "velocities/v-east-fps", "velocities/v-north-fps",
                 "velocities/v-down-fps", "velocities/vt-fps", "attitude/psi-rad",
                 "flight-path/psi-gt-rad", "attitude/phi-rad", "attitude/theta-rad",
                 "fcs/throttle-pos-norm", "simulation/sim-time-sec")
        self._read = tuple(pm.get_node(n).get_double_value for n in names)
        if self._has_autopilot:
            self._set_heading = pm.get_node(AP_HEADING).set_double_value
            self._set_altitude = pm.get_node(AP_ALTITUDE).set_double_value
            self._set_airspeed = pm.get_node(AP_AIRSPEED).set_double_value

    @property
    def fdm(self) -> jsbsim.FGFDMExec:
        """The underlying FGFDMExec (for benchmarks and diagnostics)."""
        return self._fdm

    # --- set-up --------------------------------------------------------------------------------

    def _set_ic(self, lat: float, lon: float, h_sl_m: float, heading_rad: float, v_mps: float) -> None:
        """Initial conditions: level flight at true airspeed v_mps on heading_rad in the wind.

        JSBSim's run_ic and do_trim reset the atmosphere's wind to the initial-condition wind,
        so the horizontal wind is given to the IC (ic/vw-mag-fps, ic/vw-dir-deg: the direction
        it blows to), then the attitude, then the ground velocity = air velocity + wind; that
        order leaves the IC's heading and airspeed as asked (its wind setters rotate the IC).
        """
        f = self._fdm
        wn, we, _ = self._wind_ned_fps
        f["ic/vw-mag-fps"] = math.hypot(wn, we)
        f["ic/vw-dir-deg"] = math.degrees(math.atan2(we, wn))
        f["ic/lat-geod-deg"] = lat
        f["ic/long-gc-deg"] = lon
        f["ic/terrain-elevation-ft"] = self.frame.h0_m * FT_PER_M
        f["ic/h-sl-ft"] = h_sl_m * FT_PER_M
        f["ic/psi-true-rad"] = heading_rad
        f["ic/phi-rad"] = 0.0
        f["ic/theta-rad"] = 0.0
        f["ic/p-rad_sec"] = 0.0
        f["ic/q-rad_sec"] = 0.0
        f["ic/r-rad_sec"] = 0.0
        v = v_mps * FT_PER_M
        f["ic/vn-fps"] = v * math.cos(heading_rad) + wn
        f["ic/ve-fps"] = v * math.sin(heading_rad) + we
        f["ic/vd-fps"] = 0.0

    def initialise(self, enu_m, heading_rad: float, airspeed_mps: float,
                   wind_enu_mps=(0.0, 0.0, 0.0), turbulence: str = "none", seed: int = 0) -> None:
        """Place the UAV, trim it level, set the environment and engage the autopilot.

        Args:
            enu_m: (3,) initial ENU position (m); its up coordinate is the height above the
                origin's ground.
            heading_rad: initial true heading (rad, clockwise from north).
            airspeed_mps: initial true airspeed (m/s); must lie within the airframe's limits.
            wind_enu_mps: (3,) steady wind (m/s), the direction it blows to.
            turbulence: one of testbed.turbulence.TURBULENCE_LEVELS.
            seed: seed of JSBSim's turbulence generator (non-negative integer).

        Raises:
            InputError: a speed outside the airframe's limits, a trim JSBSim cannot find, an
                unknown turbulence level, a bad seed or non-finite input.
        """
        enu = np.asarray(enu_m, dtype=float).reshape(3)
        v = float(airspeed_mps)
        if not (np.all(np.isfinite(enu)) and math.isfinite(heading_rad) and math.isfinite(v)):
            raise InputError("initial position, heading and airspeed must be finite")
        lim = self.limits
        if lim is not None and not (lim.min_speed_mps <= v <= lim.max_speed_mps):
            raise InputError(f"aircraft {self.aircraft} cannot fly {v:g} m/s: its speed range is "
                             f"{lim.min_speed_mps:g}-{lim.max_speed_mps:g} m/s", key="airspeed_mps")
        check_turbulence(turbulence)
        check_seed(seed)
        w = np.asarray(wind_enu_mps, dtype=float).reshape(3)
        if not np.all(np.isfinite(w)):
            raise InputError(f"wind must be finite, got {w.tolist()}", key="wind_mps")
        if self._used:
            # a fresh FDM: run_ic keeps filter, turbulence and rotor states, a reload does not
            self._fdm = self._load()
            self._bind()
            self._used = False
        f = self._fdm
        self._wind_ned_fps = (float(w[1]) * FT_PER_M, float(w[0]) * FT_PER_M, -float(w[2]) * FT_PER_M)
        if self._has_autopilot:
            # set-points first: the disengaged autopilot runs through the trim, so its
            # feed-forward terms are those of the trimmed state when it engages
            f[AP_HEADING] = float(heading_rad) % (2.0 * math.pi)
            f[AP_ALTITUDE] = self.frame.h0_m + float(enu[2])
            f[AP_AIRSPEED] = v
        self.trim(enu, heading_rad, v)
        apply_wind(f, w)  # also the vertical component, which JSBSim's IC cannot hold
        apply_turbulence(f, turbulence, seed)
        if self._has_autopilot:
            self._bumpless_start()
            f[AP_ENABLE] = 1.0
        self._t0 = f.get_sim_time()

    def trim(self, enu_m, heading_rad: float, airspeed_mps: float) -> float:
        """Place the UAV and trim it in level flight (fdm.do_trim(1)), autopilot disengaged.

        No speed-limit check and no turbulence (initialise does both); the trim is in the steady
        horizontal wind of the last initialise (calm air before any). Returns the trimmed
        height above the ellipsoid (m).

        Raises:
            InputError: when JSBSim cannot trim the airframe there.
        """
        enu = np.asarray(enu_m, dtype=float).reshape(3)
        v = float(airspeed_mps)
        lat, lon, _ = self.frame.to_geodetic(enu)
        h_sl = self.frame.h0_m + float(enu[2])  # height along the vertical, as the autopilot holds it
        f = self._fdm
        self._used = True
        if self._has_autopilot:
            f[AP_ENABLE] = 0.0
        self._set_ic(float(lat), float(lon), h_sl, float(heading_rad), v)
        if not f.run_ic():
            raise InputError(f"JSBSim rejected the initial conditions of aircraft {self.aircraft}")
        f["propulsion/set-running"] = -1
        f["fcs/throttle-cmd-norm"] = 0.001
        f.run()
        f["fcs/throttle-cmd-norm"] = _SPINUP_THROTTLE
        for _ in range(_SPINUP_STEPS):
            f.run()
        self._set_ic(float(lat), float(lon), h_sl, float(heading_rad), v)
        f.run_ic()
        try:
            f.do_trim(1)
        except jsbsim.TrimFailureError:
            raise InputError(f"aircraft {self.aircraft} cannot trim at {v:g} m/s at "
                             f"{h_sl:g} m above sea level", key="airspeed_mps") from None
        return h_sl

    def _bumpless_start(self) -> None:
        """Preset the autopilot's integrators so that its outputs equal the trim at engagement."""
        f = self._fdm
        # The autopilot ran (disengaged) during the trim, so its feed-forward properties hold the
        # values at the trimmed state; the integrators take up what the tables miss.
        preset = {
            "ap/airspeed-integrator": f["fcs/throttle-cmd-norm"] - f["ap/throttle-ff-norm"],
            "ap/climb-pi-rad": f["attitude/theta-rad"] - f["ap/pitch-ff-rad"],
            "ap/roll-pi-norm": f["fcs/aileron-cmd-norm"] + f["fcs/roll-trim-cmd-norm"],
        }
        for pid, value in preset.items():
            f[f"{pid}/initial-integrator-value"] = value

    # --- flying --------------------------------------------------------------------------------

    def set_commands(self, heading_rad: float, altitude_m: float, airspeed_mps: float) -> None:
        """Write the autopilot's set-points.

        Args:
            heading_rad: commanded true heading (rad, clockwise from north; any real value).
            altitude_m: commanded height above the origin's ground (m).
            airspeed_mps: commanded true airspeed (m/s).
        """
        if not self._has_autopilot:
            raise InputError(f"aircraft {self.aircraft} has no testbed autopilot (ap/* set-points)",
                             key="aircraft")
        self._set_heading(heading_rad)
        self._set_altitude(self.frame.h0_m + altitude_m)
        self._set_airspeed(airspeed_mps)

    def run(self, n_steps: int) -> None:
        """Step the FDM n_steps times (n_steps * dt_s seconds).

        Raises:
            RuntimeError: when JSBSim reports a failed step.
        """
        run = self._fdm.run
        for _ in range(n_steps):
            if not run():
                raise RuntimeError(f"JSBSim step failed for aircraft {self.aircraft}")

    def state(self) -> FdmState:
        """The current truth state (see FdmState)."""
        (x, y, z, h_sl, ve, vn, vd, vt, psi, chi, phi, theta, thr, t) = [r() for r in self._read]
        pos = self.frame.enu_from_ecef(x * M_PER_FT, y * M_PER_FT, z * M_PER_FT)
        return FdmState(
            t_s=t - self._t0,
            pos_enu_m=np.array(pos),
            vel_enu_mps=np.array((ve * M_PER_FT, vn * M_PER_FT, -vd * M_PER_FT)),
            airspeed_mps=vt * M_PER_FT,
            heading_rad=psi % _TWO_PI,
            course_rad=chi,
            bank_rad=phi,
            pitch_rad=theta,
            throttle=thr,
            altitude_m=h_sl - self.frame.h0_m,
        )
