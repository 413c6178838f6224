"""Flying one run of a batch where a worker runs it, and the record of a run that produced nothing.

`execute` never raises for a run that fails: an exception inside the loop is already a "failed"
run (testbed.run.loop), an exception before or around it (InputError included: one bad run must
not stop the batch) becomes `failed_metrics`. KeyboardInterrupt is not caught.
"""

from __future__ import annotations

import time
from typing import Any

from testbed.batch.spec import RunSpec
from testbed.run.metrics import failed_record

WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "NUMBA_NUM_THREADS": "1"}
"""One BLAS/OpenMP/numba thread per worker: the batch parallelises over runs, not inside them
(the compiled predictor shares its particles between threads in a single run)."""


def failed_metrics(spec: RunSpec, error: str, wall_time_s: float | None = None) -> dict[str, Any]:
    """The metrics dict of a run that produced none (it raised, died or timed out).

    Keeps every key of interfaces.md (unknown values are null, counts are 0) and the run's
    settings, so that a resume treats it as a finished (failed) run of this batch.
    """
    return failed_record(spec.scenario, spec.seed, spec.resolver, error, wall_time_s, spec.n_particles,
                         spec.settings).to_dict()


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
