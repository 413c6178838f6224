"""Geometry shared by the detector and the metrics."""

from __future__ import annotations

import numpy as np


def closest_approach(rel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest approach within each interval of a relative position that is linear in between.

    Args:
        rel: (T, 3) relative position of two vehicles at T >= 2 sample times (m).

    Returns:
        (T-1,) the smallest distance inside each interval (m) and (T-1,) where it is reached,
        as a fraction in [0, 1] of the interval.
    """
    r0, dr = rel[:-1], np.diff(rel, axis=0)
    den = np.einsum("ij,ij->i", dr, dr)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(den > 0, -np.einsum("ij,ij->i", r0, dr) / den, 0.0)
    u = np.clip(u, 0.0, 1.0)
    return np.linalg.norm(r0 + u[:, None] * dr, axis=1), u
