"""One `testbed run` or `testbed fly` in a child process: a crash in native code (JSBSim, OSQP,
numpy) becomes a failed run with a message instead of reaching the user as a signal.

Here, not in testbed/run/: the isolation is the command line's concern (the library's
`testbed.simulate` stays in process and returns the tracks), the child draws the --plots
figures (testbed.report, which testbed/run/ may not import), and the progress it reports feeds
the command's progress bar.

The command forks the child (multiprocessing's fork context: the command has loaded only the
scenario, no JSBSim, numpy or Rerun, and runs one thread, so the fork is safe and costs
milliseconds). The child flies the run exactly as in process (testbed.run.loop.simulate or
testbed.run.fly.fly), writes its metrics JSON, its recording and its figures itself, and sends
over a pipe:

    ("progress", t_s)                    once per planning period (run), simulated second (fly)
    ("done", metrics, figure_paths)      at the end
    ("input", message, file, key)        an InputError found while flying (the command: exit 2)
    ("raised", type, message, traceback) any other exception out of the run (exit 3)

A child that dies without "done" (killed by a signal: SIGSEGV in native code, SIGKILL from the
out-of-memory killer) has written no metrics: the command writes the run's metrics JSON with
status "failed" and the error naming the signal (`died_record`).

Ctrl-C: the child ignores SIGINT (OSQP still traps it during a solve, and plan/qp.py raises
KeyboardInterrupt). The interrupted command sends the child SIGTERM, which the child turns into
KeyboardInterrupt: it stops where it is as an in-process run does (no metrics JSON; the recording
so far is flushed) and exits; one still alive STOP_S after the interrupt is killed.

Test hook (inert without the variable): with TESTBED_TEST_SIGSEGV_AFTER=N in the environment, the
child kills itself with SIGSEGV at its N-th progress report (after N planning periods of a run,
N simulated seconds of fly), so that tests can produce a native crash on demand.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import time
import traceback
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Optional

from testbed.cli.common import EXIT_INTERRUPTED, RaisedElsewhere
from testbed.config import ResolverName
from testbed.errors import InputError
from testbed.scenario import Scenario

SIGSEGV_HOOK = "TESTBED_TEST_SIGSEGV_AFTER"
"""The test hook's environment variable (module docstring)."""

STOP_S = 0.7
"""How long an interrupted child may take to stop (flushing its recording) before it is killed."""


@dataclass(frozen=True)
class RunJob:
    """One run for the child: `testbed run` (command "run") or `testbed fly` (command "fly").

    Attributes:
        resolver: the resolver named for the run (validated; "none" for fly); with avoidance
            off the run records "none", as testbed.run.loop.simulate does.
        particles: particles per UAV (run; None: the scenario's).
        plots: also draw the figures (run only).
    """

    command: str
    scenario: Scenario
    seed: int
    out: Path
    resolver: ResolverName
    avoidance: bool = True
    particles: Optional[int] = None
    rrd: bool = True
    plots: bool = False

    @property
    def stem(self) -> str:
        return f"{self.scenario.name}-s{self.seed}"

    @property
    def json_path(self) -> Path:
        return self.out / f"{self.stem}.json"


@dataclass(frozen=True)
class RunAnswer:
    """What a run produced: its metrics dict, the figures drawn, and why the child died (None
    when it finished; then the metrics are the run's own, else the failed record written)."""

    metrics: dict[str, Any]
    figures: tuple[str, ...] = ()
    died: Optional[str] = None


# ----------------------------------------------------------------------------------------------
# the run itself (in the child, or in process where there is no fork)

