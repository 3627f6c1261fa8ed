"""The Rerun viewer, run for `swingctl view`: native, or serving the web viewer on 127.0.0.1.

Both run the `rerun` CLI that comes with rerun-sdk. That command is a Python wrapper that
starts the viewer binary as its child, so it runs in a session of its own and is stopped as a
process group: stopping the wrapper alone would leave the viewer serving. Whatever ends
`swingctl view` (SIGTERM, SIGINT, SIGHUP, or its parent's death, which Linux turns into a
SIGTERM through PR_SET_PDEATHSIG and a watcher thread catches elsewhere) stops that group first.
A file that is not a Rerun recording is refused (its magic bytes), not served forever.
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
from typing import Any

from swingctl.common.errors import UserError

STARTUP_TIMEOUT_S = 30.0
_WEB = re.compile(r"Hosting a web-viewer at http://[^:/\s]+:(\d+)")
_GRPC = re.compile(r"Listening for gRPC connections on [^\s]*:(\d+)")
RRD_MAGICS = (b"RRF0", b"RRF1", b"RRF2")  # the first bytes of an .rrd file, by format version
STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)
PARENT_POLL_S = 0.5
_children: list[subprocess.Popen] = []  # viewer groups this process started and must stop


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


def check_recording(path: Path) -> None:
    """Refuse what the viewer would not load: a missing file, or one that is no .rrd."""
    if not path.is_file():
        raise UserError(f"{path}: no such recording")
    try:
        with path.open("rb") as f:
            head = f.read(4)
    except OSError as exc:
        raise UserError(f"{path}: unreadable ({exc.strerror})") from None
    if head not in RRD_MAGICS:
        raise UserError(f"{path}: not a Rerun recording (an .rrd file starts with RRF)")


def _stop_children_and_exit(signum: int, frame: object = None) -> None:
    for proc in list(_children):
        stop_group(proc)
    os._exit(128 + signum)  # no unwinding: a second signal must not interrupt the stop


def guard_children() -> None:
    """Stop the viewer this process starts on SIGTERM, SIGINT, SIGHUP and its parent's death."""
    for sig in STOP_SIGNALS:
        signal.signal(sig, _stop_children_and_exit)
    parent = os.getppid()
    if sys.platform == "linux":
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # the parent died before the line above
        _stop_children_and_exit(signal.SIGTERM)

    def watch() -> None:  # where PDEATHSIG is missing (or a subreaper adopts us)
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        _stop_children_and_exit(signal.SIGTERM)

    threading.Thread(target=watch, daemon=True).start()


def _popen(cmd: list[str], **kwargs: Any) -> subprocess.Popen:
    proc = subprocess.Popen(cmd, start_new_session=True, **kwargs)
    _children.append(proc)
    return proc


def stop_group(proc: subprocess.Popen, timeout_s: float = 5.0) -> None:
    """Stop the wrapper and the viewer it started (one process group, whose id is the
    wrapper's), by that id, and wait until the group is empty: the viewer may outlive the
    wrapper. Reaps with waitpid directly, not Popen.wait, so that a signal handler can call
    it while the main thread is inside Popen.wait (which holds a lock)."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return  # nothing of it is left
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            _reap(proc)
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.02)


def _reap(proc: subprocess.Popen) -> None:
    if proc.returncode is not None:
        return
    try:
        pid, status = os.waitpid(proc.pid, os.WNOHANG)
    except ChildProcessError:
        return
    if pid:
        proc.returncode = os.waitstatus_to_exitcode(status)


def recordings_in(folder: Path) -> list[Path]:
    """The .rrd recordings directly in `folder` (a reproduce's recordings/), sorted; empty
    for a dataset folder (it has a manifest) or a folder without recordings."""
    from swingctl.data.dataset import MANIFEST

    if (folder / MANIFEST).is_file():
        return []
    return sorted(p for p in folder.glob("*.rrd") if p.is_file())


def _serve_web_command(paths: list[Path], web_port: int, grpc_port: int) -> list[str]:
    return [
        rerun_executable(),
        "--serve-web",
        "--bind",
        "127.0.0.1",
        "--web-viewer-port",
        str(web_port),
        "--port",
        str(grpc_port),
        *map(str, paths),
    ]


def _read_ports(proc: subprocess.Popen) -> tuple[dict[str, int], list[str]]:
    """The web and gRPC ports the CLI reports in its log (at most STARTUP_TIMEOUT_S to do
    so), and its log so far; the log is drained for as long as it runs."""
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
    return ports, log


def start_web(
    paths: list[Path], *, web_port: int = 0, grpc_port: int = 0
) -> tuple[subprocess.Popen, str]:
    """Serve the web viewer and `paths` on 127.0.0.1; return the process and the URL.

    Ports 0 let the CLI pick free ones; it reports them in its log, read here. `--serve-web`
    (not `--web-viewer`) because the latter also tries to open a browser."""
    proc = _popen(
        _serve_web_command(paths, web_port, grpc_port),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        text=True,
    )
    ports, log = _read_ports(proc)
    if len(ports) < 2:
        stop_group(proc)
        tail = "".join(log[-5:]).strip().replace("\n", " | ")
        raise UserError(f"the web viewer did not start: {tail or 'no output'}")
    return proc, web_url(ports["web"], ports["grpc"])


def wait(proc: subprocess.Popen) -> int:
    # the viewer runs in a session of its own: whoever stops us (SIGTERM, SIGINT, a closed
    # terminal, our parent's death) stops it too, through the handlers of guard_children
    try:
        return proc.wait()
    finally:
        stop_group(proc)


def open_native(paths: list[Path], shown: Path) -> None:
    """Open `paths` in the native viewer and wait until it is closed; no display, or a viewer
    that gives up at once, is a UserError (`shown`: what the user named, for its advice)."""
    if not has_display():
        raise UserError(
            "no display (DISPLAY and WAYLAND_DISPLAY are unset) for the native viewer; "
            f"use: swingctl view --web {shown}"
        )
    proc = _popen([rerun_executable(), *map(str, paths)])
    started = time.monotonic()
    code = wait(proc)
    if code != 0 and time.monotonic() - started < 10:
        raise UserError(f"the Rerun viewer exited with code {code} (no usable display?)")


def dataset_recording(folder: Path, save: Path | None, level: str) -> tuple[Path, int]:
    """Write the dataset's trials as a recording; return its path and how many trials."""
    from swingctl.data import dataset
    from swingctl.record.recording import default_path
    from swingctl.view.replay import record

    dataset.read_manifest(folder)  # not a dataset, or an unknown schema: one line, exit 2
    out = save if save is not None else default_path("dataset", folder.resolve().name)
    return out, record(folder, out, level)
