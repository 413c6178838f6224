"""Batches of closed-loop runs: scenarios x seeds x resolvers, resumable, local processes or Ray.

Each run is one `testbed.run.loop.run` call, identified by (scenario, seed, resolver); its metrics
go to DIR/runs/<scenario>-s<seed>-<resolver>.json, written atomically by the batch's driver, so a
file either holds a whole run or is absent. A resumed batch keeps a run whose JSON is complete
and records the settings this batch would fly it with, and runs the others again, saying how many
and why (resume.py). A run that raises, dies or passes the per-run timeout is recorded as a run
with status "failed" and its error; the batch goes on.

Backends:

- "local": `jobs` spawned worker processes (local.py).
- "ray": the same runs as Ray tasks, on a local Ray instance (`num_cpus=jobs`) or on the cluster
  at `address` (ray_backend.py).
- "inline": the runs in the driver process, one after the other, without a timeout (debugging;
  the tests use it to inject failures).

Every backend gives the same metrics for the same (scenario, seed, resolver, particles): a run
depends only on those (all randomness derives from the seed), never on which worker flew it nor
on the job count. Wall-clock measures (keys with "wall" in their name, timings in `*_ms`)
naturally differ.

Ctrl-C stops the batch within about a second wherever it arrives: the workers are stopped (local)
or the tasks cancelled (Ray), what finished is kept, DIR/summary.csv is written, and `run_batch`
returns with `interrupted` set.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

from testbed.batch.execute import execute
from testbed.batch.resume import ResumePlan, plan_resume, write_summary
from testbed.batch.spec import BACKENDS, RunSpec
from testbed.errors import InputError
from testbed.run.files import write_json_atomic


@dataclass
class BatchResult:
    """What a batch did.

    Attributes:
        planned: every run of the batch, in order.
        skipped: runs already done (resume: a complete JSON with this batch's settings).
        executed: runs flown by this call, in the order they finished, with their metrics.
        interrupted: True when Ctrl-C stopped the batch (what finished is on disk).
        out_dir: DIR.
        resume: the runs this call found to do, each with its reason, and those already done.
    """

    planned: list[RunSpec]
    skipped: list[RunSpec] = field(default_factory=list)
    executed: list[tuple[RunSpec, dict]] = field(default_factory=list)
    interrupted: bool = False
    out_dir: Path = Path(".")
    resume: ResumePlan | None = None

    @property
    def failed(self) -> list[tuple[RunSpec, dict]]:
        return [(s, m) for s, m in self.executed if m.get("status") == "failed"]


def _check_options(backend: str, jobs: int, timeout_s: float | None, address: str | None) -> None:
    """InputError (the key names the parameter of `run_batch`) for an option out of its range."""
    if backend not in BACKENDS:
        raise InputError(f"expected one of local, ray (or inline), got {backend!r}", key="backend")
    if jobs < 1:
        raise InputError(f"expected at least one job, got {jobs}", key="jobs")
    if timeout_s is not None and not timeout_s > 0:
        raise InputError(f"expected a timeout > 0 s, got {timeout_s}", key="timeout_s")
    if address is not None and backend != "ray":
        raise InputError(f"an address needs the ray backend, got backend {backend!r}", key="address")


def _fly(todo: list[RunSpec], backend: str, jobs: int, timeout_s: float | None, address: str | None,
         record: Callable[[RunSpec, dict], None]) -> None:
    if backend == "inline":
        for spec in todo:
            record(spec, execute(spec))
    elif backend == "local":
        from testbed.batch.local import run_local

        run_local(todo, jobs, timeout_s, record)
    else:
        from testbed.batch.ray_backend import run_ray

        run_ray(todo, jobs, timeout_s, address, record)


def run_batch(specs: Sequence[RunSpec], *, out_dir: str | Path, backend: str = "local", jobs: int = 1,
              timeout_s: float | None = None, address: str | None = None, retry_failed: bool = False,
              on_result: Callable[[RunSpec, dict, int, int], None] | None = None,
              on_start: Callable[[ResumePlan], None] | None = None) -> BatchResult:
    """Run the batch, write one JSON per run and DIR/summary.csv.

    Args:
        specs: the runs (`plan_batch`).
        out_dir: DIR.
        backend: "local", "ray" or "inline".
        jobs: worker processes (local) or CPUs of a local Ray instance (ray).
        timeout_s: per-run wall-clock limit (s); None for none. Not enforced by "inline".
        address: Ray cluster address (ray backend); None starts a local instance.
        retry_failed: also rerun runs whose JSON records a failure.
        on_start: called once with the ResumePlan (what is to run and why, what is done;
            `ResumePlan.describe()` says it in one line).
        on_result: called after each finished run with (spec, metrics, done, to do).

    Returns:
        The BatchResult. Ctrl-C sets `interrupted` (after stopping the workers) instead of raising.

    Raises:
        InputError: an option out of its range (the key names the parameter).
    """
    _check_options(backend, jobs, timeout_s, address)
    out = Path(out_dir)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    result = BatchResult(planned=list(specs), out_dir=out)
    todo: list[RunSpec] = []

    def record(spec: RunSpec, metrics: dict) -> None:
        write_json_atomic(spec.json_path, metrics)
        result.executed.append((spec, metrics))
        if on_result is not None:
            on_result(spec, metrics, len(result.executed), len(todo))

    try:
        result.resume = plan_resume(specs, retry_failed=retry_failed)
        result.skipped = list(result.resume.done)
        todo.extend(spec for spec, _ in result.resume.todo)
        if on_start is not None:
            on_start(result.resume)
        if todo:
            _fly(todo, backend, jobs, timeout_s, address, record)
    except KeyboardInterrupt:
        result.interrupted = True
    finally:
        write_summary(out, specs)
    return result