def fly_job(job: RunJob, progress: Callable[[float], None]) -> tuple[dict[str, Any], tuple[str, ...]]:
    """Fly `job` in this process: its metrics dict and the figure paths (JSON and figures written)."""
    if job.command == "fly":
        from testbed.run.fly import fly

        return fly(job.scenario, job.seed, job.out, rrd=job.rrd, progress=progress), ()
    from testbed.run.loop import simulate

    if job.rrd:  # Rerun (about 1 s) is imported with the rest of the code, before the run's clock
        import testbed.run.record  # noqa: F401  starts (as testbed/batch/execute.py imports the loop)

    outcome = simulate(job.scenario, job.seed, resolver=job.resolver, avoidance=job.avoidance,
                       particles=job.particles, out_dir=job.out, rrd=job.rrd, progress=progress)
    if not job.plots:
        return outcome.metrics, ()
    from testbed.report import run_plots as figures

    stem = job.out / job.stem
    drawn = (figures.top_view(job.scenario, outcome, f"{stem}-top.png"),
             figures.separation_over_time(job.scenario, {"this run": outcome}, f"{stem}-separation.png"),
             figures.airspeeds(job.scenario, outcome, f"{stem}-airspeed.png"))
    return outcome.metrics, tuple(str(p) for p in drawn)


def _reporter(conn) -> Callable[[float], None]:
    """The child's progress callback: one message per call; the test hook; a parent gone stops."""
    hook = os.environ.get(SIGSEGV_HOOK)
    calls = 0

    def report(t_s: float) -> None:
        nonlocal calls
        calls += 1
        if hook is not None and calls >= int(hook):
            os.kill(os.getpid(), signal.SIGSEGV)
        try:
            conn.send(("progress", float(t_s)))
        except OSError:  # the command is gone: stop as if interrupted
            raise KeyboardInterrupt("the testbed command that started this run has exited") from None

    return report


def _flush_recordings() -> None:
    """Rerun's end-of-process flush of its files, which a forked child skips (it exits without
    running atexit handlers): what an interrupted run recorded is kept, as in process."""
    rerun = sys.modules.get("rerun")
    shutdown = getattr(rerun, "rerun_shutdown", None)
    if shutdown is not None:
        shutdown()


def _child_main(job: RunJob, conn, parent_end) -> None:
    """The child: fly `job`, send the answer (module docstring); exit 130 when interrupted."""
    parent_end.close()
    stopping = False

    def on_sigterm(signum, frame):
        nonlocal stopping
        if not stopping:
            stopping = True
            raise KeyboardInterrupt("stopped by the testbed command")

    signal.signal(signal.SIGTERM, on_sigterm)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # blocked by the parent for the fork
    code = 0
    try:
        metrics, figures = fly_job(job, _reporter(conn))
        conn.send(("done", metrics, figures))
    except KeyboardInterrupt:
        stopping = True
        code = EXIT_INTERRUPTED
    except InputError as exc:
        conn.send(("input", exc.message, exc.file, exc.key))
    except Exception as exc:  # reported by the command as an internal failure (exit 3)
        conn.send(("raised", type(exc).__name__, str(exc), traceback.format_exc()))
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        _flush_recordings()
    sys.exit(code)


# ----------------------------------------------------------------------------------------------
# the command's side

