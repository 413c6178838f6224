"""The fast detector against its plain reference (testbed/plan/detect_reference.py), bit for bit,
and its two replaced steps on their own: conflict rectangles against every conflicting cell
pair, and the array merging of pair zones against the sweep over Python groups."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from testbed import load_scenario
from testbed.guidance import path_geometry
from testbed.plan import conflicts
from testbed.plan.conflicts import conflict_rects
from testbed.plan.detect import _fleet_cells, detect, extend_trajectory
from testbed.plan.detect_reference import conflicting_cell_pairs, merge_groups, reference_detect
from testbed.plan.grid import traverse
from testbed.plan.spread import cell_sigma
from testbed.plan.types import Trajectory
from testbed.plan.zones import PairZones, merge_pair_zones
from testbed.resources import scenarios_dir


def assert_identical(x, y, where="detection"):
    """x and y equal to the last bit: same types, dataclass fields, dict keys in the same order,
    arrays of the same dtype, shape and bytes, floats of the same bits."""
    assert type(x) is type(y), where
    if dataclasses.is_dataclass(x):
        for f in dataclasses.fields(x):
            assert_identical(getattr(x, f.name), getattr(y, f.name), f"{where}.{f.name}")
    elif isinstance(x, np.ndarray):
        assert (x.dtype, x.shape) == (y.dtype, y.shape), where
        assert x.tobytes() == y.tobytes(), where
    elif isinstance(x, dict):
        assert list(x) == list(y), where
        for k in x:
            assert_identical(x[k], y[k], f"{where}[{k!r}]")
    elif isinstance(x, (tuple, list)):
        assert len(x) == len(y), where
        for i, (a, b) in enumerate(zip(x, y)):
            assert_identical(a, b, f"{where}[{i}]")
    elif isinstance(x, float):
        assert np.float64(x).tobytes() == np.float64(y).tobytes(), (where, x, y)
    else:
        assert x == y, (where, x, y)


def wandering(vid: str, rng: np.random.Generator, horizon: float = 30.0) -> Trajectory:
    """A random polyline at 15-40 m/s with turns and climbs, a spread growing in time, sometimes
    noncooperative, sometimes predicted for only part of its horizon."""
    t = np.arange(0.0, horizon + 1e-9, 1.0)
    v = rng.uniform(15, 40)
    head = rng.uniform(0, 2 * np.pi) + np.cumsum(rng.normal(0, 0.2, t.size))
    climb = rng.normal(0, 0.05, t.size)
    step = np.stack([np.sin(head), np.cos(head), climb], axis=1) * v
    pos = rng.uniform([-250, -250, 80], [250, 250, 120]) + np.concatenate(
        [[[0, 0, 0]], np.cumsum(step[:-1], axis=0)])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pos, axis=0), axis=1))])
    spread = rng.uniform(0, 8) + rng.uniform(0, 0.8) * t
    until = float(rng.uniform(5, horizon)) if rng.random() < 0.3 else float("inf")
    return Trajectory(vid, t, pos, s, spread, 15.0, 40.0, bool(rng.random() > 0.15), until)


def ring(n: int, rng: np.random.Generator) -> list[Trajectory]:
    """n UAVs from a ring of radius 500 m through its centre (benchmarks/detect_speed.py)."""
    t = np.arange(0.0, 30.0 + 1e-9, 1.0)
    out = []
    for i in range(n):
        ang = 2 * np.pi * i / n + rng.uniform(-0.05, 0.05)
        start = np.array([500.0 * np.cos(ang), 500.0 * np.sin(ang), 100.0])
        u = -start / np.linalg.norm(start)
        u[2] = 0.0
        s = rng.uniform(25.0, 35.0) * t
        out.append(Trajectory(f"UAV{i:02d}", t, start + s[:, None] * u, s,
                              np.linspace(5.0, 15.0, t.size), 15.0, 40.0))
    return out


def library_fleet(name: str, t0: float, horizon: float) -> list[Trajectory]:
    """A library scenario's UAVs flying their paths at their initial speeds from their start
    times, predicted over [t0, t0 + horizon] with a growing spread and continued to the path's
    end (extend_trajectory), as the closed loop hands them to the detector."""
    sc = load_scenario(name)
    out = []
    for u in sc.uavs:
        geom = path_geometry(np.array(u.waypoints, dtype=float))
        t = np.arange(t0, t0 + horizon + 1e-9, 1.0)
        s = np.clip((t - u.start_s) * u.initial_speed_mps, 0.0, geom.length_m)
        if s[0] >= geom.length_m:
            continue
        spread = 5.0 + 0.4 * (t - t0)
        tr = Trajectory(u.id, t, geom.point_at(s), s, spread, u.min_speed_mps, u.max_speed_mps,
                        u.cooperative)
        out.append(extend_trajectory(tr, geom.point_at, geom.length_m))
    return out


def both(trs, cell_m, safety, mode, margin, boxes="path"):
    """The fast and the reference detection of the same input."""
    return (detect(trs, cell_m, safety, mode=mode, time_margin_s=margin, boxes=boxes),
            reference_detect(trs, cell_m, safety, mode=mode, time_margin_s=margin, boxes=boxes))


@pytest.mark.parametrize("seed", range(8))
def test_fast_path_matches_the_reference_on_random_fleets(seed):
    rng = np.random.default_rng(1000 + seed)
    zones = 0
    for _ in range(3):
        trs = [wandering(f"V{i:02d}", rng) for i in range(int(rng.integers(2, 12)))]
        cell_m = float(rng.choice([4.0, 10.0, 25.0]))
        safety = float(rng.choice([0.0, 1.0, 2.0, 3.5]))
        for mode, boxes in (("paper", "path"), ("encounter", "path"), ("encounter", "cells")):
            fast, ref = both(trs, cell_m, safety, mode, float(rng.choice([0.0, 2.0])), boxes)
            assert_identical(fast, ref)
            zones += len(fast.zones)
    assert zones > 0


@pytest.mark.parametrize("n", [2, 5, 16])
def test_fast_path_matches_the_reference_on_the_ring(n):
    fast, ref = both(ring(n, np.random.default_rng(n)), 10.0, 2.0, "encounter", 0.0)
    assert_identical(fast, ref)
    assert len(fast.collisions) > 0


REFERENCE_MAX_UAVS = 16
"""The brute-force reference compares every cell pair of every vehicle pair; the scale scenarios
(lanes_32, lanes_64) would take it many minutes, so the library test stops at 16 UAVs (the
random fleets and the ring of 16 cover the same code paths)."""


def _reference_sized_library() -> list[str]:
    names = sorted(p.stem for p in scenarios_dir().glob("*.toml"))
    return [n for n in names if len(load_scenario(n).uavs) <= REFERENCE_MAX_UAVS]


@pytest.mark.parametrize("name", _reference_sized_library())
def test_fast_path_matches_the_reference_on_library_scenarios(name):
    sc = load_scenario(name)
    cell_m, safety = sc.separation.cell_m, sc.separation.safety_cells
    for t0 in (0.0, 20.0, 40.0):
        trs = library_fleet(name, t0, 30.0)
        for mode, boxes in (("paper", "cells"), ("encounter", "path")):
            fast, ref = both(trs, cell_m, safety, mode, sc.planner.margin_s, boxes)
            assert_identical(fast, ref)


def fleet_of(trs, cell_m, mode="encounter", boxes="path"):
    """The fleet arrays of detect (trajectories sorted by id)."""
    trs = sorted(trs, key=lambda tr: tr.vehicle)
    trav = traverse(trs, cell_m, boxes)
    return _fleet_cells([sq for sq, _ in trav],
                        [cell_sigma(mode, tr, w, cell_m) for tr, (_, w) in zip(trs, trav)])


@pytest.mark.parametrize("run_cap, boxes", [(1, "path"), (2, "cells"), (3, "path"), (6, "path"), (6, "cells")])
def test_conflict_rectangles_hold_every_conflict_and_only_conflicting_cells(run_cap, boxes, monkeypatch):
    """Every conflicting cell pair lies in a rectangle; every cell of a rectangle conflicts with
    a cell of its other side; a rectangle's sreq is the largest sigma_req of its conflicts."""
    monkeypatch.setattr(conflicts, "RUN_CAP", run_cap)
    rng = np.random.default_rng(run_cap)
    for k in range(4):
        trs = ring(8, rng) if k == 0 else [wandering(f"V{i}", rng) for i in range(8)]
        fleet = fleet_of(trs, 10.0, boxes=boxes)
        ref = conflicting_cell_pairs(fleet, 2.0)
        conflict = np.zeros((fleet.veh.size, fleet.veh.size), dtype=bool)
        sreq = np.zeros(conflict.shape)
        conflict[ref.a0, ref.b0] = True
        sreq[ref.a0, ref.b0] = ref.sreq
        r = conflict_rects(fleet.cells, fleet.veh, fleet.sig, 2.0, (fleet.lo, fleet.hi))
        covered = np.zeros(conflict.shape, dtype=bool)
        for a0, a1, b0, b1, s in zip(r.a0, r.a1, r.b0, r.b1, r.sreq):
            block = conflict[a0:a1 + 1, b0:b1 + 1]
            assert fleet.veh[a0] == fleet.veh[a1] < fleet.veh[b0] == fleet.veh[b1]
            assert block.any(axis=1).all() and block.any(axis=0).all()
            assert s == sreq[a0:a1 + 1, b0:b1 + 1][block].max()
            covered[a0:a1 + 1, b0:b1 + 1] = True
        assert np.all(covered[conflict])
        assert ref.a0.size > 0


