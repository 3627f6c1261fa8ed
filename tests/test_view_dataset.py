"""`swingctl view DIR` on a dataset (a verified recording whose tactile fields are the
dataset's), a file that is not a recording refused, and the viewer child stopped whatever
ends `swingctl view` (SIGTERM, SIGINT, SIGHUP, its parent's death)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from swingctl.data import dataset
from tests.conftest import ROOT, SWINGCTL, clean_env, rerun_cli, run_cli


def logged(path: Path) -> dict[str, list]:
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    out: dict[str, list] = {}
    for store in reader.recordings():
        for chunk in reader.stream(store=store):
            out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out


def fields_by_trial(batches: list) -> dict[int, np.ndarray]:
    """trial -> its tactile/field tensors in time order, (n, 12, 14, 2) float32."""
    rows: dict[int, list] = {}
    for rb in batches:
        for trial, t, cell in zip(
            rb.column("trial").to_pylist(),
            rb.column("sim_time").cast("int64").to_pylist(),
            rb.column("Tensor:data").to_pylist(),
            strict=True,
        ):
            (tensor,) = cell
            values = np.asarray(tensor["buffer"], np.float32).reshape(tensor["shape"])
            rows.setdefault(trial, []).append((t, values))
    return {k: np.stack([v for _, v in sorted(r, key=lambda p: p[0])]) for k, r in rows.items()}


@pytest.mark.parametrize("level", ["frames", "summary"])
def test_view_on_a_dataset_writes_a_verified_recording_of_its_fields(
    level, tiny_dataset, tmp_path, home
):
    root, collect_rec = tiny_dataset
    out = tmp_path / "dataset.rrd"
    res = run_cli(["view", root, "--save", out, "--level", level], home)
    assert res.returncode == 0, res.stderr
    assert str(out) in res.stderr and out.stat().st_size > 0
    verify = subprocess.run(
        [*rerun_cli(), "rrd", "verify", str(out)],
        env=clean_env(home),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert verify.returncode == 0, verify.stdout + verify.stderr
    got = logged(out)
    # the entities of a collect's recording, nothing it does not have
    assert set(got) <= set(logged(collect_rec)) | {"/__properties/swingctl"}
    for entity in ("/tactile/field", "/tactile/markers", "/trial/outcome", "/trial/stage",
                   "/trial/width", "/trial/final_angle", "/recipe"):  # fmt: skip
        assert entity in got, entity
    table = pq.read_table(root / "shards").sort_by("trial_id")
    tilt = dataset.tensor_numpy(table.column("tilt"))
    shake = dataset.tensor_numpy(table.column("shake"))
    fields = fields_by_trial(got["/tactile/field"])
    assert sorted(fields) == table.column("trial_id").to_pylist()
    for k, trial in enumerate(table.column("trial_id").to_pylist()):
        expected = tilt[k] if level == "summary" else np.concatenate([tilt[k], shake[k]])
        assert fields[trial].shape == expected.shape
        assert np.array_equal(fields[trial].view(np.uint32), expected.view(np.uint32)), trial


def test_view_refuses_a_file_that_is_not_a_recording(tmp_path, home):
    bad = tmp_path / "notes.rrd"
    bad.write_text("not a rerun recording\n")  # 22 bytes
    for extra in ([], ["--web"]):
        t0 = time.monotonic()
        res = run_cli(["view", *extra, bad], home, timeout=60)
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2 and len(lines) == 1, res.stderr
        assert lines[0].startswith("swingctl: error: ") and "not a Rerun recording" in lines[0]
        assert time.monotonic() - t0 < 30


def _session_members(sid: int) -> list[int]:
    """Processes of session `sid` (the viewer wrapper runs in a session of its own)."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":  # state, ppid, pgrp, session
            pids.append(int(stat.parent.name))
    return pids


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*/children"):
        out += [int(p) for p in task.read_text().split()]
    return out


def _first_line(stream) -> str:
    got: list[str] = []
    t = threading.Thread(target=lambda: got.append(stream.readline()), daemon=True)
    t.start()
    t.join(90)
    return got[0].strip() if got else ""


@pytest.mark.skipif(sys.platform != "linux", reason="reads /proc")
@pytest.mark.parametrize("how", ["SIGTERM", "SIGINT", "SIGHUP", "parent dies"])
def test_the_viewer_it_started_stops_with_swingctl_view(how, tiny_dataset, home):
    _, recording = tiny_dataset
    view = [*SWINGCTL, "view", "--web", str(recording)]
    if how == "parent dies":  # a parent that prints the child's pid, then is SIGKILLed
        view = [sys.executable, "-c",
                "import subprocess, sys; p = subprocess.Popen(sys.argv[1:]);"
                " print(p.pid, flush=True); p.wait()", *view]  # fmt: skip
    proc = subprocess.Popen(
        view, cwd=ROOT, env=clean_env(home), stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    viewer: list[int] = []
    try:
        pid = int(_first_line(proc.stdout)) if how == "parent dies" else proc.pid
        url = _first_line(proc.stdout)
        assert url.startswith("http://127.0.0.1:"), f"no URL from swingctl view: {url!r}"
        (wrapper,) = _children(pid)
        viewer = _session_members(wrapper)
        assert wrapper in viewer and len(viewer) >= 1
        if how == "parent dies":
            proc.send_signal(signal.SIGKILL)
        else:
            proc.send_signal(getattr(signal, how))
        proc.wait(30)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and (_session_members(wrapper) or _alive(pid)):
            time.sleep(0.1)
        assert not _session_members(wrapper), f"left running: {_session_members(wrapper)}"
        assert not _alive(pid), "swingctl view outlived its parent"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for p in viewer:  # a failed test leaves nothing running: what it found, by pid
            if _alive(p):
                os.kill(p, signal.SIGKILL)


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"
