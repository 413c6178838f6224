"""Conflict detection: known-answer encounters, both spread modes, the paper's Table I, the
coverage of zones against a brute-force reference, and the separation guarantee (hypothesis)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from testbed.config import SpreadMode, choices
from testbed.geometry import closest_approach
from testbed.plan.detect import detect
from testbed.plan.grid import box_gap2
from testbed.plan.types import Trajectory

CELL = 10.0
SAFE = 2.0


def straight(vid, p0, heading_deg=None, v=30.0, p1=None, t0=0.0, horizon=30.0, dt=1.0,
             spread=0.0, cooperative=True, v_min=15.0, v_max=40.0, climb=0.0):
    """Straight constant-speed trajectory; heading clockwise from north (ENU), or towards p1."""
    p0 = np.asarray(p0, dtype=float)
    if p1 is not None:
        d = np.asarray(p1, dtype=float) - p0
        u = d / np.linalg.norm(d)
    else:
        h = np.deg2rad(heading_deg)
        u = np.array([np.sin(h), np.cos(h), climb])
        u /= np.linalg.norm(u)
    t = np.arange(t0, t0 + horizon + 1e-9, dt)
    s = v * (t - t0)
    pos = p0 + s[:, None] * u
    sp = np.broadcast_to(np.asarray(spread, dtype=float), t.shape).copy()
    return Trajectory(vid, t, pos, s, sp, v_min, v_max, cooperative)


def true_min(a: Trajectory, b: Trajectory, n: int = 20001) -> float:
    """Distance between the two piecewise-linear means on a fine common time grid."""
    t = np.linspace(max(a.t[0], b.t[0]), min(a.t[-1], b.t[-1]), n)
    pa = np.stack([np.interp(t, a.t, a.pos[:, k]) for k in range(3)], axis=1)
    pb = np.stack([np.interp(t, b.t, b.pos[:, k]) for k in range(3)], axis=1)
    return float(np.linalg.norm(pa - pb, axis=1).min())


def min_distance(a: Trajectory, b: Trajectory) -> tuple[float, float]:
    """Exact minimum distance between two piecewise-linear mean trajectories over common times.

    Both are interpolated on the union of their sample times inside the common interval; on
    each sub-interval the relative position is linear in time, so the minimum is found in
    closed form.

    Returns:
        (d_min_m, t_at_s); (inf, nan) when the time spans do not overlap.
    """
    t0 = max(a.t[0], b.t[0])
    t1 = min(a.t[-1], b.t[-1])
    if t0 > t1:
        return float("inf"), float("nan")
    tt = np.union1d(a.t[(a.t >= t0) & (a.t <= t1)], b.t[(b.t >= t0) & (b.t <= t1)])
    tt = np.union1d(tt, [t0, t1])

    def at(tr: Trajectory) -> np.ndarray:
        return np.stack([np.interp(tt, tr.t, tr.pos[:, k]) for k in range(3)], axis=1)

    r = at(a) - at(b)
    if tt.size == 1:
        return float(np.linalg.norm(r[0])), float(tt[0])
    d, u = closest_approach(r)
    k = int(np.argmin(d))
    return float(d[k]), float(tt[k] + u[k] * (tt[k + 1] - tt[k]))


def min_distance_check(trajectories: list[Trajectory]) -> dict[tuple[str, str], tuple[float, float]]:
    """`min_distance` of every pair (a < b by id): {(a, b): (d_min_m, t_at_s)}."""
    trs = sorted(trajectories, key=lambda tr: tr.vehicle)
    out = {}
    for i in range(len(trs)):
        for j in range(i + 1, len(trs)):
            out[(trs[i].vehicle, trs[j].vehicle)] = min_distance(trs[i], trs[j])
    return out


def pair_zones(det, a, b):
    return [z for z in det.zones if a in z.vehicles and b in z.vehicles]


def collides(det, a, b):
    return any({c.a, c.b} == {a, b} for c in det.collisions)


# ---------------------------------------------------------------------------- known answers

@pytest.mark.parametrize("boxes, y_b, conflict", [("cells", 29.9, True), ("cells", 30.1, False),
                                                   ("path", 24.9, True), ("path", 25.1, False)])
def test_parallel_tracks_at_the_threshold(boxes, y_b, conflict):
    # sigma_req = 2 cells. Whole cubes: from cell row 0, rows 1 and 2 are neighbours (gap 0, 1),
    # row 3 is not. The path's boxes: the tracks' own distance against 20 m, wherever the cell
    # planes fall (whole cubes flag both of these: rows 0 and 2)
    a = straight("A", (-300, 5, 105), 90, v=20)
    b = straight("B", (-300, y_b, 105), 90, v=20)
    det = detect([a, b], CELL, SAFE, boxes=boxes)
    assert det.has_collision is conflict
    assert (len(det.zones) == 1) is conflict
    if not conflict or boxes == "path":
        assert (true_min(a, b) < SAFE * CELL) is conflict
    if boxes == "path":
        assert detect([a, b], CELL, SAFE, boxes="cells").has_collision


@pytest.mark.parametrize("y_a, y_b, conflict", [(0.1, 19.9, True), (9.9, 30.1, False)])
def test_parallel_tracks_just_inside_and_outside_20_m(y_a, y_b, conflict):
    # true distance 19.8 m < 20 m must be flagged; 20.2 m where the cells are 2 rows apart is free
    a = straight("A", (-300, y_a, 105), 90, v=20)
    b = straight("B", (-300, y_b, 105), 90, v=20)
    det = detect([a, b], CELL, SAFE)
    assert det.has_collision is conflict
    d = true_min(a, b)
    assert (d < SAFE * CELL) is conflict
    if conflict:
        assert det.roles == {"A": "direct", "B": "direct"}
    else:
        assert det.zones == () and det.roles == {"A": "free", "B": "free"}


def test_crossing_90_degrees_known_zone():
    a = straight("A", (-295, 5, 105), 90, v=30)   # east along y = 5, x = 5 at t = 10
    b = straight("B", (5, -295, 105), 0, v=30)    # north along x = 5, y = 5 at t = 10
    det = detect([a, b], CELL, SAFE)
    assert len(det.zones) == 1 and det.has_collision
    z = det.zones[0]
    assert z.vehicles == ("A", "B")
    for vid in "AB":
        v = z.visit(vid)
        seq = det.sequences[vid]
        # conflicting cells: index -2..2 along the track (gap max(|i|-1, 0) < 2)
        along = seq.cells[v.k_first:v.k_last + 1, 0 if vid == "A" else 1]
        assert along.tolist() == [-2, -1, 0, 1, 2]
        assert v.s_in == pytest.approx(275.0) and v.s_out == pytest.approx(325.0)
        assert v.t_in == pytest.approx(275 / 30) and v.t_out == pytest.approx(325 / 30)
    assert z.arrival_mean_s == pytest.approx(275 / 30) and z.arrival_std_s == pytest.approx(0.0)
    assert z.sigma_req_cells == SAFE
    (c,) = det.collisions
    assert (c.a, c.b, c.zone_id) == ("A", "B", 0)
    assert c.t_start == pytest.approx(275 / 30) and c.t_end == pytest.approx(325 / 30)


def test_crossing_90_degrees_apart_in_time_is_a_zone_without_collision():
    a = straight("A", (-295, 5, 105), 90, v=30)
    b = straight("B", (5, -595, 105), 0, v=30)  # reaches the crossing 10 s after A
    det = detect([a, b], CELL, SAFE)
    assert len(det.zones) == 1 and not det.zones[0].collision and not det.has_collision
    z = det.zones[0]
    assert z.visit("A").t_out < z.visit("B").t_in
    assert det.roles == {"A": "free", "B": "free"}
    assert true_min(a, b) >= SAFE * CELL


def test_time_margin_turns_a_near_miss_into_a_collision():
    # whole cubes
    a = straight("A", (-295, 5, 105), 90, v=30)  # leaves the zone (x = 30) at 325/30 s
    b = straight("B", (5, -405, 105), 0, v=30)   # enters it (y = -20) 2 s later
    z = detect([a, b], CELL, SAFE, boxes="cells").zones[0]
    assert not z.collision
    assert z.visit("B").t_in - z.visit("A").t_out == pytest.approx(2.0)
    assert not detect([a, b], CELL, SAFE, time_margin_s=1.9, boxes="cells").has_collision
    det = detect([a, b], CELL, SAFE, time_margin_s=2.1, boxes="cells")
    (c,) = det.collisions
    assert c.t_start == pytest.approx(325 / 30) and c.t_end == pytest.approx(325 / 30 + 2)


def test_crossing_30_degrees_matches_brute_force():
    a = straight("A", (-295, 5, 105), 90, v=30)
    b = straight("B", (5 - 300 * np.sin(np.deg2rad(60)), 5 - 300 * np.cos(np.deg2rad(60)), 105),
                 60, v=30)  # 30 degrees off A's course, through (5, 5) at t = 10
    det = detect([a, b], CELL, SAFE)
    assert len(det.zones) == 1 and det.has_collision
    check_zone_coverage(det, [a, b], "paper", exact=True)
    # a shallow crossing has a longer zone than a right-angle one
    za = det.zones[0].visit("A")
    assert za.k_last - za.k_first + 1 > 5
    assert true_min(a, b) < 1.0


def test_head_on():
    a = straight("A", (-295, 5, 105), 90, v=30)
    b = straight("B", (305, 5, 105), 270, v=30)  # meet at x = 5, t = 10
    det = detect([a, b], CELL, SAFE)
    assert det.has_collision
    (c,) = det.collisions
    assert c.t_start <= 10.0 <= c.t_end
    # on a shared line the zone is the whole common stretch of path
    z = det.zones[0]
    assert z.visit("A").s_in == pytest.approx(0.0) and z.visit("B").s_in == pytest.approx(0.0)


def test_overtaking_on_one_path():
    slow = straight("S", (5, 5, 105), 90, v=20)
    fast = straight("F", (-195, 5, 105), 90, v=40)  # catches up at t = 10, x = 205
    det = detect([slow, fast], CELL, SAFE)
    assert det.has_collision and len(det.zones) == 1
    (c,) = det.collisions
    assert c.t_start <= 10.0 <= c.t_end


def test_in_trail_following_is_a_collision_only_when_it_closes_in():
    # the zone is the whole shared path and both are in it at once; the collision test is cell by
    # cell (windows.cells_collide), so following 200 m behind at the same speed is no collision
    lead = straight("L", (205, 5, 105), 90, v=30)
    trail = straight("T", (5, 5, 105), 90, v=30)  # 200 m behind, same speed: never closer
    det = detect([lead, trail], CELL, SAFE)
    assert len(det.zones) == 1 and not det.has_collision
    assert min_distance(lead, trail)[0] == pytest.approx(200.0)
    closing = straight("T", (5, 5, 105), 90, v=40)  # 10 m/s faster: within 20 m after 18 s
    assert detect([lead, closing], CELL, SAFE).has_collision


@pytest.mark.parametrize("dz, conflict", [(45.0, False), (25.0, False), (15.0, True)])
def test_vertical_separation(dz, conflict):
    # cells k = 10 and k = floor((105 + dz) / 10) = 15, 13, 12: gap 4, 2 (free at
    # sigma_req = 2) and 1
    a = straight("A", (-295, 5, 105), 90, v=30)
    b = straight("B", (5, -295, 105 + dz), 0, v=30)
    det = detect([a, b], CELL, SAFE)
    assert det.has_collision is conflict
    assert (len(det.zones) > 0) is conflict
    assert min_distance(a, b)[0] == pytest.approx(dz, abs=1e-9)


def test_three_paths_through_one_point_form_one_zone():
    trs = [straight(f"U{i}", (5 - 300 * np.sin(np.deg2rad(h)), 5 - 300 * np.cos(np.deg2rad(h)), 105),
                    h, v=30) for i, h in enumerate((0, 60, 120))]
    det = detect(trs, CELL, SAFE)
    assert len(det.zones) == 1
    z = det.zones[0]
    assert z.vehicles == ("U0", "U1", "U2")
    assert z.collision and len(det.collisions) == 3
    assert {(c.a, c.b) for c in det.collisions} == {("U0", "U1"), ("U0", "U2"), ("U1", "U2")}
    assert all(r == "direct" for r in det.roles.values())
    check_zone_coverage(det, trs, "paper", exact=False)
    # the zone's cells are every cell of the three visits
    n = sum(v.k_last - v.k_first + 1 for v in z.visits)
    assert z.cells.shape[1] == 3 and z.cells.shape[0] <= n


def test_noncooperative_intruder_and_roles():
    a = straight("A", (-295, 5, 105), 90, v=30)
    intruder = straight("X", (5, -295, 105), 0, v=30, cooperative=False)
    c = straight("C", (105, -595, 105), 0, v=30)   # crosses A's path at x = 105 long after A
    far = straight("D", (-295, 2005, 105), 90, v=30)
    det = detect([a, intruder, c, far], CELL, SAFE)
    assert det.roles == {"A": "direct", "X": "noncooperative", "C": "indirect", "D": "free"}
    assert collides(det, "A", "X") and not collides(det, "A", "C")
    assert pair_zones(det, "A", "C") and not pair_zones(det, "C", "X")
    # a non-cooperative vehicle keeps its role even when nothing is near it
    alone = detect([straight("X", (0, 0, 0), 0, cooperative=False)], CELL, SAFE)
    assert alone.roles == {"X": "noncooperative"} and alone.zones == ()


def test_input_order_does_not_matter_and_zones_are_sorted():
    trs = [straight(f"U{i}", (5 - 300 * np.sin(np.deg2rad(h)), 5 - 300 * np.cos(np.deg2rad(h)), 105),
                    h, v=v) for i, (h, v) in enumerate([(0, 30), (90, 25), (45, 20), (200, 35)])]
    trs.append(straight("W", (-295, 205, 105), 90, v=30))
    d1 = detect(trs, CELL, SAFE)
    d2 = detect(trs[::-1], CELL, SAFE)
    assert [(z.vehicles, z.visits) for z in d1.zones] == [(z.vehicles, z.visits) for z in d2.zones]
    assert d1.collisions == d2.collisions and d1.roles == d2.roles
    keys = [(min(v.t_in for v in z.visits), z.vehicles) for z in d1.zones]
    assert keys == sorted(keys)
    assert [z.zone_id for z in d1.zones] == list(range(len(d1.zones)))
    for z in d1.zones:
        assert list(z.vehicles) == sorted(z.vehicles)


def test_bad_arguments():
    a = straight("A", (0, 0, 0), 0)
    with pytest.raises(ValueError):
        detect([a, a], CELL, SAFE)
    with pytest.raises(ValueError, match=r"unknown spread mode 'fast': expected one of 'paper', 'encounter'"):
        detect([a], CELL, SAFE, mode="fast")
    with pytest.raises(ValueError):
        detect([a], CELL, -1.0)
    with pytest.raises(ValueError, match=r"unknown boxes 'cube': expected one of 'path', 'cells'"):
        detect([a], CELL, SAFE, boxes="cube")
    assert detect([], CELL, SAFE).zones == ()


# ---------------------------------------------------------------------------- spread modes

def test_every_spread_mode_of_the_config_is_a_detector_mode():
    a = straight("A", (-300, 0, 100), 90, spread=np.linspace(0.0, 30.0, 31))
    b = straight("B", (0, -300, 100), 0, spread=np.linspace(0.0, 30.0, 31))
    for mode in choices(SpreadMode):
        assert detect([a, b], CELL, SAFE, mode=mode).has_collision

def test_paper_mode_uses_the_horizon_max_and_encounter_mode_the_local_spread():
    # spreads grow from 0 to 30 m over the horizon; the crossing happens at t = 5 (spread 5 m)
    # with 45 m of vertical offset: 4 cells of gap
    grow = np.linspace(0.0, 30.0, 31)
    a = straight("A", (-145, 5, 105), 90, v=30, spread=grow)
    b = straight("B", (5, -145, 150), 0, v=30, spread=grow)
    paper = detect([a, b], CELL, SAFE, mode="paper")
    enc = detect([a, b], CELL, SAFE, mode="encounter")
    # paper: 3 + 3 + 2 = 8 cells > 4: a collision
    assert paper.has_collision and paper.zones[0].sigma_req_cells == pytest.approx(8.0)
    # encounter: about 0.5 + 0.5 + 2 = 3 cells < 4 near the crossing: free
    assert enc.zones == () and not enc.has_collision
    # and the encounter answer is right: means stay apart by more than the spreads plus 20 m
    t = a.t
    d = np.linalg.norm(a.pos - b.pos, axis=1)
    assert np.all(d >= a.spread_m + b.spread_m + SAFE * CELL)


def test_encounter_mode_sigma_is_the_spread_in_the_cells_concerned():
    a = straight("A", (-295, 5, 105), 90, v=30, spread=np.linspace(0.0, 30.0, 31))
    b = straight("B", (5, -295, 105), 0, v=30, spread=10.0)
    z = detect([a, b], CELL, SAFE, mode="encounter").zones[0]
    # A's spread where it conflicts (x up to ~5 cells past the crossing at t = 10): ~10-12 m
    assert 2.0 + 1.0 + 1.0 < z.sigma_req_cells < 2.0 + 1.0 + 1.4
    zp = detect([a, b], CELL, SAFE, mode="paper").zones[0]
    assert zp.sigma_req_cells == pytest.approx(2.0 + 1.0 + 3.0)
    assert zp.visit("A").k_last - zp.visit("A").k_first > z.visit("A").k_last - z.visit("A").k_first


# ---------------------------------------------------------------------------- Table I

def table_one(t0, horizon, speeds, wind_along=0.0, spread=15.5):
    """The draft's three UAVs (method.md section 6) at 100 m, flying straight at constant ground
    speed = airspeed + wind component along the track, from where they are at t0."""
    legs = {"UAV1": ((-500, 0), (500, 0)), "UAV2": ((0, -500), (0, 500)),
            "UAV3": ((-500, 300), (500, 300))}
    vmax = {"UAV1": 40.0, "UAV2": 20.0, "UAV3": 40.0}
    out = []
    for vid, (p0, p1) in legs.items():
        g = speeds[vid] + wind_along
        p0 = np.array([*p0, 100.0]); p1 = np.array([*p1, 100.0])
        u = (p1 - p0) / 1000.0
        t = np.arange(t0, t0 + horizon + 1e-9, 1.0)
        s = np.minimum(g * t, 1000.0)
        out.append(Trajectory(vid, t, p0 + s[:, None] * u, s, np.full(t.size, spread),
                              15.0, vmax[vid]))
    return out


def test_table_one_initial_speed_15_with_wind():
    # sigma_req = 1.55 + 1.55 + 2 = 5.1 cells = 51 m, the draft's minimum separation; 30 s
    # horizon. At t = 0 the UAVs fly at their initial 15 m/s: at 30 s they are 50 m from the
    # crossing, 70.7 m apart, and the grid finds no conflict (the draft: nothing at t = 0).
    slow = {"UAV1": 15.0, "UAV2": 15.0, "UAV3": 15.0}
    at0 = detect(table_one(0.0, 30.0, slow), CELL, SAFE, mode="paper")
    assert not at0.has_collision and at0.zones == ()
    # At t = 3 with the (1, 1) m/s wind along each track (16 m/s ground) both reach the
    # crossing at 31.25 s: the collision the draft reports "at t = 31 s".
    at3 = detect(table_one(3.0, 30.0, slow, 1.0), CELL, SAFE, mode="paper")
    (c,) = at3.collisions
    assert (c.a, c.b) == ("UAV1", "UAV2") and c.t_start <= 31.25 <= c.t_end
    assert at3.zones[0].sigma_req_cells * CELL == pytest.approx(51.0)
    assert at3.roles == {"UAV1": "direct", "UAV2": "direct", "UAV3": "free"}
    # (With 16 m/s already from t = 0 the pair is flagged at t = 0: the 51 m neighbourhood of
    # the crossing is entered at about 27.5 s, inside the horizon.)
    assert detect(table_one(0.0, 30.0, slow, 1.0), CELL, SAFE, mode="paper").has_collision
    # Over the whole flight (63 s) at 16 m/s: also the UAV2-UAV3 zone, without collision.
    full = detect(table_one(0.0, 63.0, slow, 1.0), CELL, SAFE, mode="paper")
    assert collides(full, "UAV1", "UAV2") and not collides(full, "UAV2", "UAV3")
    (z23,) = pair_zones(full, "UAV2", "UAV3")
    assert z23.visit("UAV3").t_out < z23.visit("UAV2").t_in
    assert not pair_zones(full, "UAV1", "UAV3")  # parallel, 300 m apart
    assert full.roles["UAV3"] == "indirect"


def test_table_one_at_maximum_speeds():
    # the search tree's starting point: every UAV at its maximum speed (40, 20, 40 m/s). UAV1 is
    # then over the crossing at 12.5 s, long before UAV2 (25 s): zones, but no collision; UAV2
    # reaches UAV3's track at 40 s, after UAV3 (12.5 s), as the draft's Fig. 8 describes
    fast = {"UAV1": 40.0, "UAV2": 20.0, "UAV3": 40.0}
    det = detect(table_one(0.0, 50.0, fast), CELL, SAFE, mode="paper")
    assert not det.has_collision
    (z12,) = pair_zones(det, "UAV1", "UAV2")
    (z23,) = pair_zones(det, "UAV2", "UAV3")
    assert z12.visit("UAV1").t_out < z12.visit("UAV2").t_in
    assert z23.visit("UAV3").t_out < z23.visit("UAV2").t_in < 40.0 < z23.visit("UAV2").t_out


# ---------------------------------------------------------------------------- coverage

def brute_conflicts(det, trs, mode):
    """{(a, b): set of (ka, kb)} from an all-pairs test on the cells' boxes (paper mode spreads
    only)."""
    assert mode == "paper"
    sp = {tr.vehicle: float(np.max(tr.spread_m)) / CELL for tr in trs}
    out = {}
    ids = sorted(det.sequences)
    for a, b in itertools.combinations(ids, 2):
        (la, ha), (lb, hb) = det.sequences[a].boxes, det.sequences[b].boxes
        g = np.sqrt(box_gap2(la[:, None, :], ha[:, None, :], lb[None, :, :], hb[None, :, :]))
        ka, kb = np.nonzero(g < sp[a] + sp[b] + SAFE)
        out[(a, b)] = set(zip(ka.tolist(), kb.tolist()))
    return out


def check_zone_coverage(det, trs, mode, exact):
    """Every conflicting cell pair lies inside one zone holding both vehicles; with exact=True
    (two vehicles) each visit starts and ends on a conflicting cell."""
    ref = brute_conflicts(det, trs, mode)
    for (a, b), pairs in ref.items():
        for ka, kb in pairs:
            assert any(a in z.vehicles and b in z.vehicles
                       and z.visit(a).k_first <= ka <= z.visit(a).k_last
                       and z.visit(b).k_first <= kb <= z.visit(b).k_last for z in det.zones)
            # ... and inside the ranges of the pair (a, b) of exactly one zone
            hits = [z for z in det.zones if (a, b) in z.pairs
                    and z.pair_visits[z.pairs.index((a, b))][0].k_first <= ka <= z.pair_visits[z.pairs.index((a, b))][0].k_last
                    and z.pair_visits[z.pairs.index((a, b))][1].k_first <= kb <= z.pair_visits[z.pairs.index((a, b))][1].k_last]
            assert len(hits) == 1
    # a pair is listed only where its cells conflict, and its ranges start and end on conflicts
    for z in det.zones:
        assert list(z.pairs) == sorted(z.pairs) and len(z.pairs) == len(z.pair_visits) >= 1
        for (a, b), (va, vb) in zip(z.pairs, z.pair_visits):
            assert a < b and va.vehicle == a and vb.vehicle == b
            assert z.visit(a).k_first <= va.k_first <= va.k_last <= z.visit(a).k_last
            assert z.visit(b).k_first <= vb.k_first <= vb.k_last <= z.visit(b).k_last
            inside = {(ka, kb) for ka, kb in ref[(a, b)]
                      if va.k_first <= ka <= va.k_last and vb.k_first <= kb <= vb.k_last}
            assert inside
            assert {k for k, _ in inside} >= {va.k_first, va.k_last}
            assert {k for _, k in inside} >= {vb.k_first, vb.k_last}
        if exact:
            kas = {p[0] for p in pairs}
            kbs = {p[1] for p in pairs}
            for z in det.zones:
                if a in z.vehicles and b in z.vehicles:
                    assert z.visit(a).k_first in kas and z.visit(a).k_last in kas
                    assert z.visit(b).k_first in kbs and z.visit(b).k_last in kbs


@pytest.mark.parametrize("boxes", ["path", "cells"])
def test_zones_cover_all_conflicts_of_random_fleets(boxes):
    rng = np.random.default_rng(11)
    for _ in range(5):
        trs = []
        for i in range(6):
            p0 = rng.uniform(-300, 300, 3) * [1, 1, 0.1] + [0, 0, 100]
            trs.append(straight(f"V{i}", p0, rng.uniform(0, 360), v=rng.uniform(15, 40),
                                climb=rng.uniform(-0.1, 0.1), spread=rng.uniform(0, 15)))
        det = detect(trs, CELL, SAFE, mode="paper", boxes=boxes)
        check_zone_coverage(det, trs, "paper", exact=False)
        # zones of one vehicle never overlap (they would have been merged)
        for vid in det.sequences:
            rngs = sorted((z.visit(vid).k_first, z.visit(vid).k_last) for z in det.zones
                          if vid in z.vehicles)
            assert all(r1[0] > r0[1] for r0, r1 in zip(rngs, rngs[1:]))


# ---------------------------------------------------------------------------- the guarantee

def test_min_distance_is_exact():
    a = straight("A", (-295, 5, 105), 90, v=30)
    b = straight("B", (5, -405, 105), 0, v=30, t0=0.5, horizon=25.0)
    d, t = min_distance(a, b)
    assert d == pytest.approx(true_min(a, b), abs=1e-3)
    assert d <= true_min(a, b) + 1e-9
    ((pair, (d2, t2)),) = min_distance_check([b, a]).items()
    assert pair == ("A", "B") and d2 == d and t2 == t
    far = straight("C", (0, 0, 0), 0, t0=100.0)
    assert min_distance(a, far)[0] == float("inf")


pos_st = st.tuples(st.floats(-250, 250), st.floats(-250, 250), st.floats(50, 150))


@settings(max_examples=150, deadline=None)
@given(p0a=pos_st, p0b=pos_st, ha=st.floats(0, 360), hb=st.floats(0, 360),
       ca=st.floats(-0.15, 0.15), cb=st.floats(-0.15, 0.15),
       va=st.floats(15, 40), vb=st.floats(15, 40), t0b=st.floats(-5, 5),
       cell=st.sampled_from([5.0, 7.5, 10.0, 20.0]), safe=st.sampled_from([1.0, 2.0, 3.0]),
       spa=st.floats(0, 20), spb=st.floats(0, 20), mode=st.sampled_from(["paper", "encounter"]),
       boxes=st.sampled_from(["path", "cells"]))
def test_no_collision_means_separation(p0a, p0b, ha, hb, ca, cb, va, vb, t0b, cell, safe,
                                       spa, spb, mode, boxes):
    """Whenever no collision is reported, the means are never closer than the spreads plus
    sigma_safe * cell_m (so points within the spreads are never closer than sigma_safe cells);
    with zero spreads this is the true distance >= sigma_req * cell_m."""
    a = straight("A", p0a, ha, v=va, climb=ca, spread=spa)
    b = straight("B", p0b, hb, v=vb, climb=cb, t0=t0b, spread=spb)
    det = detect([a, b], cell, safe, mode=mode, boxes=boxes)
    if not det.has_collision:
        need = spa + spb + safe * cell
        assert true_min(a, b, n=6001) >= need - 1e-6
        assert min_distance(a, b)[0] >= need - 1e-6


def wandering(vid, rng, horizon=30.0):
    """A random polyline at 15-40 m/s with turns and climbs, and a spread growing in time."""
    t = np.arange(0.0, horizon + 1e-9, 1.0)
    v = rng.uniform(15, 40)
    head = rng.uniform(0, 2 * np.pi) + np.cumsum(rng.normal(0, 0.15, t.size))
    climb = rng.normal(0, 0.05, t.size)
    step = np.stack([np.sin(head), np.cos(head), climb], axis=1) * v
    pos = rng.uniform([-200, -200, 80], [200, 200, 120]) + np.concatenate([[[0, 0, 0]], np.cumsum(step[:-1], axis=0)])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1))])
    spread = rng.uniform(0, 5) + rng.uniform(0, 0.6) * t
    return Trajectory(vid, t, pos, s, spread, 15.0, 40.0)


@pytest.mark.parametrize("mode, boxes", [("paper", "path"), ("encounter", "path"), ("paper", "cells"),
                                         ("encounter", "cells")])
def test_separation_guarantee_on_random_turning_fleets(mode, boxes):
    """For every pair of every fleet without a collision between them, at every time the means
    are at least spread_a(t) + spread_b(t) + sigma_safe * cell_m apart (the spreads interpolated
    linearly, as the detector assumes)."""
    rng = np.random.default_rng(5 if mode == "paper" else 6)
    checked = 0
    unlinked_in_zone = 0  # pairs that share a merged zone without conflicting: never ordered
    for _ in range(12):
        trs = [wandering(f"V{i}", rng) for i in range(6)]
        det = detect(trs, CELL, SAFE, mode=mode, boxes=boxes)
        colliding = {frozenset((c.a, c.b)) for c in det.collisions}
        tf = np.linspace(0.0, 30.0, 3001)
        for z in det.zones:
            for a, b in itertools.combinations(z.vehicles, 2):
                unlinked_in_zone += (a, b) not in z.pairs and frozenset((a, b)) not in colliding
        for a, b in itertools.combinations(trs, 2):
            if frozenset((a.vehicle, b.vehicle)) in colliding:
                continue
            pa = np.stack([np.interp(tf, a.t, a.pos[:, k]) for k in range(3)], axis=1)
            pb = np.stack([np.interp(tf, b.t, b.pos[:, k]) for k in range(3)], axis=1)
            need = np.interp(tf, a.t, a.spread_m) + np.interp(tf, b.t, b.spread_m) + SAFE * CELL
            if mode == "paper":
                need = a.spread_m.max() + b.spread_m.max() + SAFE * CELL
            assert np.all(np.linalg.norm(pa - pb, axis=1) >= need - 1e-6)
            checked += 1
    assert checked > 50
    assert unlinked_in_zone > 0


def test_continued_trajectories_keep_every_predicted_conflict_and_drop_unpredicted_ones():
    """extend_trajectory + detect: every colliding pair of the plain prediction still collides
    (its zone now has a known exit), and a pair zone that a vehicle enters only after its
    prediction proper ends is not reported."""
    from testbed.guidance import path_geometry
    from testbed.plan.detect import extend_trajectory

    def on_path(vid, start, goal, v, horizon):
        geom = path_geometry(np.array([[*start, 100.0], [*goal, 100.0]]))
        t = np.arange(0.0, horizon + 1e-9, 1.0)
        s = np.minimum(v * t, geom.length_m)
        tr = Trajectory(vid, t, geom.point_at(s), s, np.full(t.size, 10.0), 15.0, 40.0)
        return tr, extend_trajectory(tr, geom.point_at, geom.length_m)

    # A and B cross at (0, 0) at 25 s: cut by the 26 s horizon (their zone reaches 40 m past the
    # crossing); C crosses A's path at (500, 0), where A arrives only at 50 s, long after its
    # prediction ends
    a, ax = on_path("A", (-500, 0), (900, 0), 20.0, 26.0)
    b, bx = on_path("B", (0, -500), (0, 900), 20.0, 26.0)
    c, cx = on_path("C", (500, -100), (500, 900), 20.0, 26.0)
    plain = detect([a, b, c], CELL, SAFE, mode="paper")
    ext = detect([ax, bx, cx], CELL, SAFE, mode="paper")
    assert ax.predicted_until_s == 26.0 and ax.t[-1] > 26.0
    pairs_plain = {(cl.a, cl.b) for cl in plain.collisions}
    assert pairs_plain == {("A", "B")}
    assert {(cl.a, cl.b) for cl in ext.collisions} == pairs_plain
    # the A-B zone is cut by the horizon in the plain detection, not in the continued one
    (za,) = [z for z in plain.zones if z.vehicles == ("A", "B")]
    (zx,) = [z for z in ext.zones if z.vehicles == ("A", "B")]
    assert za.visit("A").k_last == len(plain.sequences["A"].cells) - 1
    assert zx.visit("A").k_last < len(ext.sequences["A"].cells) - 1
    assert zx.visit("A").s_out > za.visit("A").s_out
    # A meets C's path only beyond its prediction: no zone of A and C
    assert not any({"A", "C"} <= set(z.vehicles) for z in ext.zones)
    # without predicted_until_s the same continued trajectories would report it
    from dataclasses import replace
    blind = detect([replace(tr, predicted_until_s=float("inf")) for tr in (ax, bx, cx)], CELL, SAFE, mode="paper")
    assert any({"A", "C"} <= set(z.vehicles) for z in blind.zones)
