"""Test options: `--all-seeds` also runs the tests marked `all_seeds` (the separation regression's
seeds beyond the first, which CI's time budget leaves out; `python -m pytest -q --all-seeds`);
and the `flown_with_and_without` fixture."""

from __future__ import annotations

import dataclasses
import signal

import pytest

import testbed  # noqa: F401  (first, before any test module imports numpy: testbed/numerics.py)

if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    # A suite started in the background by a script (`pytest &`) inherits SIGINT ignored, and so
    # would every command the Ctrl-C tests start: they would never see the Ctrl-C they are sent.
    # A handled signal is reset to the default in a child, as a terminal's commands have it.
    signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--all-seeds", action="store_true", default=False,
                     help="also run the tests marked all_seeds (every seed of the separation regression)")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--all-seeds"):
        return
    skip = pytest.mark.skip(reason="a further seed of the separation regression: run with --all-seeds")
    for item in items:
        if "all_seeds" in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def flown_with_and_without():
    """fly(scenario name, seed, flag, boxes=None, margin_s=None) -> (metrics with the PlannerConfig
    flag on, with it off, the scenario): one library scenario flown twice, the planner budget
    lifted to 60 s so that the machine's speed does not matter; boxes: the detector's
    `[separation] boxes`, margin_s: the planner's eq. 14 margin (s) (None: the scenario's)."""
    from testbed.run.loop import simulate
    from testbed.scenario import load_scenario

    def fly(name: str, seed: int, flag: str, boxes: str | None = None, margin_s: float | None = None):
        sc = load_scenario(name)
        if boxes is not None:
            sc = dataclasses.replace(sc, separation=dataclasses.replace(sc.separation, boxes=boxes))
        if margin_s is not None:
            sc = dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, margin_s=margin_s))
        out = []
        for on in (True, False):
            pl = dataclasses.replace(sc.planner, **{flag: on}, max_time_s=60.0)
            out.append(simulate(dataclasses.replace(sc, planner=pl), seed, rrd=False, write=False).metrics)
        return out[0], out[1], sc

    return fly
