"""Pairs on a shared path (pieces.py, problem.py): in-trail and merging pairs are ordered piece by
piece, so the follower keeps a spacing behind the leader; head-on pairs on a shared segment are
infeasible with the reason; crossings keep their one constraint. The soundness property: profiles
that meet every piece's constraint never put the two vehicles in neighbouring cells."""

from __future__ import annotations

import dataclasses

import math

import numpy as np
import pytest

from test_plan import CFG, cfg, straight_encounter
from testbed.plan.detect import detect
from testbed.plan.grid import are_neighbours
from testbed.plan.kinematics import profile_times
from testbed.plan.pieces import MAX_PIECES, PIECE_CELLS, SHARED_MIN_CELLS, pair_geometry
from testbed.plan.planner import plan
from testbed.plan.problem import MAX_SEGMENTS_PER_VEHICLE, build_problem
from testbed.plan.search import HEAD_ON
from testbed.plan.types import Trajectory, VehicleState
from testbed.plan.verify import verify
from testbed.profile import SpeedProfile


def polyline_encounter(specs, horizon_s=40.0, cell_m=10.0, safety_cells=2, spread_m=10.0, margin_s=1.0):
    """Constant-speed predictions along polylines through the real detector.

    specs: dicts with id, waypoints ((x, y), ...), s (current along-path distance), v (airspeed),
    and optional v_min, v_max. Returns (detection, states).
    """
    trajs, states = [], {}
    for sp in specs:
        wp = np.asarray(sp["waypoints"], float)
        seg = np.linalg.norm(np.diff(wp, axis=0), axis=1)
        cum = np.concatenate(([0.0], np.cumsum(seg)))
        L = float(cum[-1])
        t = np.arange(0.0, horizon_s + 1e-9, 1.0)
        s = np.minimum(sp["s"] + sp["v"] * t, L)
        pos = np.column_stack((np.interp(s, cum, wp[:, 0]), np.interp(s, cum, wp[:, 1]), np.full(t.size, 100.0)))
        v_min, v_max = sp.get("v_min", 15.0), sp.get("v_max", 40.0)
        trajs.append(Trajectory(sp["id"], t, pos, s, np.full(t.size, spread_m), v_min, v_max))
        states[sp["id"]] = VehicleState(sp["id"], sp["s"], sp["v"], v_min, v_max, 2.0, sp["v"], L)
    return detect(trajs, cell_m, safety_cells, mode="paper", time_margin_s=margin_s), states


def in_trail(gap_m=200.0, v_lead=20.0, v_follow=30.0):
    """B follows A on one straight path, gap_m behind it, faster: it closes in within the horizon."""
    path = ((-600.0, 0.0), (600.0, 0.0))
    return polyline_encounter([dict(id="A", waypoints=path, s=gap_m, v=v_lead),
                               dict(id="B", waypoints=path, s=0.0, v=v_follow)])


def merge():
    """B's path joins A's at the origin at 26.6 degrees; they reach it together (600 m, 30 s)."""
    return polyline_encounter([
        dict(id="A", waypoints=((-600.0, 0.0), (600.0, 0.0)), s=0.0, v=20.0),
        dict(id="B", waypoints=((-600.0, -300.0), (0.0, 0.0), (600.0, 0.0)), s=0.0, v=float(np.hypot(600, 300) / 30)),
    ])


def the_link(prob):
    links = [lk for z in prob.zones for lk in z.links.values()]
    assert len(links) == 1
    return links[0]


# --- piece construction ---------------------------------------------------------------------------


def test_in_trail_pair_is_cut_into_consecutive_pieces():
    det, st = in_trail()
    prob = build_problem(det, st, 0.0, CFG)
    lk = the_link(prob)
    assert not lk.head_on and len(lk.pieces) >= 5
    assert lk.parts == lk.pieces
    # a's pieces are consecutive and in order; b's parts move along with them
    k_a = [(pa.k_in, pa.k_out) for pa, _ in lk.pieces]
    assert all(k_a[i][1] == k_a[i + 1][0] for i in range(len(k_a) - 1))
    k_b = [(pb.k_in, pb.k_out) for _, pb in lk.pieces]
    assert all(k_b[i][0] <= k_b[i + 1][0] and k_b[i][1] <= k_b[i + 1][1] for i in range(len(k_b) - 1))
    assert k_b[0] != k_b[-1]
    # every piece bound is a knot of its vehicle, and the segment budget holds
    for m in prob.vehicles.values():
        assert m.K <= 2 * MAX_SEGMENTS_PER_VEHICLE


