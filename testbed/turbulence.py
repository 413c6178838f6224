"""Turbulence levels of a scenario and their MIL-F-8785C low-altitude intensity.

One table for the three places that need it: the scenario loader (valid names), the JSBSim
environment (testbed/sim/atmosphere.py) and the particles' gust model (testbed/predict/model.py).
Below 1000 ft the Dryden intensities scale with the wind speed at 20 ft above ground, W20;
the conventional values are 15 / 30 / 45 kt for light / moderate / severe.
"""

from __future__ import annotations

from testbed.config import Turbulence, choices
from testbed.units import MPS_PER_KT  # noqa: F401  (its former home; the name stays importable)

TURBULENCE_LEVELS = choices(Turbulence)
"""The turbulence levels a scenario may name."""

W20_KT = {"none": 0.0, "light": 15.0, "moderate": 30.0, "severe": 45.0}
"""Wind speed at 20 ft above ground (kt) per level."""
