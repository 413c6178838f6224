"""The geometry of a directly conflicting pair on a shared path: its direction and its pieces.

`pair_geometry` reads a pair's two cell ranges (the detector's pair visits) and says whether the
two vehicles share a segment of path (a run of cells that touch, SHARED_MIN_CELLS or more), and
in which direction: "same" (in-trail, merges), "opposite" (head-on on a shared segment) or
"crossing" (anything else). For a same-direction pair it cuts vehicle a's range into pieces of
consecutive cells and gives each piece the hull of b's cells that neighbour it; the planner then
orders the two vehicles piece by piece (problem.py), which is a spacing the follower keeps behind
the leader instead of "one vehicle at a time on the whole shared path" (infeasible as soon as both
are on it).

Crossing pairs are cut into pieces too, when a's range holds at least CROSSING_MIN_CELLS cells
(a shorter one would make one or two pieces, no tighter than the whole ranges). The whole ranges
ask the first vehicle to leave all of its neighbourhood of the other path before the second enters
its own: a 90-degree crossing then passes about two neighbourhood radii apart, a 22.5-degree one
(ring_8) about 2 R / sin(22.5 deg). Piece by piece, the second vehicle only keeps out of the part of
its path that neighbours the piece the first is in: at the crossing it keeps about one radius
(plus a piece) away, which is what separation needs (a time gap at the crossing).

Pieces (a partition of a's range [ka0, ka1]): consecutive runs of n cells, n = PIECE_CELLS, or
more when the range is long (at most MAX_PIECES pieces); b's part of a piece is the hull of b's
cells in [kb0, kb1] whose box gap (grid.boxes_near, the detector's rule) to some cell of the
piece is < sigma_req_cells, the zone's largest required separation (every conflict of the zone
has a sigma_req no larger, so no neighbour is missed); a piece that no cell of b neighbours is
dropped. Why the sizes:
- PIECE_CELLS = 4: the follower keeps about (n + sigma_req + 1) cells behind the leader (the
  leader leaves a piece's far end before the follower enters b's part, which starts sigma_req + 1
  cells before the piece's near end with whole cubes, about sigma_req with the path's boxes on a
  straight shared path: docs/planner.md), so n - 1 cells of the spacing are the pieces' price; every
  piece adds a constraint and two breakpoints of b's path. Four cells keep the price at 30 m of a
  spacing of 100-200 m (sigma_req is 8-15 cells of 10 m in the library's scenarios).
- CROSSING_PIECE_CELLS = 1: at a crossing the price of a piece is paid in full (the first
  vehicle must leave the whole piece before the second enters its part), and four-cell pieces
  asked for more than the whole ranges at 90 degrees (1.41 R + 40 m against 2 R; lanes_8 lost
  separation with them); one cell costs 10 m. Pieces that another implies are dropped per order
  (problem._strongest), which keeps the constraint count down.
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
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from testbed.plan.deadline import Deadline
from testbed.plan.grid import boxes_near
from testbed.plan.types import CellSequence, ConflictZone, Detection, ZoneVisit
from testbed.plan.windows import widened_bounds

PIECE_CELLS = 4
MAX_PIECES = 16
SHARED_MIN_CELLS = 15
CROSSING_PIECE_CELLS = 1
CROSSING_MIN_CELLS = 4

Direction = Literal["crossing", "same", "opposite"]
CellRange = tuple[int, int]


@dataclass(frozen=True)
class PairGeometry:
    """How the two vehicles of a pair meet.

    Attributes:
        direction: "same" (a shared segment flown in the same direction: in-trail or a merge),
            "opposite" (a shared segment flown head-on), "crossing" (no shared segment).
        pieces: for "same", and for "crossing" with a range of CROSSING_MIN_CELLS cells or more:
            ((a0, a1), (b0, b1)) per piece, inclusive indices into the two vehicles' cell
            sequences, a's pieces consecutive and in order; else ().
        shared_cells: the number of a's cells that touch a cell of b (gap 0).
    """

    direction: Direction
    pieces: tuple[tuple[CellRange, CellRange], ...]
    shared_cells: int


def pair_geometry(seq_a: CellSequence, ka: CellRange, seq_b: CellSequence, kb: CellRange,
                  sigma_req_cells: float) -> PairGeometry:
    """The direction of a pair and, in the same direction, its pieces (module docstring).

    Args:
        seq_a, seq_b: the two vehicles' cell sequences (the shared segment is read on their
            cells, the neighbours of a piece on their boxes, CellSequence.boxes).
        ka, kb: each vehicle's inclusive index range of the pair (its pair visit).
        sigma_req_cells: the zone's largest required separation (cells).
    """
    a = np.asarray(seq_a.cells[ka[0] : ka[1] + 1])
    b = np.asarray(seq_b.cells[kb[0] : kb[1] + 1])
    di = a[:, None, :] - b[None, :, :]
    touch = np.all(np.abs(di) <= 1, axis=-1)  # gap 0: same or touching cells
    rows = np.flatnonzero(touch.any(axis=1))
    shared = int(rows.size)
    direction: Direction = "crossing"
    if shared >= SHARED_MIN_CELLS:
        jb = np.array([np.flatnonzero(touch[r]).mean() for r in rows])
        slope = float(np.sum((rows - rows.mean()) * (jb - jb.mean())))
        direction = "opposite" if slope < 0.0 else ("same" if slope > 0.0 else "crossing")
    if direction == "opposite" or (direction == "crossing" and a.shape[0] < CROSSING_MIN_CELLS):
        return PairGeometry(direction, (), shared)
    size = PIECE_CELLS if direction == "same" else CROSSING_PIECE_CELLS
    near = boxes_near(seq_a, np.arange(ka[0], ka[1] + 1), seq_b, np.arange(kb[0], kb[1] + 1), sigma_req_cells)
    return PairGeometry(direction, _cut(near, ka, kb, size), shared)


def _cut(near: np.ndarray, ka: CellRange, kb: CellRange, size: int) -> tuple[tuple[CellRange, CellRange], ...]:
    """The pieces of a's range (module docstring) from the (A, B) neighbourhood of the pair's
    cells, `size` cells each (more when the range is long: at most MAX_PIECES)."""
    n_a = near.shape[0]
    n = max(size, math.ceil(n_a / MAX_PIECES))
    pieces = []
    for i0 in range(0, n_a, n):
        i1 = min(i0 + n, n_a) - 1
        cols = np.flatnonzero(near[i0 : i1 + 1].any(axis=0))
        if cols.size:
            pieces.append(((ka[0] + i0, ka[0] + i1), (kb[0] + int(cols[0]), kb[0] + int(cols[-1]))))
    return tuple(pieces)


def pair_ranges(z: ConflictZone) -> tuple[tuple[ZoneVisit, ZoneVisit], ...]:
    """(visit of a, visit of b) for every directly conflicting pair of the zone; a zone without
    pairs (built by hand): every pair conflicts, over the whole visits."""
    if z.pairs:
        return z.pair_visits if z.pair_visits else tuple((z.visit(a), z.visit(b)) for a, b in z.pairs)
    vs = sorted(z.visits, key=lambda v: v.vehicle)
    return tuple((vs[i], vs[j]) for i in range(len(vs)) for j in range(i + 1, len(vs)))


def range_bounds(seq: CellSequence, k0: int, k1: int) -> tuple[float, float, float, float]:
    """(s_in, s_out, t_in, t_out) of the cells k0..k1 (inclusive) of a sequence (m, absolute s),
    widened by its along-track spread as the detector widens zone visits (windows.widened_bounds).
    Every piece's bounds come from here."""
    s_in, s_out, t_in, t_out = widened_bounds(seq, np.array([k0]), np.array([k1]))
    return float(s_in[0]), float(s_out[0]), float(t_in[0]), float(t_out[0])


