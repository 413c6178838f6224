"""The spread of each cell in cells, by spread mode: the sigma_i of sigma_req (step 1 of detect).

sigma_req of a pair of cells = sigma_i + sigma_j + sigma_safe (detect.py's docstring), sigma_i
being a spread of vehicle i (m) divided by cell_m. The modes (`testbed.config.SpreadMode`):
"paper", the largest spread of the vehicle over the whole horizon (one value per vehicle and
iteration, as the draft); "encounter", the largest spread while its mean is inside the cell
concerned (grid.traverse gives it per cell); "time", the same per cell, but of a spread that is
only the spread across the path (Trajectory.spread_m without the along-track part, which
becomes time windows, plan/windows.py). docs/detector.md section 2.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from testbed.config import SpreadMode, choices
from testbed.contracts import Trajectory

SPREAD_MODES: tuple[str, ...] = choices(SpreadMode)
"""The valid spread modes, in their written order."""


def _sigma_paper(traj: Trajectory, cell_spread_m: np.ndarray, cell_m: float) -> np.ndarray:
    """(K,) the vehicle's largest spread over the horizon (cells), the same for every cell."""
    return np.full(cell_spread_m.shape[0], float(np.max(traj.spread_m)) / cell_m)


def _sigma_encounter(traj: Trajectory, cell_spread_m: np.ndarray, cell_m: float) -> np.ndarray:
    """(K,) the largest spread while the mean is inside each cell (cells)."""
    return cell_spread_m / cell_m


_SIGMA: dict[SpreadMode, Callable[[Trajectory, np.ndarray, float], np.ndarray]] = {
    "paper": _sigma_paper,
    "encounter": _sigma_encounter,
    "time": _sigma_encounter,
}
"""The sigma of each mode; its keys are SPREAD_MODES (tests/test_detect.py checks it)."""


def check_spread_mode(mode: str) -> None:
    """Raise ValueError naming the valid modes unless `mode` is one of SPREAD_MODES."""
    if mode not in SPREAD_MODES:
        valid = ", ".join(repr(m) for m in SPREAD_MODES)
        raise ValueError(f"unknown spread mode {mode!r}: expected one of {valid}")


def cell_sigma(mode: SpreadMode, traj: Trajectory, cell_spread_m: np.ndarray,
               cell_m: float) -> np.ndarray:
    """sigma of each cell of one vehicle's sequence (cells).

    Args:
        mode: a spread mode (SPREAD_MODES).
        traj: the vehicle's trajectory (its (T,) spread_m, m).
        cell_spread_m: (K,) largest spread while the mean is in each of its K cells (m), from
            grid.traverse.
        cell_m: cell edge (m), > 0.

    Returns:
        (K,) float sigma (cells).
    """
    check_spread_mode(mode)
    return _SIGMA[mode](traj, cell_spread_m, cell_m)