class ChildRun:
    """A run started in a forked child; `wait` follows it to its end.

    Start it before any progress bar is shown: the bar's refresh thread must not exist at the
    fork.
    """

    def __init__(self, job: RunJob):
        ctx = multiprocessing.get_context("fork")
        self.job = job
        self.reader, writer = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(target=_child_main, args=(job, writer, self.reader), name=f"testbed {job.command}")
        # SIGINT blocked across the fork: the child ignores it before unblocking (no Ctrl-C can
        # raise in the child before its handlers are set); here a pending one arrives after.
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            self.proc.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        writer.close()
        self.started = time.perf_counter()
        self.t_s = 0.0

    def wait(self, update: Callable[[float], None]) -> RunAnswer:
        """Feed `update` the child's progress until it ends; its answer.

        Raises:
            InputError: the run found bad input.
            RaisedElsewhere: the run raised (an internal failure).
            KeyboardInterrupt: Ctrl-C (or SIGTERM) here, or the child was interrupted; the child
                is stopped first.
        """
        previous = signal.signal(signal.SIGTERM, _raise_interrupt)
        try:
            message = self._listen(update)
            self.proc.join()
        except KeyboardInterrupt:
            self.stop()
            raise
        finally:
            signal.signal(signal.SIGTERM, previous)
            self.reader.close()
        return self._answer(message)

    def _listen(self, update: Callable[[float], None]) -> Optional[tuple]:
        """The child's last message (None if it sent none), progress passed to `update`."""
        from multiprocessing.connection import wait

        last = None
        while True:
            ready = wait([self.reader, self.proc.sentinel])
            if self.reader in ready:
                try:
                    message = self.reader.recv()
                except EOFError:  # the child closed its end: it has exited
                    return last
                if message[0] == "progress":
                    self.t_s = message[1]
                    update(message[1])
                else:
                    last = message
            elif not self.reader.poll():
                return last

    def _answer(self, message: Optional[tuple]) -> RunAnswer:
        if message is not None and message[0] == "done":
            return RunAnswer(message[1], tuple(message[2]))
        if message is not None and message[0] == "input":
            raise InputError(message[1], file=message[2], key=message[3])
        if message is not None and message[0] == "raised":
            raise RaisedElsewhere(message[1], message[2], message[3])
        code = self.proc.exitcode
        if code == EXIT_INTERRUPTED:  # interrupted by a signal sent to the child alone
            raise KeyboardInterrupt
        error = death_message(code, self.t_s)
        metrics = died_record(self.job, error, time.perf_counter() - self.started)
        from testbed.run.files import write_json_atomic

        write_json_atomic(self.job.json_path, metrics)
        return RunAnswer(metrics, (), error)

    def stop(self) -> None:
        """SIGTERM (the child stops as if interrupted), SIGKILL if still alive after STOP_S."""
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(STOP_S)
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join()


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def death_message(exitcode: Optional[int], t_s: float) -> str:
    """Why a child that sent no answer ended, e.g. "the simulation died with SIGSEGV (Segmentation
    fault, signal 11) after 12 s of simulated time"."""
    if exitcode is not None and exitcode < 0:
        number = -exitcode
        try:
            name = signal.Signals(number).name
        except ValueError:
            name = f"signal {number}"
        how = f"died with {name} ({signal.strsignal(number) or 'unknown signal'}, signal {number})"
    else:
        how = f"exited with code {exitcode} without a result"
    return f"the simulation {how} after {t_s:g} s of simulated time"


def died_record(job: RunJob, error: str, wall_time_s: float) -> dict[str, Any]:
    """The metrics dict of a run whose child died: status "failed", `error`, every key of
    interfaces.md, the settings a `testbed run` records (fly records no particles or settings)."""
    from testbed.run.metrics import failed_record
    from testbed.run.results import RunSettings

    sc = job.scenario
    particles = sc.predictor.particles if job.particles is None else int(job.particles)
    if job.command == "fly":
        record = failed_record(sc, job.seed, "none", error, wall_time_s, particles, None)
        return replace(record, particles=None).to_dict()
    recorded = job.resolver if job.avoidance else "none"  # as testbed.run.loop.simulate records it
    settings = RunSettings.of(sc, job.seed, recorded, particles, job.rrd)
    record = failed_record(sc, job.seed, recorded, error, wall_time_s, particles, settings)
    return replace(record, avoidance=job.avoidance).to_dict()


def run_job(job: RunJob, update: Callable[[float], None], progress: Any) -> RunAnswer:
    """Fly `job` in a forked child (in process where fork does not exist), showing `progress`
    (a rich Progress, entered after the fork) fed with `update`."""
    if "fork" not in multiprocessing.get_all_start_methods():
        with progress:
            metrics, figures = fly_job(job, update)
        return RunAnswer(metrics, figures)
    child = ChildRun(job)
    with progress:
        return child.wait(update)
