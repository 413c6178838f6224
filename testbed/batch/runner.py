"""Batches of closed-loop runs: scenarios x seeds x resolvers, resumable, local processes or Ray.

Each run is one `testbed.run.loop.run` call, identified by (scenario, seed, resolver); its metrics
go to DIR/runs/<scenario>-s<seed>-<resolver>.json, written atomically by the batch's driver, so a
file either holds a whole run or is absent. A resumed batch skips runs whose JSON exists. A run
that raises, dies or passes the per-run timeout is recorded as a run with status "failed" and its
error; the batch goes on.

Backends:

- "local": `jobs` worker processes started with the *spawn* method (JSBSim is not fork-safe once
  loaded, and nothing here loads it in the driver before starting workers). Workers are reused
  from run to run; a worker whose run passes the timeout is killed and replaced.
- "ray": the same runs as Ray tasks, on a local Ray instance (`num_cpus=jobs`) or on the cluster
  at `address`. The worker stops a run past the timeout (an alarm started when the run starts)
  and returns it as failed; a task that does not answer long after is cancelled (force).
- "inline": the runs in the driver process, one after the other, without a timeout (debugging;
  the tests use it to inject failures).

Every backend gives the same metrics for the same (scenario, seed, resolver, particles): a run
depends only on those (all randomness derives from the seed), never on which worker flew it nor
on the job count. Wall-clock measures (keys with "wall" in their name, timings in `*_ms`)
naturally differ.
"""

from __future__ import annotations

import os
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from testbed.errors import InputError
from testbed.run.metrics import write_json_atomic

RESOLVERS = ("paper", "fcfs", "none")
BACKENDS = ("local", "ray", "inline")
DEFAULT_RESOLVERS = ("paper",)

# One BLAS/OpenMP thread per worker: the batch parallelises over runs, not inside them.
_WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@dataclass(frozen=True)
class RunSpec:
    """One run of a batch.

    Attributes:
        scenario: the validated `testbed.scenario.Scenario` (frozen, picklable).
        seed: the run seed (>= 0).
        resolver: "paper", "fcfs" or "none" ("none" flies with avoidance off).
        particles: particles per UAV, None for the scenario's.
        rrd: write a Rerun recording next to the JSON.
        runs_dir: DIR/runs.
    """

    scenario: Any
    seed: int
    resolver: str
    particles: int | None
    rrd: bool
    runs_dir: str

    @property
    def stem(self) -> str:
        return run_stem(self.scenario.name, self.seed, self.resolver)

    @property
    def json_path(self) -> Path:
        return Path(self.runs_dir) / f"{self.stem}.json"


@dataclass
class BatchResult:
    """What a batch did.

    Attributes:
        planned: every run of the batch, in order.
        skipped: runs whose JSON already existed (resume).
        executed: runs flown by this call, in the order they finished, with their metrics.
        interrupted: True when Ctrl-C stopped the batch (what finished is on disk).
        out_dir: DIR.
    """

    planned: list[RunSpec]
    skipped: list[RunSpec] = field(default_factory=list)
    executed: list[tuple[RunSpec, dict]] = field(default_factory=list)
    interrupted: bool = False
    out_dir: Path = Path(".")

    @property
    def failed(self) -> list[tuple[RunSpec, dict]]:
        return [(s, m) for s, m in self.executed if m.get("status") == "failed"]


def run_stem(scenario_name: str, seed: int, resolver: str) -> str:
    """File stem of one batch run: <scenario>-s<seed>-<resolver>."""
    return f"{scenario_name}-s{int(seed)}-{resolver}"