def link_geometries(detection: Detection, deadline: Deadline, pieces: bool = True
                     ) -> dict[tuple[int, str, str], PairGeometry]:
    """pieces.pair_geometry of every directly conflicting pair (zone id, a, b) of every zone
    whose two vehicles have cell sequences (a zone built by hand may have none); deadline: read
    per zone. pieces False (PlannerConfig.pieces): every pair keeps its whole ranges (its
    direction is still read, so that a head-on is named)."""
    out = {}
    for z in detection.zones:
        deadline.check()
        for va, vb in pair_ranges(z):
            sa, sb = detection.sequences.get(va.vehicle), detection.sequences.get(vb.vehicle)
            if sa is None or sb is None:
                continue
            g = pair_geometry(sa, (va.k_first, va.k_last), sb, (vb.k_first, vb.k_last), z.sigma_req_cells)
            out[(z.zone_id, va.vehicle, vb.vehicle)] = g if pieces else replace(g, pieces=())
    return out


def piece_ranges(detection: Detection, geoms: dict[tuple[int, str, str], PairGeometry]
                  ) -> dict[str, list[tuple[float, float]]]:
    """(s_in, s_out) of every piece per vehicle (m): breakpoints, so that each piece's bounds are knots."""
    out: dict[str, list[tuple[float, float]]] = {}
    for (_, a, b), g in geoms.items():
        for ra, rb in g.pieces:
            for vid, (k0, k1) in ((a, ra), (b, rb)):
                out.setdefault(vid, []).append(range_bounds(detection.sequences[vid], k0, k1)[:2])
    return out
