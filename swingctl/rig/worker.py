"""One collect worker: the backend it builds once, and the chunks of trials it runs on it.

The same code runs in-process (`--workers 1`), in a spawned pool process and in a Ray task
(`swingctl.rig.cluster`); it knows neither the pool nor Ray, so neither knows the other.
"""

from __future__ import annotations

from typing import Any

import threadpoolctl

from swingctl.config.recipe import from_dict
from swingctl.rig.factory import make_backend
from swingctl.rig.pipeline import TrialResult, TrialSpec, run_trial

state: dict[str, Any] = {}  # this process's recipe, backend, keep (the stages), tell
# what each worker's backend is made from: recipe (as a dict), backend, keep_stages, poses, frames
WorkerArgs = tuple[dict, str, bool, bool, bool]


def init(
    recipe: dict,
    backend: str,
    keep_stages: bool,
    poses: bool = False,
    frames: bool = False,
    done: Any = None,
) -> None:
    """`done`: told of every finished trial (a callable in-process, a queue in a worker)."""
    r = from_dict(recipe)
    robot = make_backend(r, backend, record_poses=poses, render_frames=frames)
    tell = done.put if hasattr(done, "put") else done
    state.update(recipe=r, backend=robot, keep=keep_stages, tell=tell)


def run_chunk(job: tuple[int, list[TrialSpec]]) -> tuple[int, list[TrialResult]]:
    chunk, trials = job
    out = []
    # One BLAS thread: each worker is one process for one core, and the marker model's matrix
    # products, threaded on top, would oversubscribe the cores (one in-process worker with
    # threaded BLAS ran at 15k steps/s, with one BLAS thread at 24k).
    with threadpoolctl.threadpool_limits(1):
        for t in trials:
            res = run_trial(state["backend"], state["recipe"], t)
            if not state["keep"]:
                res.stages = {}
            out.append(res)
            if state.get("tell") is not None:
                state["tell"](1)  # per trial: the progress bar's rate and ETA are real
    return chunk, out