def test_piece_parts_hold_every_neighbour_and_nothing_outside_the_hull():
    det, st = in_trail()
    z = det.zones[0]
    va, vb = z.pair_visits[0]
    sa, sb = det.sequences[va.vehicle], det.sequences[vb.vehicle]
    g = pair_geometry(sa, (va.k_first, va.k_last), sb, (vb.k_first, vb.k_last), z.sigma_req_cells)
    assert g.direction == "same" and g.shared_cells >= SHARED_MIN_CELLS
    n = max(PIECE_CELLS, math.ceil((va.k_last - va.k_first + 1) / MAX_PIECES))
    covered = set()
    for (a0, a1), (b0, b1) in g.pieces:
        assert (a0 - va.k_first) % n == 0 and a1 - a0 + 1 == min(n, va.k_last - a0 + 1)
        covered.update(range(a0, a1 + 1))
        for i in range(a0, a1 + 1):
            near = are_neighbours(sb.cells[vb.k_first : vb.k_last + 1] - sa.cells[i], z.sigma_req_cells)
            js = vb.k_first + np.flatnonzero(near)
            assert np.all((js >= b0) & (js <= b1))  # every neighbour of the piece lies in b's part
        # b's part is the hull of neighbours: its two ends are neighbours of the piece
        for j in (b0, b1):
            assert are_neighbours(sa.cells[a0 : a1 + 1] - sb.cells[j], z.sigma_req_cells).any()
    # the pieces partition a's range, less the cells that have no neighbour in b's range
    for i in set(range(va.k_first, va.k_last + 1)) - covered:
        assert not are_neighbours(sb.cells[vb.k_first : vb.k_last + 1] - sa.cells[i], z.sigma_req_cells).any()


def test_merge_gets_pieces_and_is_resolved():
    det, st = merge()
    assert det.has_collision
    prob = build_problem(det, st, 0.0, CFG)
    lk = the_link(prob)
    assert len(lk.pieces) >= 3 and not lk.head_on
    res = plan(det, st, 0.0, CFG)
    assert res.status == "ok", res.message
    assert verify(prob, res.profiles, res.orders, st) == []


def test_head_on_on_a_shared_segment_keeps_one_constraint_and_says_why():
    specs = [dict(id="A", start=(-500, 0), goal=(500, 0), v=20.0), dict(id="B", start=(500, 0), goal=(-500, 0), v=20.0)]
    det, st = straight_encounter(specs)
    prob = build_problem(det, st, 0.0, CFG)
    lk = the_link(prob)
    assert lk.head_on and lk.pieces == () and lk.parts == ((lk.pa, lk.pb),)
    res = plan(det, st, 0.0, CFG)
    assert res.status == "infeasible"
    assert HEAD_ON in res.message and "(A, B)" in res.message


@pytest.mark.parametrize("angle_deg", [30.0, 45.0, 90.0, 135.0])
def test_crossing_pairs_are_cut_into_pieces_and_pass_closer_than_whole_ranges(angle_deg):
    a = np.radians(angle_deg)
    specs = [dict(id="A", start=(-500, 0), goal=(500, 0), v=20.0),
             dict(id="B", start=(-500 * np.cos(a), -500 * np.sin(a)), goal=(500 * np.cos(a), 500 * np.sin(a)), v=20.0)]
    det, st = straight_encounter(specs)
    assert det.has_collision
    lk = the_link(build_problem(det, st, 0.0, CFG))
    assert len(lk.pieces) >= 2 and not lk.head_on
    whole = dataclasses.replace(CFG, pieces=False)
    assert the_link(build_problem(det, st, 0.0, whole)).pieces == ()
    cut, full = plan(det, st, 0.0, CFG), plan(det, st, 0.0, whole)
    assert cut.status == full.status == "ok", (cut.message, full.message)
    prob = build_problem(det, st, 0.0, CFG)
    assert verify(prob, cut.profiles, cut.orders, st) == []
    assert cut.cost < full.cost  # the same crossing resolved with less delay


