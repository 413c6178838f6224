"""The geometry of a directly conflicting pair on a shared path: its direction and its pieces.

`pair_geometry` reads a pair's two cell ranges (the detector's pair visits) and says whether the
two vehicles share a segment of path (a run of cells that touch, SHARED_MIN_CELLS or more), and
in which direction: "same" (in-trail, merges), "opposite" (head-on on a shared segment) or
"crossing" (anything else). For a same-direction pair it cuts vehicle a's range into pieces of
consecutive cells and gives each piece the hull of b's cells that neighbour it; the planner then
orders the two vehicles piece by piece (problem.py), which is a spacing the follower keeps behind
the leader instead of "one vehicle at a time on the whole shared path" (infeasible as soon as both
are on it).

Pieces (a partition of a's range [ka0, ka1]): consecutive runs of n cells, n = PIECE_CELLS, or
more when the range is long (at most MAX_PIECES pieces); b's part of a piece is the hull of b's
cells in [kb0, kb1] whose box gap (grid.are_neighbours, the detector's rule) to some cell of the
piece is < sigma_req_cells, the zone's largest required separation (every conflict of the zone
has a sigma_req no larger, so no neighbour is missed); a piece that no cell of b neighbours is
dropped. Why the sizes:
- PIECE_CELLS = 4: the follower keeps about (n + sigma_req + 1) cells behind the leader (the
  leader leaves a piece's far end before the follower enters b's part, which starts sigma_req + 1
  cells before the piece's near end), so n - 1 cells of the spacing are the pieces' price; every
  piece adds a constraint and two breakpoints of b's path. Four cells keep the price at 30 m of a
  spacing of 100-200 m (sigma_req is 8-15 cells of 10 m in the library's scenarios).
- MAX_PIECES = 16: b's part of every piece adds two knots to b's path, so 16 pieces give b about
  32 intervals, which problem.MAX_SEGMENTS_PER_VEHICLE = 64 cuts into the minimum two segments
  each: the pieces do not grow the problem beyond its segment budget.
- SHARED_MIN_CELLS = 15: two straight paths crossing at an angle theta have touching cells
  (gap 0) over about 3 / sin(theta) + 1 cells (more with the predicted means' wander), so 15
  cells (150 m of common path with 10 m cells) keep every crossing steeper than about 12 degrees
  a crossing (one constraint, as the draft), and a shared segment of 150 m or more in-trail. Pieces are sound for any geometry
  (problem.py's docstring); the threshold only chooses where they replace the single constraint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from testbed.plan.grid import are_neighbours

PIECE_CELLS = 4
MAX_PIECES = 16
SHARED_MIN_CELLS = 15

Direction = Literal["crossing", "same", "opposite"]
CellRange = tuple[int, int]


@dataclass(frozen=True)
class PairGeometry:
    """How the two vehicles of a pair meet.

    Attributes:
        direction: "same" (a shared segment flown in the same direction: in-trail or a merge),
            "opposite" (a shared segment flown head-on), "crossing" (no shared segment).
        pieces: for "same": ((a0, a1), (b0, b1)) per piece, inclusive indices into the two
            vehicles' cell sequences, a's pieces consecutive and in order; else ().
        shared_cells: the number of a's cells that touch a cell of b (gap 0).
    """

    direction: Direction
    pieces: tuple[tuple[CellRange, CellRange], ...]
    shared_cells: int


def pair_geometry(cells_a: np.ndarray, ka: CellRange, cells_b: np.ndarray, kb: CellRange,
                  sigma_req_cells: float) -> PairGeometry:
    """The direction of a pair and, in the same direction, its pieces (module docstring).

    Args:
        cells_a, cells_b: (K_a, 3), (K_b, 3) int cell indices of the two vehicles' sequences.
        ka, kb: each vehicle's inclusive index range of the pair (its pair visit).
        sigma_req_cells: the zone's largest required separation (cells).
    """
    a = np.asarray(cells_a[ka[0] : ka[1] + 1])
    b = np.asarray(cells_b[kb[0] : kb[1] + 1])
    di = a[:, None, :] - b[None, :, :]
    touch = np.all(np.abs(di) <= 1, axis=-1)  # gap 0: same or touching cells
    rows = np.flatnonzero(touch.any(axis=1))
    shared = int(rows.size)
    if shared < SHARED_MIN_CELLS:
        return PairGeometry("crossing", (), shared)
    jb = np.array([np.flatnonzero(touch[r]).mean() for r in rows])
    slope = float(np.sum((rows - rows.mean()) * (jb - jb.mean())))
    if slope == 0.0:
        return PairGeometry("crossing", (), shared)
    if slope < 0.0:
        return PairGeometry("opposite", (), shared)
    near = are_neighbours(di, sigma_req_cells)
    n = max(PIECE_CELLS, math.ceil(a.shape[0] / MAX_PIECES))
    pieces = []
    for i0 in range(0, a.shape[0], n):
        i1 = min(i0 + n, a.shape[0]) - 1
        cols = np.flatnonzero(near[i0 : i1 + 1].any(axis=0))
        if cols.size:
            pieces.append(((ka[0] + i0, ka[0] + i1), (kb[0] + int(cols[0]), kb[0] + int(cols[-1]))))
    return PairGeometry("same", tuple(pieces), shared)
