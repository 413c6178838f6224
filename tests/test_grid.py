"""Grid cells, the box-to-box gap, and the exact cell traversal of trajectories."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from testbed.plan.grid import (
    PIECE_EPS,
    are_neighbours,
    cell_gap,
    cell_of,
    cell_sequence,
    cell_sequences,
    centre_distance,
    traverse,
)
from testbed.plan.types import Trajectory


def make_traj(pos, t=None, vehicle="A", spread=None, v_min=15.0, v_max=40.0, cooperative=True):
    pos = np.asarray(pos, dtype=float)
    if t is None:
        t = np.arange(pos.shape[0], dtype=float)
    t = np.asarray(t, dtype=float)
    if pos.shape[0] > 1:
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1))])
    else:
        s = np.zeros(1)
    if spread is None:
        spread = np.zeros(t.size)
    return Trajectory(vehicle, t, pos, s, np.asarray(spread, dtype=float), v_min, v_max, cooperative)


def fine_cells(traj: Trajectory, cell_m: float, per_seg: int = 20000) -> np.ndarray:
    """Cells visited by a dense sampling of the polyline, consecutive duplicates removed."""
    pts = []
    for a, b in zip(traj.pos[:-1], traj.pos[1:]):
        u = np.linspace(0.0, 1.0, per_seg, endpoint=False)[:, None]
        pts.append(a + u * (b - a))
    pts.append(traj.pos[-1:])
    c = cell_of(np.concatenate(pts), cell_m)
    keep = np.ones(c.shape[0], dtype=bool)
    keep[1:] = np.any(c[1:] != c[:-1], axis=1)
    return c[keep]


def test_cell_of_floors_negative_coordinates():
    assert cell_of(np.array([[-0.1, 0.0, 9.99]]), 10.0).tolist() == [[-1, 0, 0]]
    assert cell_of(np.array([-10.0, 10.0, -20.5]), 10.0).tolist() == [-1, 1, -3]


def test_known_straight_line_times_and_lengths():
    # 10 m/s along east from x=5 to x=35: cells 0..3, entries every second after 0.5 s.
    tr = make_traj([[5, 1, 1], [15, 1, 1], [25, 1, 1], [35, 1, 1]], v_min=5.0, v_max=20.0)
    seq = cell_sequence(tr, 10.0)
    assert seq.cells.tolist() == [[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]]
    np.testing.assert_allclose(seq.t_in, [0.0, 0.5, 1.5, 2.5])
    np.testing.assert_allclose(seq.t_out, [0.5, 1.5, 2.5, 3.0])
    np.testing.assert_allclose(seq.length_m, [5.0, 10.0, 10.0, 5.0])
    np.testing.assert_allclose(seq.s_in, [0.0, 5.0, 15.0, 25.0])
    np.testing.assert_allclose(seq.s_out, [5.0, 15.0, 25.0, 30.0])
    np.testing.assert_allclose(seq.stay_min, seq.length_m / 20.0)
    np.testing.assert_allclose(seq.stay_max, seq.length_m / 5.0)


def test_fast_sparse_samples_skip_no_cell():
    # 40 m/s diagonal climb with 1 s samples and 10 m cells: each segment crosses ~10 cells.
    t = np.arange(11.0)
    d = np.array([0.8, 0.55, 0.05])
    d *= 40.0 / np.linalg.norm(d)
    pos = np.array([3.3, -7.1, 101.2]) + t[:, None] * d
    tr = make_traj(pos, t)
    seq = cell_sequence(tr, 10.0)
    np.testing.assert_array_equal(seq.cells, fine_cells(tr, 10.0))
    # consecutive cells share a face: exactly one index changes by one
    step = np.abs(np.diff(seq.cells, axis=0))
    assert np.all(step.sum(axis=1) == 1)
    assert seq.cells.shape[0] > 2 * t.size


def test_descending_and_revisited_cells():
    # out west and back east: the start cell appears again at the end
    tr = make_traj([[5, 5, 5], [-25, 5, 5], [5, 5, 5]], t=[0.0, 3.0, 6.0])
    seq = cell_sequence(tr, 10.0)
    assert seq.cells[:, 0].tolist() == [0, -1, -2, -3, -2, -1, 0]
    np.testing.assert_allclose(seq.t_in, [0.0, 0.5, 1.5, 2.5, 3.5, 4.5, 5.5])
    np.testing.assert_allclose(seq.length_m, [5, 10, 10, 10, 10, 10, 5])


def test_stationary_and_single_sample():
    tr = make_traj([[1, 2, 3], [1, 2, 3], [1, 2, 3]])
    seq = cell_sequence(tr, 10.0)
    assert seq.cells.tolist() == [[0, 0, 0]]
    assert (seq.t_in[0], seq.t_out[0], seq.length_m[0]) == (0.0, 2.0, 0.0)
    one = cell_sequence(make_traj([[11.0, 2.0, 3.0]], t=[4.0]), 10.0)
    assert one.cells.tolist() == [[1, 0, 0]]
    assert (one.t_in[0], one.t_out[0]) == (4.0, 4.0)


def test_corner_crossing_drops_only_touched_cells():
    # passes exactly through the corner (10, 10): cells (0,0) then (1,1), nothing in between
    tr = make_traj([[5, 5, 1], [15, 15, 1]])
    seq = cell_sequence(tr, 10.0)
    assert seq.cells[:, :2].tolist() == [[0, 0], [1, 1]]
    np.testing.assert_allclose(seq.t_out[0], 0.5)


def test_batch_matches_single_and_spread_max():
    a = make_traj([[0.5, 0.5, 0.5], [30.5, 0.5, 0.5]], spread=[2.0, 8.0], vehicle="A")
    b = make_traj([[0.5, 0.5, 0.5], [0.5, 0.5, 30.5]], t=[5.0, 6.0], spread=[6.0, 1.0], vehicle="B")
    (sa, wa), (sb, wb) = traverse([a, b], 10.0)
    np.testing.assert_array_equal(sa.cells, cell_sequence(a, 10.0).cells)
    np.testing.assert_array_equal(sb.t_in, cell_sequence(b, 10.0).t_in)
    assert set(cell_sequences([a, b], 10.0)) == {"A", "B"}
    # A: spread 2 -> 8 over 1 s, cell 0 left at u = 9.5/30; cell 3 ends at 8
    np.testing.assert_allclose(wa, [2 + 6 * 9.5 / 30, 2 + 6 * 19.5 / 30, 2 + 6 * 29.5 / 30, 8.0])
    np.testing.assert_allclose(wb, [6.0, 6 - 5 * 9.5 / 30, 6 - 5 * 19.5 / 30, 6 - 5 * 29.5 / 30])


def test_bad_input_is_rejected():
    with pytest.raises(ValueError):
        cell_sequence(make_traj([[0, 0, 0], [1, 0, 0]], t=[1.0, 1.0]), 10.0)
    with pytest.raises(ValueError):
        cell_sequence(make_traj([[0, 0, 0], [1, 0, 0]]), 0.0)
    with pytest.raises(ValueError):
        cell_sequence(make_traj([[0, 0, 0], [1, 0, 0]], v_min=0.0), 10.0)
    with pytest.raises(ValueError):
        cell_sequence(make_traj([[0, 0, 0], [1, 0, 0]], spread=[1.0, np.nan]), 10.0)
    with pytest.raises(ValueError):
        cell_sequence(make_traj([[0, 0, 0], [1, 0, 0]], spread=[1.0, -1.0]), 10.0)


coord = st.floats(-200.0, 200.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(coord, coord, coord), min_size=2, max_size=6),
       st.floats(3.0, 25.0))
def test_traversal_matches_dense_sampling(points, cell_m):
    pos = np.array(points)
    tr = make_traj(pos)
    seq = cell_sequence(tr, cell_m)
    # continuity and totals
    np.testing.assert_allclose(seq.t_in[1:], seq.t_out[:-1])
    np.testing.assert_allclose(seq.s_in[1:], seq.s_out[:-1])
    assert seq.t_in[0] == tr.t[0] and seq.t_out[-1] == tr.t[-1]
    np.testing.assert_allclose(seq.length_m.sum(), np.linalg.norm(np.diff(pos, axis=0), axis=1).sum(),
                               rtol=1e-9, atol=1e-9)
    assert np.all(seq.t_out >= seq.t_in)
    # every interpolated point of a cell's time window lies in that closed cube
    for k in range(seq.cells.shape[0]):
        for tq in np.linspace(seq.t_in[k], seq.t_out[k], 5):
            p = np.array([np.interp(tq, tr.t, tr.pos[:, a]) for a in range(3)])
            lo = seq.cells[k] * cell_m
            assert np.all(p >= lo - 1e-6) and np.all(p <= lo + cell_m + 1e-6)
    # the dense sampling sees no cell that the traversal missed (a point exactly on a cell
    # boundary, e.g. an end point on a grid plane, belongs to the closed cube of a listed cell)
    dense = fine_cells(tr, cell_m, per_seg=2000)
    listed = {tuple(c) for c in seq.cells}
    missing = np.array([c for c in dense if tuple(c) not in listed]).reshape(-1, 3)
    if missing.size:
        u = np.linspace(0.0, 1.0, 2001)[:, None]
        pts = np.concatenate([a + u * (b - a) for a, b in zip(pos[:-1], pos[1:])])
        inside_missing = np.all(np.floor(pts / cell_m)[:, None, :] == missing[None], axis=2).any(axis=1)
        lo = seq.cells * cell_m
        out = np.maximum(lo[None] - pts[inside_missing, None], pts[inside_missing, None] - lo[None] - cell_m)
        # up to PIECE_EPS of a segment may be merged into the neighbouring cell (edge/corner cuts)
        tol = PIECE_EPS * np.linalg.norm(np.diff(pos, axis=0), axis=1).max() + 1e-12
        assert np.all(np.maximum(out, 0).max(axis=2).min(axis=1) <= tol)


def test_gap_values():
    assert cell_gap(np.array([0, 0, 0])) == 0.0
    assert cell_gap(np.array([1, -1, 1])) == 0.0  # corner contact
    assert cell_gap(np.array([2, 0, 0])) == 1.0
    np.testing.assert_allclose(cell_gap(np.array([3, -4, 1])), np.sqrt(4 + 9))
    assert are_neighbours(np.array([3, 0, 0]), 2.5) and not are_neighbours(np.array([4, 0, 0]), 2.5)
    # strict: a gap exactly equal to sigma_req is not a neighbour (distance >= sigma_req holds)
    assert not are_neighbours(np.array([3, 0, 0]), 2.0)


def test_gap_is_conservative_exhaustively():
    """For all index differences on a small grid, random points of the two cubes are never
    closer than the gap, and the closest corners attain it (the gap is the exact minimum)."""
    rng = np.random.default_rng(7)
    r = np.arange(-4, 5)
    di = np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3)  # 729 offsets
    gap = cell_gap(di)
    n = 400
    pa = rng.random((di.shape[0], n, 3))
    pb = di[:, None, :] + rng.random((di.shape[0], n, 3))
    d = np.linalg.norm(pa - pb, axis=2).min(axis=1)
    assert np.all(d >= gap - 1e-12)
    # attained: the nearest points of the two boxes
    qa = np.clip(di.astype(float), 0.0, 1.0)  # point of A nearest to box B
    qb = np.clip(qa, di, di + 1.0)
    np.testing.assert_allclose(np.linalg.norm(qa - qb, axis=1), gap, atol=1e-12)
    # so for every sigma_req, non-neighbours are separated by at least sigma_req
    for sigma in (0.5, 1.0, 2.0, 2.7, 4.0):
        far = ~are_neighbours(di, sigma)
        assert np.all(d[far] >= sigma)


def test_centre_distance_is_not_conservative():
    """The draft's Fig. 4a: with the centre distance, cells 2 apart are 'not neighbours' at
    sigma_req = 2, yet points in them can be 1 cell apart - closer than two points in one cell."""
    di = np.array([2, 0, 0])
    sigma = 2.0
    assert not (centre_distance(di) < sigma)  # centre test says: no conflict
    a = np.array([0.999, 0.5, 0.5])
    b = np.array([2.001, 0.5, 0.5])  # in cell (2, 0, 0)
    assert np.all(np.floor(b) == di) and np.all(np.floor(a) == 0)
    assert np.linalg.norm(a - b) < sigma * 0.6  # far below the required separation
    # whereas the box gap flags it
    assert are_neighbours(di, sigma)
    # and in general the centre test misses pairs closer than sigma by up to sqrt(3) cells
    r = np.arange(-4, 5)
    dd = np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3)
    missed = (centre_distance(dd) >= sigma) & (cell_gap(dd) < sigma)
    assert missed.sum() > 0


def test_path_boxes_hold_the_mean_inside_each_cell_and_stay_in_the_cube():
    """boxes="path": every point of the piecewise-linear mean inside a cell lies in that cell's
    box, the box lies in the cube, and a straight east-west line has a flat box (its own
    north and up); "cells" leaves the whole cubes."""
    tr = make_traj([[-31.0, 4.0, 103.0], [12.0, 4.0, 103.0], [40.0, 29.0, 96.0]], t=[0.0, 2.0, 4.0])
    seq = cell_sequence(tr, 10.0, boxes="path")
    lo, hi = seq.boxes
    assert np.all(lo >= seq.cells) and np.all(hi <= seq.cells + 1) and np.all(lo <= hi)
    tf = np.linspace(0.0, 4.0, 4001)
    pts = np.stack([np.interp(tf, tr.t, tr.pos[:, k]) for k in range(3)], axis=1) / 10.0
    k = np.searchsorted(seq.t_in, tf, side="right") - 1
    inside = np.all(np.floor(pts) == seq.cells[k], axis=1)  # skip instants on a cell face
    assert inside.mean() > 0.95
    assert np.all(pts[inside] >= lo[k[inside]] - 1e-9) and np.all(pts[inside] <= hi[k[inside]] + 1e-9)
    first = seq.cells[:, 0] < 1  # the first leg, east along y = 4, z = 103
    assert np.allclose(lo[first, 1:], [0.4, 10.3]) and np.allclose(hi[first, 1:], [0.4, 10.3])
    whole = cell_sequence(tr, 10.0)
    assert whole.box_lo is None
    np.testing.assert_array_equal(whole.boxes[1], whole.cells + 1.0)
