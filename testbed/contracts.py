"""The contract between the predictor and the detector: what `predict/` hands to `plan/`.

It lives below both so that neither imports the other. Extend it with new fields (with
defaults); do not rename or remove fields. Times are absolute simulation seconds, positions ENU
metres, along-path distances metres from the path's first waypoint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Trajectory:
    """One vehicle's predicted trajectory over the horizon: the detector's input.

    Attributes:
        vehicle: the UAV id.
        t: (T,) sample times (s), increasing.
        pos: (T, 3) predicted mean ENU position (m).
        s: (T,) predicted along-path distance (m), non-decreasing.
        spread_m: (T,) predicted spread radius about the mean (m) at each time; a scalar
            spread (paper mode) is the same value repeated.
        v_min, v_max: the vehicle's airspeed limits (m/s).
        cooperative: False for a mobile obstacle whose speed cannot be changed.
        predicted_until_s: the end of the prediction proper (s); samples after it continue it
            along the known path (detect.extend_trajectory). Default +inf: every sample is
            predicted.
        along_m: (T,) the along-track spread (m): a quantile of |true - mean| distance along the
            path, or None. With it (spread mode "time"), spread_m is the spread across the path
            (cross-track and vertical) and the detector turns along_m into time windows: each
            zone visit's range is widened by it (plan/windows.py).
    """

    vehicle: str
    t: np.ndarray
    pos: np.ndarray
    s: np.ndarray
    spread_m: np.ndarray
    v_min: float
    v_max: float
    cooperative: bool = True
    predicted_until_s: float = float("inf")
    along_m: np.ndarray | None = None