def parse_seeds(text: str) -> list[int]:
    """Seeds from "A:B" (A, A+1, ..., B-1, like a Python range) or a single integer "N".

    Raises:
        InputError: anything else, negative seeds, or an empty range.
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
        raise InputError(f"expected A:B (seeds A..B-1) or one integer, got {text!r}", key="--seeds") from None
    if a < 0 or b <= a:
        raise InputError(f"expected 0 <= A < B in A:B (seeds A..B-1), got {text!r}", key="--seeds")
    return list(range(a, b))


def plan_batch(scenarios: Sequence[Any], seeds: Iterable[int], resolvers: Sequence[str], *,
               out_dir: str | Path, particles: int | None = None, rrd: bool = True) -> list[RunSpec]:
    """The runs of a batch: every scenario x seed x resolver, in that nesting order.

    Args:
        scenarios: validated scenarios (`load_scenario`); their names must differ.
        seeds: run seeds (>= 0).
        resolvers: resolver names ("paper", "fcfs", "none"), without repeats.
        out_dir: DIR; the JSONs go to DIR/runs.
    """
    names = [sc.name for sc in scenarios]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"two scenarios share the name {dup[0]!r}; their runs would overwrite each other",
                         key="SCENARIO")
    resolvers = list(resolvers) or list(DEFAULT_RESOLVERS)
    for r in resolvers:
        if r not in RESOLVERS:
            raise InputError(f"expected one of {', '.join(RESOLVERS)}, got {r!r}", key="--resolver")
    if len(set(resolvers)) != len(resolvers):
        raise InputError("a resolver is given twice", key="--resolver")
    if particles is not None and particles < 1:
        raise InputError(f"expected a particle count > 0, got {particles}", key="--particles")
    seeds = [int(s) for s in seeds]
    if any(s < 0 for s in seeds):
        raise InputError("expected seeds >= 0", key="--seeds")
    runs_dir = str(Path(out_dir) / "runs")
    return [RunSpec(sc, s, r, particles, bool(rrd), runs_dir) for sc in scenarios for s in seeds for r in resolvers]


def failed_metrics(spec: RunSpec, error: str, wall_time_s: float | None = None) -> dict[str, Any]:
    """The metrics dict of a run that produced none (it raised, died or timed out).

    Keeps every key of interfaces.md: unknown values are null, counts are 0.
    """
    sc = spec.scenario
    return {
        "scenario": sc.name, "seed": int(spec.seed), "resolver": spec.resolver,
        "avoidance": spec.resolver != "none", "status": "failed", "error": error,
        "sim_time_s": None, "wall_time_s": None if wall_time_s is None else round(float(wall_time_s), 3),
        "minimum_separation_m": sc.separation.minimum_m, "min_separation_m": None, "los_events": 0,
        "pairs": [], "planner": {"calls": 0, "replans": 0, "p50_ms": None, "p95_ms": None, "max_ms": None},
        "predictor": {"p50_ms": None, "p95_ms": None},
        "uavs": [{"id": u.id, "arrival_s": None, "nominal_arrival_s": round(u.start_s + u.nominal_duration_s, 3),
                  "delay_s": None, "path_m": round(u.path_length_m, 3)} for u in sc.uavs],
        "rrd": None,
        "particles": spec.particles if spec.particles is not None else sc.predictor.particles,
    }


def execute(spec: RunSpec) -> dict[str, Any]:
    """Fly one run and return its metrics; never raises for a run that fails (status "failed").

    The JSON is not written here: the driver writes it (on Ray the worker may be another machine).
    """
    from testbed.run import loop

    t0 = time.perf_counter()
    try:
        metrics = loop.run(spec.scenario, spec.seed, resolver=spec.resolver, avoidance=spec.resolver != "none",
                           particles=spec.particles, out_dir=spec.runs_dir, rrd=spec.rrd, stem=spec.stem,
                           write=False)
    except Exception as exc:  # InputError included: one bad run must not stop the batch
        return failed_metrics(spec, f"{type(exc).__name__}: {exc}", time.perf_counter() - t0)
    metrics = dict(metrics)
    # loop.run reports "none" whenever avoidance is off; keep the batch's name of the run.
    metrics["resolver"] = spec.resolver
    return metrics


class _RunTimeout(BaseException):
    """Raised by the alarm of `execute_timed`; a BaseException so that no `except Exception` in
    the loop mistakes it for a failure of the run's own."""


def execute_timed(spec: RunSpec, timeout_s: float | None) -> dict[str, Any]:
    """`execute` with the timeout enforced inside the worker (SIGALRM; Ray tasks).

    The clock starts after the loop's imports, when the run itself starts, so that a worker's
    start-up and a queue wait never count against the run. Where no alarm can be set (not the
    main thread, no SIGALRM), the run goes untimed and the driver's cancel is the only limit.
    """
    import signal
    import threading

    import testbed.run.loop  # noqa: F401  (before the clock)

    on_main_thread = threading.current_thread() is threading.main_thread()
    if timeout_s is None or not hasattr(signal, "setitimer") or not on_main_thread:
        return execute(spec)

    def on_alarm(signum, frame):
        raise _RunTimeout()

    t0 = time.perf_counter()
    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, float(timeout_s))
    try:
        return execute(spec)
    except _RunTimeout:
        return failed_metrics(spec, f"timeout: the run passed {timeout_s:g} s and was stopped",
                              time.perf_counter() - t0)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


def pending(specs: Sequence[RunSpec], *, retry_failed: bool = False) -> tuple[list[RunSpec], list[RunSpec]]:
    """Split runs into (to run, skipped because their JSON exists).

    With retry_failed, a run whose JSON says "failed" runs again.
    """
    todo, skipped = [], []
    for spec in specs:
        path = spec.json_path
        if path.is_file():
            if retry_failed and _json_status(path) == "failed":
                todo.append(spec)
            else:
                skipped.append(spec)
        else:
            todo.append(spec)
    return todo, skipped


