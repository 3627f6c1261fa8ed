"""`swingctl collect --ray ADDRESS`: every chunk of trials a Ray task, across a cluster.

Each task runs one chunk (the same chunks, by the same ids, as `--workers`), and writes its
shard atomically into the dataset folder itself, which every node sees (a shared
filesystem); the driver only writes the manifest and logs the trials it gets back. A worker
that dies mid-chunk (killed, its node lost) leaves no shard behind, and Ray runs the chunk
again: the same trials from the same seeds, so the dataset is the same shard for shard as a
one-machine run, and nothing is duplicated. `--resume` finds the finished shards whichever
way they were written.

Ray is an optional extra (`pip install -e ".[ray]"`): imported only here, only when asked.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from swingctl.common.errors import UserError
from swingctl.rig import worker
from swingctl.rig.pipeline import TrialResult, TrialSpec
from swingctl.rig.worker import WorkerArgs

RETRIES = 3  # Ray re-runs a chunk whose worker died this many times before giving up
PID_LOG_ENV = "SWINGCTL_RAY_PID_LOG"  # tests: a file each task appends "chunk pid" to
TRIAL_PAUSE_ENV = "SWINGCTL_RAY_TRIAL_PAUSE_S"  # tests: a pause per trial, to kill mid-chunk


def import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise UserError(
            '--ray needs Ray, an optional extra: pip install -e ".[ray]" -c constraints.txt'
        ) from None
    return ray


def check_address(address: str) -> None:
    """A HOST:PORT that refuses a TCP connection: one clear line, not Ray's minute of retries."""
    if address in ("auto", "local") or address.startswith("ray://"):
        return
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or not host:
        raise UserError(f"--ray {address!r}: expected HOST:PORT of a Ray head (or auto)")
    try:
        with socket.create_connection((host, int(port)), timeout=5):
            pass
    except OSError as exc:
        raise UserError(
            f"--ray {address}: no Ray head answers there ({exc.strerror or exc}); start one "
            "with `ray start --head --port PORT` (docs/scale.md)"
        ) from None


def connect(address: str) -> Any:
    ray = import_ray()
    check_address(address)
    if not ray.is_initialized():
        try:
            ray.init(address=address, log_to_driver=False, logging_level="ERROR")
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise UserError(f"--ray {address}: {str(exc).splitlines()[0]}") from None
    return ray


_worker_args: WorkerArgs | None = None


def run_chunk(
    args: WorkerArgs, out: str, shake_frames: int, chunk: int, trials: list[TrialSpec]
) -> tuple[int, list[TrialResult]]:
    """One chunk on a Ray worker: run it, write its shard into OUT atomically, return it."""
    global _worker_args
    from swingctl.data import dataset

    if _worker_args != args:  # one backend per worker process, kept across its tasks
        if worker.state.get("backend") is not None:
            worker.state["backend"].close()
        worker.init(*args, None)
        _worker_args = args
    log = os.environ.get(PID_LOG_ENV)
    if log:
        with open(log, "a") as f:
            f.write(f"{chunk} {os.getpid()}\n")
    pause = float(os.environ.get(TRIAL_PAUSE_ENV, "0") or 0)
    if pause:
        tell = worker.state.get("tell")
        worker.state["tell"] = lambda n: time.sleep(pause)
    try:
        _, results = worker.run_chunk((chunk, trials))
    finally:
        if pause:
            worker.state["tell"] = tell
    root = Path(out)
    dataset.mark_migrated(root)  # the driver migrated the folder before any task
    dataset.write_shard(root, chunk, [r.row for r in results], shake_frames)
    return chunk, results


def results(
    address: str,
    args: WorkerArgs,
    out: Path,
    shake_frames: int,
    jobs: list[tuple[int, list[TrialSpec]]],
    on_trial: Callable[[int], None],
) -> Iterator[tuple[int, list[TrialResult]]]:
    """Each chunk's results as its task finishes (its shard already written by the task)."""
    ray = connect(address)
    task = ray.remote(num_cpus=1, max_retries=RETRIES, retry_exceptions=False)(run_chunk)
    pending = {
        task.remote(args, str(out.resolve()), shake_frames, c, ts): len(ts) for c, ts in jobs
    }
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            ref = done[0]
            n = pending.pop(ref)
            try:
                item = ray.get(ref)
            except ray.exceptions.RayTaskError as exc:
                cause = exc.cause if getattr(exc, "cause", None) is not None else exc
                raise UserError(f"a Ray task failed: {str(cause).splitlines()[-1]}") from None
            except ray.exceptions.RayError as exc:
                raise UserError(
                    f"a Ray chunk was lost after {RETRIES} retries: {str(exc).splitlines()[0]}"
                ) from None
            on_trial(n)
            yield item
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
