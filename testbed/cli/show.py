"""`testbed show FILE.rrd [--web]`: a recording in Rerun's native viewer, or served to its web
viewer (a browser) with the URL printed.

The native viewer needs a display: on Linux without DISPLAY and WAYLAND_DISPLAY the command says
so in one line and suggests --web (exit 2). With --web the `rerun` executable (shipped with
rerun-sdk) serves the file on 127.0.0.1 only: `rerun FILE --serve-web` where there is no display
(it opens no browser), `rerun FILE --web-viewer` where there is one (it opens the default
browser too). The command prints the URL once the viewer reports it and serves until Ctrl-C.
"""

from __future__ import annotations

import contextlib
import os
import queue
import re
import shutil
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path
from typing import Optional
from urllib.parse import parse_qs, urlsplit

import typer

from testbed.cli.common import EXIT_OK, app, debug_option, debug_wanted, guarded, has_display, note, port_number, say
from testbed.errors import InputError

LOOPBACK = "127.0.0.1"
WEB_VIEWER_PORT, GRPC_PORT = 9090, 9876
"""Rerun's own default ports: the web viewer's HTTP server and the gRPC server it reads from."""

STARTUP_TIMEOUT_S = 30.0
"""How long the web viewer may take to report its address."""

_RRD_MAGIC = b"RRF"
_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")
_URL = re.compile(r"connect at (https?://\S+)")


def _recording(file: Path) -> Path:
    """`file` if it is a readable Rerun recording; else one InputError saying what it is."""
    if not file.exists():
        raise InputError("no such recording", file=str(file))
    if not file.is_file():
        raise InputError("expected a Rerun recording (.rrd file), got a folder or a special file", file=str(file))
    if file.suffix.lower() != ".rrd":
        raise InputError(f"expected a Rerun recording (.rrd), got a {file.suffix or 'suffix-less'} file "
                         "(testbed show opens the .rrd that testbed run writes)", file=str(file))
    try:
        with open(file, "rb") as fh:
            head = fh.read(len(_RRD_MAGIC))
    except OSError as exc:
        raise InputError(f"cannot read the recording: {exc.strerror or exc}", file=str(file)) from None
    if head != _RRD_MAGIC:
        raise InputError("not a Rerun recording (it does not start as an .rrd file does)", file=str(file))
    return file


def _rerun_exe(file: Path) -> str:
    exe = shutil.which("rerun")
    if exe is None:
        raise InputError("the Rerun viewer (`rerun`, shipped with rerun-sdk) is not on PATH", file=str(file))
    return exe


def _check_port_free(port: int, key: str) -> None:
    """Fail early (bad input, naming the flag) when a fixed port is already taken on the loopback."""
    if port == 0:
        return
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((LOOPBACK, port))
        except OSError:
            raise InputError(f"port {port} on {LOOPBACK} is in use; choose another (0: any free port)",
                             key=key) from None


def _pump(stream, lines: "queue.Queue[Optional[str]]") -> None:
    """Move the viewer's output lines into `lines` (None at the end) so that its pipe never fills."""
    for raw in stream:
        lines.put(_ANSI.sub("", raw).rstrip())
    lines.put(None)


def _wait_for_url(proc: subprocess.Popen, lines: "queue.Queue[Optional[str]]", echo: bool) -> str:
    """The URL the web viewer reports; raises RuntimeError if it ends or stays silent."""
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    last = ""
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=0.2)
        except queue.Empty:
            continue
        if line is None:
            raise RuntimeError(f"the Rerun web viewer stopped (exit {proc.wait()}): {last or 'no output'}")
        if echo:
            note(line)
        last = line or last
        found = _URL.search(line)
        if found:
            return found.group(1)
    raise RuntimeError(f"the Rerun web viewer reported no address within {STARTUP_TIMEOUT_S:g} s "
                       f"(last output: {last or 'none'})")


def _ports(url: str) -> tuple[Optional[int], Optional[int]]:
    """(web viewer port, gRPC port) read back from the viewer's URL."""
    parts = urlsplit(url)
    inner = parse_qs(parts.query).get("url", [""])[0]
    return parts.port, urlsplit(inner).port if inner else None


def _stop(proc: subprocess.Popen) -> None:
    """End the viewer and its children (it runs in a session of its own)."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=5)
    except (ProcessLookupError, PermissionError):
        pass
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def _on_sigterm(signum, frame) -> None:
    raise KeyboardInterrupt


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM raises KeyboardInterrupt meanwhile, so that the viewer is stopped on the way out
    (it runs in its own session: a signal to this process alone would leave it serving)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def serve_web(file: Path, port: int, grpc_port: int, echo: bool) -> int:
    """Serve `file` to Rerun's web viewer on the loopback until Ctrl-C; print the URL to open."""
    exe = _rerun_exe(file)
    _check_port_free(port, "--port")
    _check_port_free(grpc_port, "--grpc-port")
    mode = "--web-viewer" if has_display() else "--serve-web"  # --serve-web never opens a browser
    cmd = [exe, str(file), mode, "--bind", LOOPBACK, "--web-viewer-port", str(port), "--port", str(grpc_port)]
    with _sigterm_as_interrupt():
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True, errors="replace", start_new_session=True)
        try:
            lines: "queue.Queue[Optional[str]]" = queue.Queue()
            threading.Thread(target=_pump, args=(proc.stdout, lines), daemon=True).start()
            url = _wait_for_url(proc, lines, echo)
            web, grpc = _ports(url)
            say(f"web viewer: {url}")
            note(f"serving {file} on {LOOPBACK} (web viewer port {web}, gRPC port {grpc}); Ctrl-C to stop. "
                 f"From another machine: ssh -L {web}:localhost:{web} -L {grpc}:localhost:{grpc} THIS_HOST, "
                 "then open the URL there.")
            code = proc.wait()
        finally:
            _stop(proc)
    if code != 0:
        raise RuntimeError(f"the Rerun web viewer stopped with exit code {code}")
    return EXIT_OK


def open_native(file: Path) -> int:
    """Open `file` in the native Rerun viewer; needs a display."""
    if not has_display():
        raise InputError("no display here (DISPLAY and WAYLAND_DISPLAY are unset), so the native viewer "
                         f"cannot open; serve it to a browser instead: testbed show --web {file}", file=str(file))
    code = subprocess.call([_rerun_exe(file), str(file)])
    if code != 0:
        raise RuntimeError(f"the Rerun viewer stopped with exit code {code}")
    return EXIT_OK


@app.command()
def show(ctx: typer.Context,
         file: Path = typer.Argument(..., help="A .rrd recording (testbed run writes one per run)."),
         web: bool = typer.Option(False, "--web",
                                  help="Serve the recording to Rerun's web viewer on this machine's loopback "
                                       "(open the printed URL in a browser) instead of opening the native "
                                       "viewer; for machines without a display."),
         port: int = typer.Option(WEB_VIEWER_PORT, "--port", parser=port_number, metavar="PORT",
                                  help="With --web: the web viewer's HTTP port (0: any free port)."),
         grpc_port: int = typer.Option(GRPC_PORT, "--grpc-port", parser=port_number, metavar="PORT",
                                       help="With --web: the port of the gRPC server the web viewer reads "
                                            "the recording from (0: any free port)."),
         debug: bool = debug_option()) -> None:
    """Open a saved run in the Rerun viewer (native, or --web for a browser)."""
    wants_debug = debug_wanted(ctx, debug)

    def body() -> int:
        recording = _recording(file)
        if web:
            return serve_web(recording, port, grpc_port, echo=wants_debug)
        return open_native(recording)

    guarded(body, wants_debug)

