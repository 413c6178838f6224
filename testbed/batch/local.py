"""The local backend: a small pool of spawned worker processes, killed and replaced one at a time.

Workers are started with the *spawn* method (JSBSim is not fork-safe once loaded, and nothing
here loads it in the driver before starting workers) and reused from run to run; a worker whose
run passes the timeout, or that dies, is killed and replaced. Workers ignore Ctrl-C from their
start (`_start_immune_to_sigint`); the driver stops them when it is interrupted.
"""

from __future__ import annotations

import os
import signal
import time
import traceback
from typing import Any, Callable

from testbed.batch.execute import WORKER_ENV, execute, failed_metrics
from testbed.batch.spec import RunSpec

Record = Callable[[RunSpec, dict], None]

BOOT_ATTEMPTS = 3
"""Workers that die one after the other before answering "ready": the batch gives up."""


def _worker_main(conn) -> None:
    """Worker process: import the loop once, then fly the runs the driver sends until None."""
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


def _start_immune_to_sigint(proc) -> None:
    """Start `proc` with SIGINT ignored from its first instruction.

    A child inherits an ignored signal across exec (and its Python then installs no handler), so
    the terminal's Ctrl-C, sent to the whole process group, never interrupts a worker still
    starting up (it would print a traceback and die). The driver ignores SIGINT only for the
    milliseconds of the fork, with the signal blocked in this thread: Linux keeps a blocked
    signal pending even when ignored, so a Ctrl-C then is delivered when the handler is back,
    unless the kernel gave it to another thread of the driver (a BLAS thread) that does not
    block it; then that one press is lost.
    """
    import threading

    if threading.current_thread() is not threading.main_thread():
        proc.start()  # only the main thread sets handlers; Ctrl-C goes to the main thread anyway
        return
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    handler = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        proc.start()
    finally:
        signal.signal(signal.SIGINT, handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


class _Worker:
    """One worker process, its pipe, and the run it is flying (None when idle)."""

    def __init__(self, ctx) -> None:
        parent, child = ctx.Pipe(duplex=True)
        self.conn = parent
        self.proc = ctx.Process(target=_worker_main, args=(child,), daemon=True)
        saved = {k: os.environ.get(k) for k in WORKER_ENV}
        os.environ.update({k: v for k, v in WORKER_ENV.items() if saved[k] is None})
        try:
            _start_immune_to_sigint(self.proc)
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
        child.close()
        self.ready = False
        self.spec: RunSpec | None = None
        self.started = 0.0

    def send(self, spec: RunSpec) -> None:
        self.spec, self.started = spec, time.monotonic()
        self.conn.send(spec)

    def kill(self) -> None:
        try:
            self.conn.close()
        except OSError:  # pragma: no cover
            pass
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(timeout=5)


class LocalPool:
    """Fly `todo` on `jobs` workers; `record(spec, metrics)` is called in the driver per run."""

    def __init__(self, todo: list[RunSpec], jobs: int, timeout_s: float | None, record: Record) -> None:
        import multiprocessing as mp

        self.ctx = mp.get_context("spawn")
        self.queue = list(todo)
        self.timeout_s = timeout_s
        self.record = record
        self.workers: list[_Worker] = []
        self.boot_failures = 0
        self.jobs = min(jobs, len(self.queue))

    def run(self) -> None:
        """Until every run is recorded; on any exit (Ctrl-C included) the workers are stopped."""
        from multiprocessing.connection import wait

        try:
            for _ in range(self.jobs):
                self.workers.append(_Worker(self.ctx))
            while self.queue or any(w.spec is not None for w in self.workers):
                self._dispatch()
                ready = wait([w.conn for w in self.workers] + [w.proc.sentinel for w in self.workers],
                             timeout=self._wait_s())
                for w in [w for w in self.workers if self._service(w, ready)]:
                    self._replace(w)
        finally:
            self._stop()

    def _dispatch(self) -> None:
        for w in self.workers:
            if w.ready and w.spec is None and self.queue:
                w.send(self.queue.pop(0))

    def _wait_s(self) -> float:
        """At most 1 s, less when a run's timeout falls due sooner."""
        busy = [w.started for w in self.workers if w.spec is not None]
        if self.timeout_s is None or not busy:
            return 1.0
        return min(1.0, max(0.0, min(busy) + self.timeout_s - time.monotonic()))

    def _finish(self, w: _Worker, metrics: dict[str, Any]) -> None:
        spec, w.spec = w.spec, None
        self.record(spec, metrics)

    def _service(self, w: _Worker, ready: list) -> bool:
        """Handle what worker `w` said or did; True when it must be replaced."""
        died = False
        if w.conn in ready:
            try:
                kind, payload = w.conn.recv()
            except (EOFError, OSError):
                kind, payload, died = "died", None, True
                w.proc.join(timeout=2)
            if kind == "ready":
                w.ready, self.boot_failures = True, 0
                return False
            if kind == "done" and w.spec is not None:
                self._finish(w, payload)
                return False
        if died or (w.proc.sentinel in ready and not w.proc.is_alive()):
            if not w.ready:
                self.boot_failures += 1
                if self.boot_failures >= BOOT_ATTEMPTS:
                    raise RuntimeError(f"batch worker processes die on start (exit code {w.proc.exitcode})")
            if w.spec is not None:
                self._finish(w, failed_metrics(w.spec, f"worker process died (exit code {w.proc.exitcode})",
                                               time.monotonic() - w.started))
            return True
        if self.timeout_s is not None and w.spec is not None and time.monotonic() - w.started > self.timeout_s:
            self._finish(w, failed_metrics(w.spec, f"timeout: the run passed {self.timeout_s:g} s and was killed",
                                           time.monotonic() - w.started))
            return True
        return False

    def _replace(self, w: _Worker) -> None:
        w.kill()
        self.workers.remove(w)
        if self.queue:
            self.workers.append(_Worker(self.ctx))

    def _stop(self) -> None:
        """Idle workers are asked to exit (0.5 s in all); busy and still-booting ones are killed."""
        idle = []
        for w in self.workers:
            if w.ready and w.spec is None and w.proc.is_alive():
                try:
                    w.conn.send(None)
                    idle.append(w)
                except OSError:
                    pass
        deadline = time.monotonic() + 0.5
        for w in self.workers:
            if w in idle:
                w.proc.join(timeout=max(0.0, deadline - time.monotonic()))
            w.kill()


def run_local(todo: list[RunSpec], jobs: int, timeout_s: float | None, record: Record) -> None:
    """Fly `todo` on `jobs` spawned worker processes (see the module docstring)."""
    LocalPool(todo, jobs, timeout_s, record).run()
