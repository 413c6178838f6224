"""The environment of one JSBSim FDM: steady wind and Milspec Dryden turbulence.

Turbulence uses JSBSim's MIL-F-8785C Dryden model (atmosphere/turb-type 3). Below 1000 ft its
intensity is set by the wind speed at 20 ft above ground (sigma_w = 0.1 W20, sigma_u = sigma_v
growing with height), and above 2000 ft by the probability-of-exceedance curve; JSBSim's
severity index for the latter is 3 (light), 4 (moderate) and 6 (severe). The conventional
low-altitude W20 values are 15 / 30 / 45 kt for light / moderate / severe.

Every random draw of JSBSim's turbulence comes from its generator seeded through
atmosphere/randomseed, so the same seed gives the same gusts bit for bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from testbed.errors import InputError
from testbed.turbulence import TURBULENCE_LEVELS, W20_KT
from testbed.units import FT_PER_M, MPS_PER_KT

KT_TO_FPS = MPS_PER_KT * FT_PER_M

_MILSPEC = 3  # atmosphere/turb-type: ttMilspec (Dryden spectra)
_SEVERITY = {"light": 3, "moderate": 4, "severe": 6}


def check_turbulence(level: str) -> str:
    """Return `level` if it is one of TURBULENCE_LEVELS, else raise InputError."""
    if level not in TURBULENCE_LEVELS:
        raise InputError(f"unknown turbulence level {level!r}; expected one of "
                         f"{', '.join(TURBULENCE_LEVELS)}", key="turbulence")
    return level


def check_seed(seed) -> int:
    """Return `seed` as an int if it is a non-negative integer, else raise InputError."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}", key="seed")
    return int(seed)


def apply_wind(fdm: Any, wind_enu_mps) -> None:
    """Set the steady wind of `fdm` from an ENU vector (3,) in m/s (the direction it blows to)."""
    w = np.asarray(wind_enu_mps, dtype=float).reshape(3)
    if not np.all(np.isfinite(w)):
        raise InputError(f"wind must be finite, got {w.tolist()}", key="wind_mps")
    fdm["atmosphere/wind-north-fps"] = float(w[1]) * FT_PER_M
    fdm["atmosphere/wind-east-fps"] = float(w[0]) * FT_PER_M
    fdm["atmosphere/wind-down-fps"] = -float(w[2]) * FT_PER_M


def apply_turbulence(fdm: Any, level: str, seed: int) -> None:
    """Set Milspec Dryden turbulence of `level` on `fdm`, its random stream seeded by `seed`.

    Level "none" switches turbulence off (turb-type 0) but still seeds the generator, so that
    nothing random is left unseeded.
    """
    check_turbulence(level)
    # JSBSim stores the seed as an int: fold any larger integer into its range
    fdm["atmosphere/randomseed"] = check_seed(seed) % 2_147_483_647
    if level == "none":
        fdm["atmosphere/turb-type"] = 0
        fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = 0.0
        fdm["atmosphere/turbulence/milspec/severity"] = 0
        return
    fdm["atmosphere/turb-type"] = _MILSPEC
    fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = W20_KT[level] * KT_TO_FPS
    fdm["atmosphere/turbulence/milspec/severity"] = _SEVERITY[level]


def apply_environment(fdm: Any, wind_enu_mps=(0.0, 0.0, 0.0), turbulence: str = "none",
                      seed: int = 0) -> None:
    """Steady wind (ENU m/s, (3,)) and turbulence level with its seed, on one FGFDMExec."""
    apply_wind(fdm, wind_enu_mps)
    apply_turbulence(fdm, turbulence, seed)
