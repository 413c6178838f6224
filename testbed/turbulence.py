"""Turbulence levels of a scenario and their MIL-F-8785C low-altitude intensities and scale.

One table for the places that need it: the scenario loader (valid names), the JSBSim
environment (testbed/sim/atmosphere.py), the particles' gust model (testbed/predict/model.py)
and the airframe's measured holds in turbulence (testbed/run/identify.py). Below 1000 ft the
Dryden intensities scale with the wind speed at 20 ft above ground, W20; the conventional values
are 15 / 30 / 45 kt for light / moderate / severe.
"""

from __future__ import annotations

from testbed.config import Turbulence, choices
from testbed.units import M_PER_FT, MPS_PER_KT_CALIBRATED
from testbed.units import MPS_PER_KT  # noqa: F401  (its former home; the name stays importable)

TURBULENCE_LEVELS = choices(Turbulence)
"""The turbulence levels a scenario may name."""

W20_KT = {"none": 0.0, "light": 15.0, "moderate": 30.0, "severe": 45.0}
"""Wind speed at 20 ft above ground (kt) per level."""


_W20_MPS = {level: kt * MPS_PER_KT_CALIBRATED for level, kt in W20_KT.items()}
"""Wind speed at 20 ft per turbulence level (m/s)."""
LOW_ALTITUDE_CEILING_FT = 1000.0
"""The top of MIL-F-8785C's low-altitude model (ft): heights above it are taken at it here."""


def _low_altitude_ft(altitude_m: float) -> float:
    """The height above ground (m) in feet, floored at 10 m and capped at LOW_ALTITUDE_CEILING_FT."""
    return min(max(float(altitude_m), 10.0) / M_PER_FT, LOW_ALTITUDE_CEILING_FT)


def vertical_intensity_mps(level: str) -> float:
    """The MIL-F-8785C low-altitude vertical gust intensity sigma_w = 0.1 W20 (m/s) of a level."""
    if level not in _W20_MPS:
        raise ValueError(f"turbulence level must be one of {sorted(_W20_MPS)}, got {level!r}")
    return 0.1 * _W20_MPS[level]


def horizontal_intensity_mps(level: str, altitude_m: float = 100.0) -> float:
    """The MIL-F-8785C low-altitude horizontal gust intensity sigma_u = sigma_v (m/s) of a level
    at a height above ground (m): sigma_w / (0.177 + 0.000823 h)^0.4, h in feet."""
    return vertical_intensity_mps(level) / (0.177 + 0.000823 * _low_altitude_ft(altitude_m)) ** 0.4


def horizontal_scale_m(altitude_m: float = 100.0) -> float:
    """The MIL-F-8785C low-altitude horizontal scale length L_u = L_v (m) at a height above
    ground (m): h / (0.177 + 0.000823 h)^1.2, h in feet (262 m at 100 m)."""
    h_ft = _low_altitude_ft(altitude_m)
    return h_ft / (0.177 + 0.000823 * h_ft) ** 1.2 * M_PER_FT
