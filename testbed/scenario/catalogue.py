"""The airframe catalogue: which airframes exist, their flight envelopes and whether they carry the
testbed autopilot, read from files only (no JSBSim import, so checking a scenario stays light).

Project airframes live in `aircraft/<name>/` (`<name>.xml`, engine, propeller, `autopilot.xml`
and `limits.toml`); JSBSim's stock models in the `aircraft/` folder of the installed jsbsim
package, found without importing it.
"""

from __future__ import annotations

import importlib.util
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from testbed.errors import InputError
from testbed.resources import aircraft_dir

AUTOPILOT_SETPOINTS = ("ap/enable", "ap/heading-setpoint-rad", "ap/altitude-setpoint-m", "ap/airspeed-setpoint-mps")
"""The properties the testbed's guidance writes: an airframe must define all of them."""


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


def stock_root() -> Path | None:
    """JSBSim's own root folder (holding aircraft/, engine/, systems/), or None without jsbsim."""
    spec = importlib.util.find_spec("jsbsim")
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations)))


def _is_name(name: str) -> bool:
    return bool(name) and "/" not in name and "\\" not in name and name not in (".", "..")


def jsbsim_root(name: str) -> Path:
    """The JSBSim root folder (the one holding aircraft/<name>/) for an airframe.

    Raises:
        InputError: when neither this project nor JSBSim has an airframe of that name.
    """
    if _is_name(name):
        if (aircraft_dir() / name / f"{name}.xml").is_file():
            return aircraft_dir().parent
        stock = stock_root()
        if stock is not None and (stock / "aircraft" / name / f"{name}.xml").is_file():
            return stock
    raise InputError(f"no airframe {name!r}; expected one of {', '.join(available_aircraft())} "
                     "or a stock JSBSim model", key="aircraft")


def airframe_exists(name: str) -> bool:
    """True for a project airframe or a stock JSBSim model of that name."""
    try:
        jsbsim_root(name)
    except InputError:
        return False
    return True


@lru_cache(maxsize=None)
def has_testbed_autopilot(name: str) -> bool:
    """True when the airframe defines every set-point the testbed's guidance writes.

    Ours: the folder's `autopilot.xml`. A stock model: its XML files (the model and its
    Systems/ folder) must name every property of AUTOPILOT_SETPOINTS, which no stock model does.
    """
    folder = jsbsim_root(name) / "aircraft" / name
    if folder.parent == aircraft_dir():
        return (folder / "autopilot.xml").is_file()
    text = "".join(p.read_text(encoding="utf-8", errors="replace")
                   for p in sorted(folder.rglob("*.xml")) if p.is_file())
    return all(prop in text for prop in AUTOPILOT_SETPOINTS)


@lru_cache(maxsize=None)
def airframe_limits(name: str) -> AirframeLimits | None:
    """The envelope from aircraft/<name>/limits.toml; None for stock models (not checked)."""
    if not _is_name(name):
        return None
    path = aircraft_dir() / name / "limits.toml"
    if not path.is_file():
        return None
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
        return AirframeLimits(float(data["min_speed_mps"]), float(data["max_speed_mps"]),
                              float(data.get("bank_limit_deg", 30.0)))
    except (tomllib.TOMLDecodeError, KeyError, TypeError, ValueError) as exc:
        raise InputError(f"expected min_speed_mps and max_speed_mps numbers ({exc})", file=str(path)) from None
