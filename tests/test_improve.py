"""Tightening a plan being flown as its encounter nears (testbed/run/improve.py)."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np

from testbed.config import PlannerConfig
from testbed.plan.types import Detection, VehicleState
from testbed.profile import SpeedProfile
from testbed.run.improve import NOMINAL_TOL_MPS, off_nominal_ahead, worth_tightening

A = VehicleState("A", 0.0, 20.0, 16.5, 28.5, 2.0, 20.0, 1200.0)
NOMINAL = {"A": SpeedProfile.constant(20.0)}
SLOWED = {"A": SpeedProfile.constant(17.0)}


def _detection(collision: bool) -> Detection:
    """A stand-in for the detector's answer with the only fields the tightening reads: one zone
    visited by A, and whether a collision is predicted."""
    zone = SimpleNamespace(visits=[SimpleNamespace(vehicle="A")])
    return SimpleNamespace(zones=[zone], has_collision=collision)  # type: ignore[return-value]


def test_only_a_period_with_zones_no_collision_and_a_uav_off_its_nominal_speed_is_tightened():
    paper = PlannerConfig()
    assert worth_tightening(paper, _detection(False), {"A": A}, SLOWED)
    assert not worth_tightening(paper, _detection(False), {"A": A}, NOMINAL)  # nothing to gain
    assert not worth_tightening(paper, _detection(True), {"A": A}, SLOWED)  # the planner's own period
    assert not worth_tightening(dataclasses.replace(paper, improve=False), _detection(False), {"A": A}, SLOWED)
    assert not worth_tightening(dataclasses.replace(paper, resolver="fcfs"), _detection(False), {"A": A}, SLOWED)
    empty = _detection(False)
    empty.zones = []  # type: ignore[misc]
    assert not worth_tightening(paper, empty, {"A": A}, SLOWED)


def test_a_plan_back_at_its_nominal_speed_ahead_is_not_tightened():
    """Only the rest of the path counts, and the QP's round-off on it does not: a slow-down
    already flown (A is at s = 400 m), or speeds within NOMINAL_TOL_MPS of v_ref ahead, leave
    nothing to tighten; a slow-down still ahead does."""
    paper = PlannerConfig()
    at_400 = dataclasses.replace(A, s_m=400.0)
    behind = SpeedProfile(np.array([0.0, 100.0, 300.0, 350.0]), np.array([20.0, 17.0, 17.0, 20.0]))
    noise = SpeedProfile(np.array([0.0, 500.0, 900.0]), np.array([20.0, 20.0 + 0.3 * NOMINAL_TOL_MPS, 20.0]))
    ahead = SpeedProfile(np.array([0.0, 500.0, 700.0, 900.0]), np.array([20.0, 17.0, 17.0, 20.0]))
    assert not worth_tightening(paper, _detection(False), {"A": at_400}, {"A": behind})
    assert not worth_tightening(paper, _detection(False), {"A": at_400}, {"A": noise})
    assert worth_tightening(paper, _detection(False), {"A": at_400}, {"A": ahead})
    assert worth_tightening(paper, _detection(False), {"A": A}, {"A": behind})  # at s = 0 it is ahead
    assert off_nominal_ahead(SpeedProfile(np.array([0.0, 900.0]), np.array([20.0, 20.0 + 2 * NOMINAL_TOL_MPS])),
                             at_400)


def test_crossing_two_passes_closer_with_the_tightening_and_keeps_its_separation(flown_with_and_without):
    """crossing_two, seed 0 (calibration seed, planner budget lifted), the detector on whole cubes
    (`boxes = "cells"`): the gap planned at t = 0 s on the spreads of 30 s ahead is flown to the
    end without it (101 m apart against a 20 m minimum); with it the gap closes as the spreads
    shrink (76 m), every tighter plan confirmed on its own prediction, and no period is answered
    "infeasible". With the path's boxes (the default) the first plan wastes less (88.8 m) and the
    tightening gains less (83.9 m): `test_the_tightening_still_passes_closer_with_the_path_boxes`."""
    on, off, sc = flown_with_and_without("crossing_two", 0, "improve", boxes="cells")
    assert on["status"] == "ok" and on["infeasible_periods"] == 0
    assert on["tightened_periods"] >= 1 and on["tightening_calls"] >= on["tightened_periods"]
    assert off["tightened_periods"] == 0 and off["tightening_calls"] == 0
    assert sc.separation.minimum_m <= on["min_separation_m"] < 0.85 * off["min_separation_m"]


def test_the_tightening_still_passes_closer_with_the_path_boxes(flown_with_and_without):
    """crossing_two, seed 0, the default detector (the path's boxes): the tightening still closes
    the gap (83.9 m against 88.8 m without it) and no period is answered "infeasible"."""
    on, off, sc = flown_with_and_without("crossing_two", 0, "improve")
    assert sc.separation.boxes == "path"
    assert on["status"] == "ok" and on["infeasible_periods"] == 0 and on["tightened_periods"] >= 1
    assert sc.separation.minimum_m <= on["min_separation_m"] < off["min_separation_m"]
