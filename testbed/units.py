"""Unit conversions (a shared base module: it imports nothing from the testbed).

SI inside the testbed; feet and knots only where JSBSim or the MIL-F-8785C turbulence model speak
them. `FT_PER_M` is the reciprocal of `M_PER_FT`, so `x * FT_PER_M` and `x / M_PER_FT` can differ
in the last bit: where a result depends on it, each caller keeps the expression it always had.
"""

from __future__ import annotations

M_PER_FT = 0.3048
"""Metres per international foot (exact by definition)."""

FT_PER_M = 1.0 / M_PER_FT
"""Feet per metre."""

MPS_PER_KT = 1852.0 / 3600.0
"""Metres per second per knot (1 kt = 1852 m/h, exact)."""

MPS_PER_KT_CALIBRATED = 0.5144
"""The knot rounded to 0.5144 m/s, as the particles' gust model (`testbed.predict.model`) has
always converted W20 from knots: its two gust factors were fitted with this value. It stays
rounded on purpose; the exact `MPS_PER_KT` would change every predicted gust sigma (by 0.0086 %) and
so the flown results."""
