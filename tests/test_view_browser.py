"""`swingctl view --web` serves a real collect's recording; headless Chromium loads all of it.

Debian's chromium, driven by Playwright (no browser download); every request that does not
go to 127.0.0.1 is blocked. What the viewer holds is read back from the page: its
`save_recording()` bytes must verify and hold every trial's final angle from the dataset,
and its active blueprint must be the one the recording brought.
"""

from __future__ import annotations

import base64
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pyarrow.parquet as pq
import pytest

from tests.conftest import ROOT, SWINGCTL, clean_env, rerun_cli

CHROMIUM = Path("/usr/lib/chromium/chromium")
ARGS = [
    "--no-sandbox",
    "--enable-unsafe-swiftshader",
    "--use-angle=swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--disable-sync",
]
LOAD_TIMEOUT_S = 150.0  # a bound, not a measurement: a busy 2-core machine needs ~40 s
# the page's bytes leave it as base64, in slices (String.fromCharCode takes few arguments)
SAVE_JS = """(what) => {
  let bytes;
  try {
    bytes = what === "blueprint" ? window._handle.save_blueprint()
                                 : window._handle.save_recording();
  } catch (e) {
    return "";  // "No active recording to save": nothing has arrived yet
  }
  let s = "";
  for (let i = 0; i < bytes.length; i += 0x8000)
    s += String.fromCharCode.apply(null, bytes.subarray(i, i + 0x8000));
  return btoa(s);
}"""

SIZE_JS = "() => { try { return window._handle.save_recording().length } catch (e) { return 0 } }"

pytestmark = pytest.mark.browser


def _require_browser() -> None:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        missing = "playwright for Python is not installed"
    else:
        missing = "" if CHROMIUM.exists() else f"{CHROMIUM} is missing"
    if missing:
        if os.environ.get("SWINGCTL_REQUIRE_SERVICES") == "1":
            pytest.fail(missing)
        pytest.skip(missing)


def _view_cmd() -> list[str]:
    """`swingctl view`, through the real CLI once it mounts the command."""
    from swingctl.cli import app

    if any(c.name == "view" for c in app.registered_commands):
        return [*SWINGCTL, "view"]
    mount = (
        "import typer; from swingctl.commands import view; a = typer.Typer();"
        " a.callback()(lambda: None); view.register(a); a()"
    )
    return [sys.executable, "-c", mount, "view"]


def _start_view(path: Path, home: Path) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen(
        [*_view_cmd(), "--web", str(path)],
        cwd=ROOT,
        env=clean_env(home),
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        start_new_session=True,
    )
    url: list[str] = []
    got = threading.Event()

    def first_line() -> None:
        url.append(proc.stdout.readline().strip())
        got.set()

    threading.Thread(target=first_line, daemon=True).start()
    got.wait(60)
    return proc, (url[0] if url else "")


def _stop(proc: subprocess.Popen) -> None:
    """SIGTERM to `swingctl view`'s group: it stops the viewer's own group, then exits."""
    if proc.poll() is None:
        os.killpg(proc.pid, 15)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 9)
            proc.wait(5)


def _listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def _read_bytes(data: bytes, kind: str = "recording") -> tuple[dict, Path]:
    """Entity path -> record batches of the recording (or blueprint) the viewer saved."""
    from rerun.chunk import RrdReader

    f = Path(tempfile.mkstemp(suffix=".rrd")[1])
    f.write_bytes(data)
    reader = RrdReader(f)
    out: dict = {}
    for store in reader.recordings() if kind == "recording" else reader.blueprints():
        for chunk in reader.stream(store=store):
            out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out, f


def _final_angles(logged: dict) -> dict[int, float]:
    angles = {}
    for rb in logged.get("/trial/final_angle", []):
        if "trial" in rb.schema.names:
            for k, v in zip(
                rb.column("trial").to_pylist(),
                rb.column("Scalars:scalars").to_pylist(),
                strict=True,
            ):
                angles[k] = v[0]
    return angles


