"""UAV velocity-planning testbed: speed-only multi-UAV collision avoidance under uncertainty.

The method follows Alejo, Conde, Cobano and Ollero (particle prediction, a 3-D conflict grid
with uncertainty-grown separation, an arrival-order search tree and a stay-time QP); JSBSim
flies the truth. See README.md and docs/.

The public surface, for scripts and notebooks (imported on first use, so that `import testbed`
stays light and loads neither JSBSim nor Rerun):

    load_scenario(path_or_name) -> Scenario
    simulate(scenario, seed, ...) -> RunOutcome        (closed loop; .metrics, .tracks, .log)
    fly(scenario, seed, ...) -> metrics dict           (truth only)
    plan_batch(...), run_batch(...) -> BatchResult     (many runs, local or Ray)
    PlannerConfig, PredictorConfig, SeparationConfig   (typed settings, testbed.config)
    PlanResult, InputError, InternalError
"""

from __future__ import annotations

import importlib
from typing import Any

from testbed import numerics as _numerics

_numerics.pin_numpy_dispatch()  # before any module imports numpy (testbed/numerics.py)

__version__ = "0.1.0"

_PUBLIC = {
    "load_scenario": "testbed.scenario",
    "Scenario": "testbed.scenario",
    "simulate": "testbed.run.loop",
    "RunOutcome": "testbed.run.loop",
    "fly": "testbed.run.fly",
    "plan_batch": "testbed.batch",
    "run_batch": "testbed.batch",
    "BatchResult": "testbed.batch",
    "PlannerConfig": "testbed.config",
    "PredictorConfig": "testbed.config",
    "SeparationConfig": "testbed.config",
    "PlanResult": "testbed.plan.types",
    "InputError": "testbed.errors",
    "InternalError": "testbed.errors",
}

__all__ = sorted(_PUBLIC)


def __getattr__(name: str) -> Any:
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'testbed' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))
