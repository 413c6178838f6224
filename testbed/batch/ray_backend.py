"""The Ray backend: the runs as Ray tasks, on a local Ray instance or on the cluster at an address.

The worker stops a run past the timeout (an alarm started when the run starts, `execute_timed`)
and returns it as failed; the driver cancels (force) a task that does not answer long after that
(a run stuck in native code, a task starved of a CPU). About one task per CPU of the cluster is
in flight, so that a task's submission time is about its start time. Ctrl-C cancels every task in
flight and, for a Ray instance started here, shuts it down.
"""

from __future__ import annotations

import time
from typing import Any, Callable

from testbed.batch.execute import WORKER_ENV, execute_timed, failed_metrics
from testbed.batch.spec import RunSpec
from testbed.errors import InputError

Record = Callable[[RunSpec, dict], None]


def hard_limit_s(timeout_s: float | None) -> float | None:
    """How long after submission the driver cancels a task that has not answered (s)."""
    return None if timeout_s is None else 2.0 * timeout_s + 120.0


def _connect(jobs: int, address: str | None) -> bool:
    """Connect to Ray (the cluster at `address`, else a new local instance of `jobs` CPUs) unless
    this process already is; True when this call did (and so must shut it down)."""
    try:
        import ray
    except ImportError:
        raise InputError("the ray backend needs Ray: pip install 'testbed[ray]'", key="backend") from None
    if ray.is_initialized():
        return False
    env = {"env_vars": dict(WORKER_ENV)}
    if address:
        ray.init(address=address, runtime_env=env, log_to_driver=False)
    else:
        # "local": a new instance of our own, never a cluster another process left on this machine
        ray.init(address="local", num_cpus=jobs, include_dashboard=False, runtime_env=env, log_to_driver=False)
    return True


class _RayRuns:
    """The tasks of one batch: submission window, answers, overdue cancels."""

    def __init__(self, todo: list[RunSpec], jobs: int, timeout_s: float | None, record: Record) -> None:
        import ray

        self.ray = ray
        self.remote = ray.remote(num_cpus=1, max_retries=0)(execute_timed)
        self.queue = list(todo)
        self.timeout_s = timeout_s
        self.hard_s = hard_limit_s(timeout_s)
        self.window = max(1, int(ray.cluster_resources().get("CPU", jobs)))
        self.record = record
        self.inflight: dict[Any, tuple[RunSpec, float]] = {}

    def run(self) -> None:
        try:
            while self.queue or self.inflight:
                while self.queue and len(self.inflight) < self.window:
                    spec = self.queue.pop(0)
                    self.inflight[self.remote.remote(spec, self.timeout_s)] = (spec, time.monotonic())
                done, _ = self.ray.wait(list(self.inflight), num_returns=1, timeout=1.0)
                for ref in done:
                    self._collect(ref)
                self._cancel_overdue()
        except KeyboardInterrupt:
            self._cancel_all()
            raise

    def _collect(self, ref: Any) -> None:
        spec, t0 = self.inflight.pop(ref)
        try:
            metrics = self.ray.get(ref)
        except Exception as exc:  # a worker crash, a lost node
            metrics = failed_metrics(spec, f"ray task failed: {type(exc).__name__}: {exc}", time.monotonic() - t0)
        self.record(spec, metrics)

    def _cancel_overdue(self) -> None:
        if self.hard_s is None:
            return
        now = time.monotonic()
        for ref, (spec, t0) in list(self.inflight.items()):
            if now - t0 > self.hard_s:
                self.ray.cancel(ref, force=True)
                self.inflight.pop(ref)
                self.record(spec, failed_metrics(spec, f"timeout: no answer {self.hard_s:g} s after submission "
                                                       f"(limit {self.timeout_s:g} s); the task was cancelled",
                                                 now - t0))

    def _cancel_all(self) -> None:
        for ref in list(self.inflight):
            try:
                self.ray.cancel(ref, force=True)
            except Exception:  # pragma: no cover - best effort while stopping
                pass


def run_ray(todo: list[RunSpec], jobs: int, timeout_s: float | None, address: str | None,
            record: Record) -> None:
    """Fly `todo` as Ray tasks (see the module docstring)."""
    started_here = _connect(jobs, address)
    try:
        _RayRuns(todo, jobs, timeout_s, record).run()
    finally:
        if started_here:
            import ray

            ray.shutdown()