def random_pair_zones(rng: np.random.Generator, n_veh: int, z: int, kmax: int) -> PairZones:
    """z random pair zones of n_veh vehicles with ranges inside 0..kmax."""
    va = rng.integers(0, n_veh - 1, z)
    vb = va + 1 + (rng.integers(0, n_veh, z) % (n_veh - 1 - va))
    ka0, kb0 = rng.integers(0, kmax, z), rng.integers(0, kmax, z)
    ka1 = np.minimum(ka0 + rng.integers(0, 6, z), kmax)
    kb1 = np.minimum(kb0 + rng.integers(0, 6, z), kmax)
    return PairZones(va, ka0, ka1, vb, kb0, kb1, rng.uniform(1, 5, z))


@pytest.mark.parametrize("seed", range(6))
def test_array_merging_of_pair_zones_matches_the_sweep_over_groups(seed):
    rng = np.random.default_rng(seed)
    for _ in range(20):
        n_veh = int(rng.integers(2, 9))
        pz = random_pair_zones(rng, n_veh, int(rng.integers(1, 40)), int(rng.integers(5, 60)))
        label = merge_pair_zones(pz, n_veh)
        groups = merge_groups(list(zip(pz.va.tolist(), pz.vb.tolist())),
                              list(zip(zip(pz.ka0.tolist(), pz.ka1.tolist()),
                                       zip(pz.kb0.tolist(), pz.kb1.tolist()))))
        expected = np.empty(pz.va.size, dtype=np.int64)
        for members, _ in groups:
            expected[members] = min(members)
        np.testing.assert_array_equal(label, expected)
