"""Finding airframes: this project's (aircraft/<name>/) and JSBSim's stock models.

Each project airframe folder holds `<name>.xml` (the JSBSim model), its engine, propeller and
systems files, and `limits.toml` (the speed range it trims and holds under its autopilot).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from testbed.errors import InputError
from testbed.resources import aircraft_dir


@dataclass(frozen=True)
class AirframeLimits:
    """Flight envelope used to validate scenarios (m/s, degrees)."""

    min_speed_mps: float
    max_speed_mps: float
    bank_limit_deg: float


def available_aircraft() -> list[str]:
    """Names of the airframes written for this project, sorted."""
    root = aircraft_dir()
    return sorted(p.name for p in root.iterdir() if (p / f"{p.name}.xml").is_file())


def _stock_root() -> Path | None:
    try:
        import jsbsim
    except ImportError:  # pragma: no cover - jsbsim is a hard dependency
        return None
    return Path(jsbsim.get_default_root_dir())


def jsbsim_root(name: str) -> Path:
    """The JSBSim root folder (the one holding aircraft/<name>/) for an airframe.

    Raises:
        InputError: when neither this project nor JSBSim has an airframe of that name.
    """
    if name and "/" not in name and "\\" not in name:
        if (aircraft_dir() / name / f"{name}.xml").is_file():
            return aircraft_dir().parent
        stock = _stock_root()
        if stock is not None and (stock / "aircraft" / name / f"{name}.xml").is_file():
            return stock
    raise InputError(f"no airframe {name!r}; expected one of {', '.join(available_aircraft())} "
                     "or a stock JSBSim model", key="aircraft")


def airframe_exists(name: str) -> bool:
    try:
        jsbsim_root(name)
    except InputError:
        return False
    return True


@lru_cache(maxsize=None)
def has_testbed_autopilot(name: str) -> bool:
    """True when the airframe defines the testbed autopilot's set-points (ap/enable, ...).

    Stock JSBSim models do not: they cannot follow the testbed's waypoint guidance. Loading a
    model to find out takes tens of milliseconds; the answer is cached.
    """
    import jsbsim

    root = jsbsim_root(name)
    if root == aircraft_dir().parent:  # ours: the autopilot is the folder's systems file
        return (aircraft_dir() / name / "autopilot.xml").is_file()
    jsbsim.FGJSBBase().debug_lvl = 0  # process-wide: no banner on the console
    fdm = jsbsim.FGFDMExec(str(root))
    fdm.set_debug_level(0)
    try:
        if not fdm.load_model(name):
            return False
        return bool(fdm.get_property_manager().hasNode("ap/enable"))
    finally:
        del fdm


@lru_cache(maxsize=None)
def airframe_limits(name: str) -> AirframeLimits | None:
    """The envelope from aircraft/<name>/limits.toml; None for stock models (not checked)."""
    path = aircraft_dir() / name / "limits.toml"
    if not path.is_file():
        return None
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
        return AirframeLimits(float(data["min_speed_mps"]), float(data["max_speed_mps"]),
                              float(data.get("bank_limit_deg", 30.0)))
    except (tomllib.TOMLDecodeError, KeyError, TypeError, ValueError) as exc:
        raise InputError(f"expected min_speed_mps and max_speed_mps numbers ({exc})", file=str(path)) from None