def test_in_trail_follower_settles_behind_the_leader():
    # the leader cannot speed up: the follower must come down to its speed and stay behind it
    path = ((-600.0, 0.0), (600.0, 0.0))
    det, st = polyline_encounter([dict(id="A", waypoints=path, s=200.0, v=20.0, v_max=20.0),
                                  dict(id="B", waypoints=path, s=0.0, v=30.0)])
    assert det.has_collision
    res = plan(det, st, 0.0, CFG)
    assert res.status == "ok", res.message
    assert res.orders == {0: ("A", "B")}
    # over the leader's horizon the follower stays at least sigma_req behind it (the detector's
    # guarantee on one path), and it has slowed to about the leader's speed by its end
    s = np.linspace(0.0, 1200.0, 2401)
    ta = profile_times(res.profiles["A"], 200.0, np.maximum(s, 200.0))
    tb = profile_times(res.profiles["B"], 0.0, s)
    t = np.linspace(0.0, float(det.sequences["A"].t_out[-1]), 401)
    gap = np.interp(t, ta[s >= 200.0], s[s >= 200.0]) - np.interp(t, tb, s)
    assert gap.min() >= det.zones[0].sigma_req_cells * 10.0
    assert gap.min() < 400.0  # it follows; it does not fall far back
    assert float(res.profiles["B"].speed_at(np.interp(t[-1], tb, s))) <= 22.0


# --- soundness: piece constraints imply no neighbouring cells --------------------------------------


def cell_occupancy(prof, st, seq):
    """(K, 2) entry and exit times (s, from now) of every cell of the sequence under a profile;
    cells already behind the vehicle: NaN."""
    t_in = profile_times(prof, st.s_m, np.maximum(seq.s_in, st.s_m), st.wind_along_mps)
    t_out = profile_times(prof, st.s_m, np.maximum(seq.s_out, st.s_m), st.wind_along_mps)
    occ = np.column_stack((t_in, t_out))
    occ[seq.s_out <= st.s_m] = np.nan
    return occ


def random_profile(rng, st):
    s = np.sort(rng.uniform(st.s_m, st.path_m, 4))
    return SpeedProfile(np.concatenate(([st.s_m], s)), rng.uniform(st.v_min, st.v_max, 5))


@pytest.mark.parametrize("encounter", [in_trail, merge])
def test_profiles_meeting_every_piece_never_meet_in_neighbouring_cells(encounter):
    det, st = encounter()
    prob = build_problem(det, st, 0.0, cfg(margin_s=0.0))  # no margin: the property at its tightest
    (z,) = det.zones
    sa, sb = det.sequences["A"], det.sequences["B"]
    near = are_neighbours(sa.cells[:, None, :] - sb.cells[None, :, :], z.sigma_req_cells)
    ii, jj = np.nonzero(near)
    rng = np.random.default_rng(12)
    kept = broken = 0
    for _ in range(400):
        profiles = {vid: random_profile(rng, st[vid]) for vid in "AB"}
        order = ("A", "B") if rng.random() < 0.5 else ("B", "A")
        bad = [m for m in verify(prob, profiles, {zz.zone_id: order for zz in prob.zones}, st) if m.startswith("zone")]
        oa, ob = cell_occupancy(profiles["A"], st["A"], sa), cell_occupancy(profiles["B"], st["B"], sb)
        lo = np.maximum(oa[ii, 0], ob[jj, 0])
        hi = np.minimum(oa[ii, 1], ob[jj, 1])
        meet = bool(np.any(lo < hi))  # NaN (a cell behind a vehicle) compares False
        if not bad:
            kept += 1
            assert not meet, f"order {order}: every piece holds, yet the two meet in neighbouring cells"
        broken += meet
    assert kept >= 20 and broken >= 20  # both sides of the property were exercised


# --- closed loop ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def overtake_s0(tmp_path_factory):
    # scenarios/overtake.toml, seed 0 at its own particle count
    from testbed.run.loop import run
    from testbed.scenario import load_scenario

    sc = load_scenario("overtake")
    return sc, run(sc, 0, out_dir=tmp_path_factory.mktemp("overtake"), rrd=False, write=False)


def test_overtake_closed_loop_follows_behind_without_loss(overtake_s0):
    sc, m = overtake_s0
    assert m["error"] is None, m["error"]
    assert m["status"] == "ok"
    assert m["los_events"] == 0 and m["min_separation_m"] >= sc.separation.minimum_m
    arrival = {u["id"]: u["arrival_s"] for u in m["uavs"]}
    assert arrival["SLOW"] is not None and arrival["FAST"] is not None
    assert arrival["FAST"] > arrival["SLOW"]  # it never passed


def test_overtake_answers_infeasible_in_at_most_5_percent_of_periods(overtake_s0):
    _, m = overtake_s0
    assert m["infeasible_periods"] <= 0.05 * m["planner"]["calls"]
