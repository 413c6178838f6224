"""The Ray backend: the runs as Ray tasks, on a local Ray instance or on the cluster at an address.

The Ray driver is a child process of the caller (multiprocessing's spawn context), so that
nothing of Ray stays in the caller's process after a batch: Ray 2.61's driver could end its
process (exit code 1, no message) some seconds after `ray.shutdown()`, which took pytest, or a
user's notebook, with it. The child connects (the cluster at `address`; else the cluster this
process is connected to, if it is; else a new local instance of `jobs` CPUs that it shuts down
at the end), submits the tasks and sends each answer over a pipe; this process records it.

The worker stops a run past the timeout (an alarm started when the run starts, `execute_timed`)
and returns it as failed; the driver cancels (force) a task that does not answer long after that
(a run stuck in native code, a task starved of a CPU). About one task per CPU of the cluster is
in flight, so that a task's submission time is about its start time. Ctrl-C: the child ignores
SIGINT (a terminal sends it to the whole process group); the interrupted caller sends it STOP_SIGNAL,
on which it cancels every task in flight, disconnects (shutting down a Ray instance it started)
and exits; answers that arrive meanwhile are still recorded, and a child still alive STOP_S
(LOCAL_STOP_S for one that started its own instance) after the interrupt is killed. The child
runs in a process group of its own, which the caller kills once the child is gone: Ray's
shutdown sometimes left the dashboard and runtime-env agents of the instance it started running
(1 Ctrl-C in 5, even with the time to shut down).
"""

from __future__ import annotations

import importlib.util
import os
import signal
import sys
import time
import traceback
from typing import Any, Callable

from testbed.batch.execute import WORKER_ENV, execute_timed, failed_metrics
from testbed.batch.local import _start_immune_to_sigint
from testbed.batch.spec import RunSpec
from testbed.errors import InputError

Record = Callable[[RunSpec, dict], None]

STOP_SIGNAL = signal.SIGUSR1
"""What the caller sends the driver child to stop it: not SIGTERM, on which Ray's own handler in
the driver prints a crash report before Python's handler runs."""

STOP_S = 1.0
"""How long an interrupted driver child connected to a cluster may take to cancel its tasks and
disconnect (s)."""

LOCAL_STOP_S = 10.0
"""The same for a driver child that started its own Ray instance and must shut it down (about 2 s
here): killed before it has, it left Ray's dashboard and runtime-env agents running (2 of 4
Ctrl-Cs, seen running 30 s later)."""

FINISH_S = 60.0
"""How long a driver child that has flown every run may take to disconnect (s) before it is
stopped as an interrupted one is."""


def hard_limit_s(timeout_s: float | None) -> float | None:
    """How long after submission the driver cancels a task that has not answered (s)."""
    return None if timeout_s is None else 2.0 * timeout_s + 120.0


def _connect(jobs: int, address: str | None) -> bool:
    """Connect to the cluster at `address`, else start a new local instance of `jobs` CPUs; True
    when this call started it (and so must shut it down). In the driver child."""
    import ray

    env = {"env_vars": dict(WORKER_ENV)}
    if address:
        ray.init(address=address, runtime_env=env, log_to_driver=False)
        return False
    # "local": a new instance of our own, never a cluster another process left on this machine
    ray.init(address="local", num_cpus=jobs, include_dashboard=False, runtime_env=env, log_to_driver=False)
    return True


def _callers_cluster() -> str | None:
    """The GCS address of the cluster this process is connected to (None when it is not)."""
    ray = sys.modules.get("ray")
    if ray is None or not ray.is_initialized():
        return None
    try:
        return str(ray.get_runtime_context().gcs_address)
    except Exception:  # a Ray Client connection has no GCS address here
        raise InputError("this process is connected to Ray, but its cluster's address is unknown "
                         "(a Ray Client connection?): pass the address", key="address") from None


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