def _json_status(path: Path) -> str | None:
    import json

    try:
        return json.loads(path.read_text(encoding="utf-8")).get("status")
    except (OSError, ValueError):
        return "failed"  # unreadable: treat as failed so that retry_failed redoes it


def run_batch(specs: Sequence[RunSpec], *, out_dir: str | Path, backend: str = "local", jobs: int = 1,
              timeout_s: float | None = None, address: str | None = None, retry_failed: bool = False,
              on_result: Callable[[RunSpec, dict, int, int], None] | None = None,
              on_start: Callable[[int, int], None] | None = None) -> BatchResult:
    """Run the batch, write one JSON per run and DIR/summary.csv.

    Args:
        specs: the runs (`plan_batch`).
        out_dir: DIR.
        backend: "local", "ray" or "inline".
        jobs: worker processes (local) or CPUs of a local Ray instance (ray).
        timeout_s: per-run wall-clock limit (s); None for none. Not enforced by "inline".
        address: Ray cluster address (ray backend); None starts a local instance.
        retry_failed: also rerun runs whose JSON records a failure.
        on_start: called once with (runs to do, runs skipped).
        on_result: called after each finished run with (spec, metrics, done, to do).

    Returns:
        The BatchResult. Ctrl-C sets `interrupted` (after stopping the workers) instead of raising.
    """
    if backend not in BACKENDS:
        raise InputError(f"expected one of local, ray (or inline), got {backend!r}", key="--backend")
    if jobs < 1:
        raise InputError(f"expected at least one job, got {jobs}", key="--jobs")
    if timeout_s is not None and not timeout_s > 0:
        raise InputError(f"expected a timeout > 0 s, got {timeout_s}", key="--timeout")
    if address is not None and backend != "ray":
        raise InputError("--address needs --backend ray", key="--address")
    out = Path(out_dir)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    todo, skipped = pending(specs, retry_failed=retry_failed)
    result = BatchResult(planned=list(specs), skipped=skipped, out_dir=out)
    if on_start is not None:
        on_start(len(todo), len(skipped))

    def record(spec: RunSpec, metrics: dict) -> None:
        write_json_atomic(spec.json_path, metrics)
        result.executed.append((spec, metrics))
        if on_result is not None:
            on_result(spec, metrics, len(result.executed), len(todo))

    try:
        if todo:
            if backend == "inline":
                for spec in todo:
                    record(spec, execute(spec))
            elif backend == "local":
                _run_local(todo, jobs, timeout_s, record)
            else:
                _run_ray(todo, jobs, timeout_s, address, record)
    except KeyboardInterrupt:
        result.interrupted = True
    finally:
        from testbed.report import write_summary_csv

        write_summary_csv(out)
    return result


# ----------------------------------------------------------------------------------------------
# local backend: a small pool of spawned workers that can be killed and replaced one at a time

