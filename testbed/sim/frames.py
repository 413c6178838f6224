"""The local east-north-up (ENU) frame around a scenario's geodetic origin.

The testbed works in ENU metres (x east, y north, z up) around the origin
(lat0, lon0, h0), h0 being the origin's ground height. Geodetic conversion uses pymap3d on the
WGS84 ellipsoid, the ellipsoid JSBSim uses for geodetic latitude. JSBSim's "height above sea
level" (position/h-sl-*) is its geodetic altitude above that ellipsoid, so heights here are
ellipsoidal heights and the testbed's "sea level" is the WGS84 ellipsoid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d


@dataclass(frozen=True)
class LocalFrame:
    """An ENU frame tangent to the WGS84 ellipsoid at a geodetic origin.

    Attributes:
        lat0_deg: geodetic latitude of the origin (deg).
        lon0_deg: longitude of the origin (deg).
        h0_m: ellipsoidal height of the origin (m): the scenario's ground height.
    """

    lat0_deg: float
    lon0_deg: float
    h0_m: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.lat0_deg) and -90.0 < self.lat0_deg < 90.0):
            raise ValueError(f"origin latitude must be in (-90, 90) deg, got {self.lat0_deg}")
        if not (np.isfinite(self.lon0_deg) and -180.0 <= self.lon0_deg <= 360.0):
            raise ValueError(f"origin longitude must be in [-180, 360] deg, got {self.lon0_deg}")
        if not np.isfinite(self.h0_m):
            raise ValueError(f"origin height must be finite, got {self.h0_m}")
        x0, y0, z0 = pymap3d.geodetic2ecef(self.lat0_deg, self.lon0_deg, self.h0_m)
        lat, lon = np.radians(self.lat0_deg), np.radians(self.lon0_deg)
        sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
        # rows: east, north, up unit vectors in ECEF; plain floats for a fast scalar path
        rot = ((-so, co, 0.0), (-sl * co, -sl * so, cl), (cl * co, cl * so, sl))
        object.__setattr__(self, "_ecef0", (float(x0), float(y0), float(z0)))
        object.__setattr__(self, "_rot", tuple(tuple(float(c) for c in row) for row in rot))

    def to_enu(self, lat_deg, lon_deg, h_m) -> np.ndarray:
        """ENU metres (..., 3) of geodetic points (lat deg, lon deg, ellipsoidal height m)."""
        e, n, u = pymap3d.geodetic2enu(lat_deg, lon_deg, h_m, self.lat0_deg, self.lon0_deg, self.h0_m)
        return np.stack(np.broadcast_arrays(e, n, u), axis=-1).astype(float)

    def enu_from_ecef(self, x_m: float, y_m: float, z_m: float) -> tuple[float, float, float]:
        """ENU metres (e, n, u) of one ECEF point (WGS84, metres); scalar and fast.

        The same rotation as pymap3d.ecef2enu, with the origin's ECEF position and the rotation
        computed once.
        """
        x0, y0, z0 = self._ecef0
        dx, dy, dz = x_m - x0, y_m - y0, z_m - z0
        (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = self._rot
        return (a0 * dx + a1 * dy + a2 * dz, b0 * dx + b1 * dy + b2 * dz, c0 * dx + c1 * dy + c2 * dz)

    def to_geodetic(self, enu_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Geodetic (lat deg, lon deg, ellipsoidal height m) of ENU points enu_m (..., 3)."""
        enu = np.asarray(enu_m, dtype=float)
        if enu.shape[-1] != 3:
            raise ValueError(f"enu_m must have shape (..., 3), got {enu.shape}")
        lat, lon, h = pymap3d.enu2geodetic(enu[..., 0], enu[..., 1], enu[..., 2],
                                           self.lat0_deg, self.lon0_deg, self.h0_m)
        return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float), np.asarray(h, dtype=float)


def ned_to_enu(north, east, down) -> np.ndarray:
    """Stack NED components (...,) into ENU vectors (..., 3)."""
    return np.stack(np.broadcast_arrays(east, north, -np.asarray(down)), axis=-1).astype(float)
