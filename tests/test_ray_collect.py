"""`swingctl collect --ray`: a real two-node Ray cluster on loopback (a head and one more node,
one CPU each), the smoke recipe collected through it as a user runs it (the CLI as a
subprocess), compared with a one-machine collect: the same shards, byte for byte. A worker
killed with SIGKILL mid-chunk: the chunk runs again, and the dataset is still the same."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("ray")

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
SWINGCTL = str(BIN / "swingctl")
PAUSE_S = 0.1  # per trial on the cluster: a chunk of 12 lasts long enough to be killed in


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_nodes(address: str, n: int, deadline: float) -> None:
    while time.monotonic() < deadline:
        r = subprocess.run(
            [str(BIN / "ray"), "status", "--address", address],
            capture_output=True,
            text=True,
            timeout=60,
        )
        active = r.stdout.split("Active:")[-1].split("Pending:")[0]
        if r.returncode == 0 and active.count("node_") >= n:
            return
        time.sleep(1)
    raise RuntimeError(f"the Ray cluster at {address} did not come up: {r.stdout} {r.stderr}")


@pytest.fixture(scope="module")
def cluster() -> Iterator[tuple[str, Path]]:
    tmp = Path(tempfile.mkdtemp(prefix="rt", dir="/tmp"))  # Ray's socket paths must be short
    port = _free_port()
    address = f"127.0.0.1:{port}"
    env = os.environ | {
        "SWINGCTL_RAY_PID_LOG": str(tmp / "pids"),
        "SWINGCTL_RAY_TRIAL_PAUSE_S": str(PAUSE_S),
        "RAY_USAGE_STATS_ENABLED": "0",
    }
    common = ["--block", "--num-cpus", "1", "--node-ip-address", "127.0.0.1"]
    procs = []
    logs = []
    try:
        for args in (
            ["--head", "--port", str(port), "--temp-dir", str(tmp / "t")]
            + ["--include-dashboard=false"],
            ["--address", address],
        ):
            log = open(tmp / f"node{len(procs)}.log", "w")  # noqa: SIM115
            logs.append(log)
            procs.append(
                subprocess.Popen(
                    [str(BIN / "ray"), "start", *args, *common],
                    env=env,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                )
            )
            _wait_nodes(address, len(procs), time.monotonic() + 60)
        yield address, tmp
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGTERM)
        for p in reversed(procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
        for log in logs:
            log.close()
        shutil.rmtree(tmp, ignore_errors=True)


def collect(out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [SWINGCTL, "collect", "recipes/smoke.toml", "--out", str(out), "--no-record", *extra],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=180,
    )


@pytest.fixture(scope="module")
def local(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("local") / "ds"
    r = collect(out)
    assert r.returncode == 0, r.stderr
    return out


def assert_same(a: Path, b: Path) -> None:
    sa = sorted(p.name for p in (a / "shards").iterdir())
    sb = sorted(p.name for p in (b / "shards").iterdir())
    assert sa == sb and sa, (sa, sb)
    for name in sa:  # shard for shard, byte for byte
        assert (a / "shards" / name).read_bytes() == (b / "shards" / name).read_bytes(), name
    ma, mb = (json.loads((d / "manifest.json").read_text()) for d in (a, b))
    for key in ("status", "trials_planned", "trials_written", "outcomes", "total_steps"):
        assert ma[key] == mb[key], key
    assert mb["status"] == "complete"


def test_a_ray_collect_is_the_local_one(cluster, local: Path, tmp_path: Path) -> None:
    address, _ = cluster
    r = collect(tmp_path / "ray", "--ray", address)
    assert r.returncode == 0, r.stderr
    assert_same(local, tmp_path / "ray")


def test_resume_across_local_and_ray(cluster, local: Path, tmp_path: Path) -> None:
    address, _ = cluster
    out = tmp_path / "mixed"
    shutil.copytree(local, out)
    for shard in sorted((out / "shards").iterdir())[1::2]:
        shard.unlink()  # half the chunks "not yet run" on one machine
    r = collect(out, "--ray", address, "--resume")
    assert r.returncode == 0, r.stderr
    assert_same(local, out)


def test_a_worker_killed_mid_chunk_is_retried(cluster, local: Path, tmp_path: Path) -> None:
    address, tmp = cluster
    pids = tmp / "pids"
    pids.unlink(missing_ok=True)
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [SWINGCTL, "collect", "recipes/smoke.toml", "--out", str(out), "--no-record"]
        + ["--ray", address],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 90
    while not (pids.is_file() and pids.read_text().strip()) and time.monotonic() < deadline:
        time.sleep(0.02)
    chunk, pid = pids.read_text().split()[:2]
    time.sleep(3 * PAUSE_S)  # a few trials into the chunk
    os.kill(int(pid), signal.SIGKILL)
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == 0, err
    starts = [line.split() for line in pids.read_text().splitlines()]
    assert [c for c, _ in starts].count(chunk) == 2, starts  # the killed chunk ran again
    assert not [p for c, p in starts[1:] if p == pid], starts  # ... not on the dead worker
    assert_same(local, out)  # all its trials once, none twice: the same shards


def _one_line(r: subprocess.CompletedProcess, words: str) -> None:
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert len(lines) == 1 and lines[0].startswith("swingctl: error:"), r.stderr
    assert words in lines[0], lines[0]


def test_an_unreachable_cluster_is_one_line_exit_2(tmp_path: Path) -> None:
    _one_line(collect(tmp_path / "x", "--ray", f"127.0.0.1:{_free_port()}"), "no Ray head")
    _one_line(collect(tmp_path / "x", "--ray", "nowhere"), "HOST:PORT")
    assert not (tmp_path / "x").exists()


def test_missing_ray_is_one_line_exit_2(tmp_path: Path) -> None:
    code = (
        "import sys; sys.modules['ray'] = None; from swingctl.cli import main; "
        f"sys.argv = ['swingctl', 'collect', 'recipes/smoke.toml', '--out', "
        f"{str(tmp_path / 'x')!r}, '--ray', '127.0.0.1:1', '--no-record']; main()"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    _one_line(r, "pip install")
    assert not (tmp_path / "x").exists()