def _raise_keyboard_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _driver_main(conn, todo: list[RunSpec], jobs: int, timeout_s: float | None, address: str | None) -> None:
    """The driver child: fly `todo` as Ray tasks, sending ("result", index in todo, metrics) per
    run, then ("done",); ("input", message, key) or ("raised", text) when it cannot."""
    signal.signal(STOP_SIGNAL, _raise_keyboard_interrupt)  # the caller's Ctrl-C (module docstring)
    os.setpgid(0, 0)  # a process group of its own: every Ray process it starts, for `_Driver.stop`
    index = {id(spec): i for i, spec in enumerate(todo)}
    started_here = False
    try:
        started_here = _connect(jobs, address)
        _RayRuns(todo, jobs, timeout_s, lambda spec, m: conn.send(("result", index[id(spec)], m))).run()
        conn.send(("done",))
    except KeyboardInterrupt:
        pass
    except InputError as exc:
        conn.send(("input", exc.message, exc.key))
    except Exception as exc:
        conn.send(("raised", f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=4)}"))
    finally:
        signal.signal(STOP_SIGNAL, signal.SIG_IGN)  # a disconnection is not interrupted halfway
        if started_here:
            import ray

            ray.shutdown()


class _Driver:
    """The caller's side: start the driver child, record what it sends, stop it on Ctrl-C."""

    def __init__(self, todo: list[RunSpec], record: Record) -> None:
        self.todo = todo
        self.record = record
        self.conn = None
        self.proc = None
        self.stop_s = STOP_S

    def start(self, jobs: int, timeout_s: float | None, address: str | None) -> None:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        self.stop_s = STOP_S if address else LOCAL_STOP_S
        self.conn, child = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(target=_driver_main, args=(child, self.todo, jobs, timeout_s, address), daemon=True)
        _start_immune_to_sigint(self.proc)
        child.close()

    def serve(self) -> None:
        """Record answers until the child says "done"; raise what it could not do."""
        while True:
            message = self._next(timeout_s=None)
            if message is None:
                raise RuntimeError(f"the Ray driver process died (exit code {self.proc.exitcode}); "
                                   "the runs recorded so far are kept")
            if message[0] == "done":
                return
            self._handle(message)

    def _next(self, timeout_s: float | None):
        """The child's next message, waiting at most `timeout_s` (None: until it comes or the child
        dies); None when the child is gone (or nothing came in time)."""
        from multiprocessing.connection import wait

        if not wait([self.conn, self.proc.sentinel], timeout=timeout_s):
            return None
        try:
            return self.conn.recv()
        except (EOFError, OSError):
            return None

    def _handle(self, message: tuple) -> None:
        kind = message[0]
        if kind == "result":
            self.record(self.todo[message[1]], message[2])
        elif kind == "input":
            raise InputError(message[1], key=message[2])
        elif kind == "raised":
            raise RuntimeError(f"the Ray driver failed: {message[1]}")

    def finish(self) -> None:
        """After "done": let the child disconnect (and shut down the instance it started)."""
        self.proc.join(timeout=FINISH_S)
        self.stop()

    def stop(self) -> None:
        """Ask the child to stop (STOP_SIGNAL), record what it still sends for `stop_s` (STOP_S or
        LOCAL_STOP_S) while it disconnects, then kill it if it is still there."""
        if self.proc is None or self.proc.pid is None:  # interrupted before it started
            return
        if self.proc.is_alive():
            os.kill(self.proc.pid, STOP_SIGNAL)
        end = time.monotonic() + self.stop_s
        while (left := end - time.monotonic()) > 0:
            message = self._next(timeout_s=left)
            if message is None:  # the child has gone (its pipe closed), or the time is up
                break
            if message[0] == "result":
                self.record(self.todo[message[1]], message[2])
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(timeout=5)
        self.conn.close()
        try:  # what Ray's shutdown left of the instance the child started (its agents, at times)
            os.killpg(self.proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def run_ray(todo: list[RunSpec], jobs: int, timeout_s: float | None, address: str | None,
            record: Record) -> None:
    """Fly `todo` as Ray tasks from a driver child process (see the module docstring)."""
    if importlib.util.find_spec("ray") is None:
        raise InputError("the ray backend needs Ray: pip install 'testbed[ray]'", key="backend")
    driver = _Driver(todo, record)
    try:
        driver.start(jobs, timeout_s, address or _callers_cluster())
        driver.serve()
    except BaseException:
        driver.stop()
        raise
    driver.finish()