@pytest.mark.parametrize("source", ["collect", "dataset"])
def test_web_viewer_shows_a_collect_recording(source, tiny_dataset, home, tmp_path) -> None:
    """`collect`: the collect's own recording; `dataset`: the one `swingctl view DIR` writes
    from the dataset's stored fields alone."""
    _require_browser()
    from playwright.sync_api import sync_playwright

    data, recording = tiny_dataset
    if source == "dataset":
        recording = tmp_path / "dataset.rrd"
        res = subprocess.run(
            [*SWINGCTL, "view", str(data), "--save", str(recording)],
            cwd=ROOT, env=clean_env(home), capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert res.returncode == 0, res.stderr
    table = pq.read_table(data / "shards").to_pydict()
    expected = dict(zip(table["trial_id"], table["final_angle_deg"], strict=True))
    t0 = time.monotonic()
    proc, url = _start_view(recording, home)
    try:
        assert url.startswith("http://127.0.0.1:"), f"no URL from swingctl view --web: {url!r}"
        web_port = urlparse(url).port
        served_s = time.monotonic() - t0
        blocked: list[str] = []

        def only_loopback(route) -> None:
            if urlparse(route.request.url).hostname == "127.0.0.1":
                route.continue_()
            else:
                blocked.append(route.request.url)
                route.abort()

        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=ARGS)
            # the viewer ingests between frames, and the software rasterizer draws a small
            # page fast: at 400 x 300 it loads in a third of the time it takes at 1400 x 900
            page = browser.new_page(viewport={"width": 400, "height": 300})
            page.route("**/*", only_loopback)
            t1 = time.monotonic()
            page.goto(url)
            page.wait_for_function("() => !!window._handle", timeout=60_000)
            handle_s = time.monotonic() - t1
            held: dict = {}
            last = 0
            while time.monotonic() - t1 < LOAD_TIMEOUT_S:
                time.sleep(2.0)
                # saving costs the page time: only look inside once the size settles
                size = page.evaluate(SIZE_JS)
                settled, last = size > 0 and abs(size - last) < 0.01 * size, size
                if not settled:
                    continue
                held, saved_file = _read_bytes(
                    base64.b64decode(page.evaluate(SAVE_JS, "recording"))
                )
                if len(_final_angles(held)) == len(expected):
                    break
            loaded_s = time.monotonic() - t1
            assert not page.evaluate("() => window._handle.has_panicked()")
            saved_bp = base64.b64decode(page.evaluate(SAVE_JS, "blueprint"))
            blueprint, _ = _read_bytes(saved_bp, "blueprint")
            page.set_viewport_size({"width": 1000, "height": 640})
            time.sleep(2.0)  # redrawn at full size, with everything in
            png = page.screenshot()
            Path(tmp_path / "viewer.png").write_bytes(png)
            shot = np.frombuffer(png, np.uint8)
            browser.close()
        print(
            f"\nviewer served in {served_s:.1f} s, page handle after {handle_s:.1f} s, "
            f"recording fully loaded after {loaded_s:.1f} s; blocked {len(blocked)} requests"
        )
        assert _final_angles(held) == pytest.approx(expected)
        res = subprocess.run(
            [*rerun_cli(), "rrd", "verify", "--check-footers", "false", str(saved_file)],
            env=clean_env(home),
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert res.returncode == 0, res.stdout + res.stderr
        names = " ".join(str(rb.to_pylist()) for batches in blueprint.values() for rb in batches)
        assert "Marker field (arrows x8)" in names and "Per trial: final angle (deg)" in names
        import cv2

        image = cv2.imdecode(shot, cv2.IMREAD_GRAYSCALE)
        assert image.shape == (640, 1000) and image.std() > 20  # not a blank page
    finally:
        _stop(proc)
    assert proc.returncode is not None and not _listening(web_port)
