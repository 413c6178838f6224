"""The "draft" resolver: the paper's draft as written, beside the testbed's "paper" method."""

from __future__ import annotations

from test_plan import CFG, straight_encounter
from testbed.plan.planner import plan
from testbed.plan.problem import build_problem
from testbed.run.draft import as_draft
from testbed.run.loop import run
from testbed.scenario import load_scenario


def test_as_draft_sets_the_drafts_choices_and_nothing_else():
    sc = load_scenario("crossing_two")
    d = as_draft(sc)
    assert (d.planner.tracking, d.planner.stay_model, d.planner.pieces) == ("speed", "chord_tangent", False)
    assert (d.separation.spread, d.separation.carry_s) == ("paper", 0.0)
    assert d.uavs == sc.uavs and d.environment == sc.environment and d.predictor == sc.predictor


def test_draft_orders_whole_ranges_and_says_so():
    specs = [dict(id="A", start=(-500, 0), goal=(500, 0), v=20.0), dict(id="B", start=(0, -500), goal=(0, 500), v=20.0)]
    det, st = straight_encounter(specs)
    paper = plan(det, st, 0.0, CFG)
    draft = plan(det, st, 0.0, CFG.__class__(**{**CFG.__dict__, "resolver": "draft"}))
    assert paper.resolver == "paper" and draft.resolver == "draft"
    assert paper.status == draft.status == "ok", (paper.message, draft.message)
    assert any(lk.pieces for z in build_problem(det, st, 0.0, CFG).zones for lk in z.links.values())
    assert draft.cost > paper.cost  # whole ranges cost more delay than pieces


def test_a_draft_run_records_the_scenario_as_given(tmp_path):
    sc = load_scenario("crossing_two")
    m = run(sc, 0, resolver="draft", out_dir=tmp_path, rrd=False, write=False)
    p = run(sc, 0, out_dir=tmp_path, rrd=False, write=False)
    assert m["resolver"] == "draft" and m["settings"]["resolver"] == "draft"
    assert m["settings"]["scenario_sha256"] == p["settings"]["scenario_sha256"]
    assert m["error"] is None
    assert m["min_separation_m"] != p["min_separation_m"]  # a different method, a different flight
