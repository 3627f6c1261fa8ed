"""`swingctl view PATH`: open a recording in the Rerun viewer (native, or `--web` in a browser).

Both run the `rerun` CLI that comes with rerun-sdk. That command is a Python wrapper that
starts the viewer binary as its child, so it runs in a session of its own and is stopped as a
process group: stopping the wrapper alone would leave the viewer serving.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import urllib.parse
from pathlib import Path
from typing import Annotated

import typer

from swingctl import console
from swingctl.errors import UserError

STARTUP_TIMEOUT_S = 30.0
_WEB = re.compile(r"Hosting a web-viewer at http://[^:/\s]+:(\d+)")
_GRPC = re.compile(r"Listening for gRPC connections on [^\s]*:(\d+)")


def register(app: typer.Typer) -> None:
    app.command("view")(view_command)


def rerun_executable() -> str:
    """The `rerun` CLI of this environment (next to this Python), else the one on PATH."""
    exe = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")
    if exe is None:
        raise UserError("the `rerun` command is missing; reinstall rerun-sdk")
    return exe


def has_display() -> bool:
    if sys.platform != "linux":
        return True  # macOS and Windows always have a window system
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def web_url(web_port: int, grpc_port: int) -> str:
    """The viewer page, told to load from the gRPC server by 127.0.0.1 (the CLI says
    `localhost`, which a browser may resolve to ::1, where nothing listens)."""
    proxy = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
    return f"http://127.0.0.1:{web_port}/?url={urllib.parse.quote(proxy, safe='')}"


def stop_group(proc: subprocess.Popen, timeout_s: float = 5.0) -> None:
    """Stop the wrapper and the viewer it started (one process group), by its id."""
    if proc.poll() is not None:
        return
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=timeout_s)
            return
        except subprocess.TimeoutExpired:
            continue


def start_web(path: Path, *, web_port: int = 0, grpc_port: int = 0) -> tuple[subprocess.Popen, str]:
    """Serve the web viewer and `path` on 127.0.0.1; return the process and the URL.

    Ports 0 let the CLI pick free ones; it reports them in its log, read here. `--serve-web`
    (not `--web-viewer`) because the latter also tries to open a browser."""
    cmd = [
        rerun_executable(),
        "--serve-web",
        "--bind",
        "127.0.0.1",
        "--web-viewer-port",
        str(web_port),
        "--port",
        str(grpc_port),
        str(path),
    ]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        text=True,
        start_new_session=True,
    )
    ports: dict[str, int] = {}
    log: list[str] = []
    ready = threading.Event()

    def read() -> None:  # drain the log for as long as it runs, or the viewer blocks on it
        assert proc.stdout is not None
        for line in proc.stdout:
            log.append(line)
            for key, pattern in (("web", _WEB), ("grpc", _GRPC)):
                if key not in ports and (m := pattern.search(line)):
                    ports[key] = int(m.group(1))
            if len(ports) == 2:
                ready.set()
        ready.set()

    threading.Thread(target=read, daemon=True).start()
    ready.wait(STARTUP_TIMEOUT_S)
    if len(ports) < 2:
        stop_group(proc)
        tail = "".join(log[-5:]).strip().replace("\n", " | ")
        raise UserError(f"the web viewer did not start: {tail or 'no output'}")
    return proc, web_url(ports["web"], ports["grpc"])


def _wait(proc: subprocess.Popen) -> int:
    # the viewer runs in a session of its own: whoever stops us (SIGTERM, a closed terminal)
    # must stop it too, so those signals unwind through the `finally` below
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, lambda signum, frame: sys.exit(128 + signum))
    try:
        return proc.wait()
    except KeyboardInterrupt:
        return 0
    finally:
        stop_group(proc)


def view_command(
    path: Annotated[Path, typer.Argument(help="A .rrd recording")],
    web: Annotated[
        bool, typer.Option("--web", help="Serve the web viewer on 127.0.0.1 and print its URL")
    ] = False,
    web_port: Annotated[int, typer.Option(help="--web: HTTP port (0: any free one)")] = 0,
    grpc_port: Annotated[int, typer.Option(help="--web: gRPC port (0: any free one)")] = 0,
) -> None:
    """Open a recording in the Rerun viewer; `--web` serves it to a browser instead."""
    if not path.is_file():
        raise UserError(f"{path}: no such recording")
    if web:
        proc, url = start_web(path, web_port=web_port, grpc_port=grpc_port)
        # the URL alone on stdout, flushed: scripts (and the tests) read it from there
        print(url, flush=True)
        console.err.print("serving the web viewer; stop with Ctrl-C")
        raise typer.Exit(_wait(proc))
    if not has_display():
        raise UserError(
            "no display (DISPLAY and WAYLAND_DISPLAY are unset) for the native viewer; "
            f"use: swingctl view --web {path}"
        )
    proc = subprocess.Popen([rerun_executable(), str(path)], start_new_session=True)
    started = time.monotonic()
    code = _wait(proc)
    if code != 0 and time.monotonic() - started < 10:
        raise UserError(f"the Rerun viewer exited with code {code} (no usable display?)")
