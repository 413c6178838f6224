"""The runs of a batch: one `RunSpec` per (scenario, seed, resolver), named and placed on disk.

A run's metrics go to DIR/runs/<scenario>-s<seed>-<resolver>.json; the settings it records
(`RunSpec.settings`) are what a resumed batch compares to decide whether the file is still a
result of this batch (resume.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

from testbed.config import ResolverName, choices
from testbed.errors import InputError
from testbed.run.results import RunSettings, scenario_sha256
from testbed.scenario import Scenario

RESOLVERS = choices(ResolverName)
BACKENDS = ("local", "ray", "inline")


@dataclass(frozen=True)
class RunSpec:
    """One run of a batch.

    Attributes:
        scenario: the validated scenario (frozen, picklable).
        seed: the run seed (>= 0).
        resolver: "paper", "fcfs" or "none" ("none" flies with avoidance off).
        particles: particles per UAV, None for the scenario's.
        rrd: write a Rerun recording next to the JSON.
        runs_dir: DIR/runs.
        scenario_sha256: `testbed.run.results.scenario_sha256(scenario)`, computed once per
            scenario by `plan_batch`.
    """

    scenario: Scenario
    seed: int
    resolver: ResolverName
    particles: int | None
    rrd: bool
    runs_dir: str
    scenario_sha256: str

    @property
    def stem(self) -> str:
        return run_stem(self.scenario.name, self.seed, self.resolver)

    @property
    def json_path(self) -> Path:
        return Path(self.runs_dir) / f"{self.stem}.json"

    @property
    def n_particles(self) -> int:
        """Particles per UAV this run flies with."""
        return self.scenario.predictor.particles if self.particles is None else int(self.particles)

    @property
    def settings(self) -> RunSettings:
        """What the run's JSON records as the settings that made it."""
        return RunSettings.of(self.scenario, self.seed, self.resolver, self.n_particles, self.rrd,
                              digest=self.scenario_sha256)


def run_stem(scenario_name: str, seed: int, resolver: str) -> str:
    """File stem of one batch run: <scenario>-s<seed>-<resolver>."""
    return f"{scenario_name}-s{int(seed)}-{resolver}"


def parse_seeds(text: str) -> list[int]:
    """Seeds from "A:B" (A, A+1, ..., B-1, like a Python range) or a single integer "N".

    Raises:
        InputError: anything else, negative seeds, or an empty range (key "seeds").
    """
    t = str(text).strip()
    try:
        if ":" in t:
            a_text, b_text = t.split(":", 1)
            a, b = int(a_text), int(b_text)
        else:
            a = int(t)
            b = a + 1
    except ValueError:
        raise InputError(f"expected A:B (seeds A..B-1) or one integer, got {text!r}", key="seeds") from None
    if a < 0 or b <= a:
        raise InputError(f"expected 0 <= A < B in A:B (seeds A..B-1), got {text!r}", key="seeds")
    return list(range(a, b))


def _checked_resolvers(resolvers: Sequence[str]) -> list[str]:
    resolvers = list(resolvers)
    for r in resolvers:
        if r not in RESOLVERS:
            raise InputError(f"expected one of {', '.join(RESOLVERS)}, got {r!r}", key="resolvers")
    if len(set(resolvers)) != len(resolvers):
        raise InputError(f"a resolver is given twice: {', '.join(resolvers)}", key="resolvers")
    return resolvers


def plan_batch(scenarios: Sequence[Scenario], seeds: Iterable[int], resolvers: Sequence[str] = (), *,
               out_dir: str | Path, particles: int | None = None, rrd: bool = True) -> list[RunSpec]:
    """The runs of a batch: every scenario x seed x resolver, in that nesting order.

    Args:
        scenarios: validated scenarios (`load_scenario`); their names must differ.
        seeds: run seeds (>= 0).
        resolvers: resolver names ("paper", "fcfs", "none"), without repeats; empty: each
            scenario's own `[planner] resolver`.
        out_dir: DIR; the JSONs go to DIR/runs.
        particles: particles per UAV (> 0), None for each scenario's.
        rrd: write a Rerun recording per run.

    Raises:
        InputError: duplicate scenario names, an unknown or repeated resolver, particles < 1, a
            negative seed (the key names the parameter).
    """
    names = [sc.name for sc in scenarios]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"two scenarios share the name {dup[0]!r}; their runs would overwrite each other",
                         key="scenarios")
    chosen = _checked_resolvers(resolvers)
    if particles is not None and particles < 1:
        raise InputError(f"expected a particle count > 0, got {particles}", key="particles")
    seeds = [int(s) for s in seeds]
    if any(s < 0 for s in seeds):
        raise InputError(f"expected seeds >= 0, got {min(seeds)}", key="seeds")
    runs_dir = str(Path(out_dir) / "runs")
    specs = []
    for sc in scenarios:
        digest = scenario_sha256(sc)
        for s in seeds:
            for r in chosen or [sc.planner.resolver]:
                specs.append(RunSpec(sc, s, r, particles, bool(rrd), runs_dir, digest))
    return specs