def _worker_main(conn) -> None:
    """Worker process: import the loop once, then fly the runs the driver sends until None."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's to handle
    # JSBSim prints its banner on C stdout in every process; the driver's output stays readable.
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.close(devnull)
    import testbed.run.loop  # noqa: F401  (pays the import before the first run's clock starts)

    conn.send(("ready", None))
    while True:
        try:
            spec = conn.recv()
        except EOFError:
            return
        if spec is None:
            return
        try:
            metrics = execute(spec)
        except BaseException as exc:  # pragma: no cover - execute() already catches Exception
            metrics = failed_metrics(spec, f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}")
        conn.send(("done", metrics))


class _Worker:
    def __init__(self, ctx) -> None:
        parent, child = ctx.Pipe(duplex=True)
        self.conn = parent
        self.proc = ctx.Process(target=_worker_main, args=(child,), daemon=True)
        saved = {k: os.environ.get(k) for k in _WORKER_ENV}
        os.environ.update({k: v for k, v in _WORKER_ENV.items() if saved[k] is None})
        try:
            self.proc.start()
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
        child.close()
        self.ready = False
        self.spec: RunSpec | None = None
        self.started = 0.0

    def kill(self) -> None:
        try:
            self.conn.close()
        except OSError:  # pragma: no cover
            pass
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(timeout=5)


def _run_local(todo: list[RunSpec], jobs: int, timeout_s: float | None,
               record: Callable[[RunSpec, dict], None]) -> None:
    import multiprocessing as mp
    from multiprocessing.connection import wait

    ctx = mp.get_context("spawn")
    queue = list(todo)
    workers = [_Worker(ctx) for _ in range(min(jobs, len(queue)))]
    boot_failures = 0
    try:
        while queue or any(w.spec is not None for w in workers):
            for w in workers:
                if w.ready and w.spec is None and queue:
                    w.spec = queue.pop(0)
                    w.started = time.monotonic()
                    w.conn.send(w.spec)
            busy = [w for w in workers if w.spec is not None]
            wait_s = 1.0
            if timeout_s is not None and busy:
                wait_s = max(0.0, min(w.started + timeout_s for w in busy) - time.monotonic())
                wait_s = min(wait_s, 1.0)
            ready = wait([w.conn for w in workers] + [w.proc.sentinel for w in workers], timeout=wait_s)
            replace: list[_Worker] = []
            for w in workers:
                died = False
                if w.conn in ready:
                    try:
                        kind, payload = w.conn.recv()
                    except (EOFError, OSError):
                        kind, payload = "died", None
                        died = True
                        w.proc.join(timeout=2)
                    if kind == "ready":
                        w.ready = True
                        boot_failures = 0
                        continue
                    if kind == "done" and w.spec is not None:
                        spec, w.spec = w.spec, None
                        record(spec, payload)
                        continue
                if died or (w.proc.sentinel in ready and not w.proc.is_alive()):
                    if not w.ready:
                        boot_failures += 1
                        if boot_failures >= 3:
                            raise RuntimeError(f"batch worker processes die on start (exit code {w.proc.exitcode})")
                    if w.spec is not None:
                        record(w.spec, failed_metrics(w.spec, f"worker process died (exit code {w.proc.exitcode})",
                                                      time.monotonic() - w.started))
                        w.spec = None
                    replace.append(w)
                    continue
                if (timeout_s is not None and w.spec is not None
                        and time.monotonic() - w.started > timeout_s):
                    record(w.spec, failed_metrics(w.spec, f"timeout: the run passed {timeout_s:g} s and was killed",
                                                  time.monotonic() - w.started))
                    w.spec = None
                    replace.append(w)
            for w in replace:
                w.kill()
                workers.remove(w)
                if queue:
                    workers.append(_Worker(ctx))
    finally:
        for w in workers:
            if w.spec is None and w.proc.is_alive():
                try:
                    w.conn.send(None)
                except OSError:
                    pass
        deadline = time.monotonic() + 2.0
        for w in workers:
            if w.spec is None:
                w.proc.join(timeout=max(0.0, deadline - time.monotonic()))
            w.kill()


# ----------------------------------------------------------------------------------------------
# Ray backend

def _run_ray(todo: list[RunSpec], jobs: int, timeout_s: float | None, address: str | None,
             record: Callable[[RunSpec, dict], None]) -> None:
    try:
        import ray
    except ImportError:
        raise InputError("the ray backend needs Ray: pip install 'testbed[ray]'", key="--backend") from None

    started_here = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address, runtime_env={"env_vars": dict(_WORKER_ENV)}, log_to_driver=False)
        else:
            ray.init(num_cpus=jobs, include_dashboard=False, runtime_env={"env_vars": dict(_WORKER_ENV)},
                     log_to_driver=False)
        started_here = True
    inflight: dict[Any, tuple[RunSpec, float]] = {}
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(execute_timed)
        # The worker enforces the timeout from the moment the run starts (execute_timed). The
        # driver cancels (force) only a task that has not answered long after that: a run stuck
        # in native code, or a task starved of a CPU.
        hard_s = None if timeout_s is None else 2.0 * timeout_s + 120.0
        # About one task per CPU in flight, so that submission time is about start time.
        cpus = max(1, int(ray.cluster_resources().get("CPU", jobs)))
        window = max(1, cpus)
        queue = list(todo)
        while queue or inflight:
            while queue and len(inflight) < window:
                spec = queue.pop(0)
                inflight[remote.remote(spec, timeout_s)] = (spec, time.monotonic())
            refs = list(inflight)
            done, _ = ray.wait(refs, num_returns=1, timeout=1.0)
            for ref in done:
                spec, t0 = inflight.pop(ref)
                try:
                    metrics = ray.get(ref)
                except Exception as exc:  # a worker crash, a lost node
                    metrics = failed_metrics(spec, f"ray task failed: {type(exc).__name__}: {exc}",
                                             time.monotonic() - t0)
                record(spec, metrics)
            if hard_s is not None:
                now = time.monotonic()
                for ref, (spec, t0) in list(inflight.items()):
                    if now - t0 > hard_s:
                        ray.cancel(ref, force=True)
                        inflight.pop(ref)
                        record(spec, failed_metrics(spec, f"timeout: no answer {hard_s:g} s after submission "
                                                          f"(limit {timeout_s:g} s); the task was cancelled",
                                                    now - t0))
    except KeyboardInterrupt:
        for ref in list(inflight):
            try:
                ray.cancel(ref, force=True)
            except Exception:  # pragma: no cover
                pass
        raise
    finally:
        if started_here:
            ray.shutdown()
