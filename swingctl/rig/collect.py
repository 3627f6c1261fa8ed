"""`swingctl collect`: every trial of a recipe into a dataset, in parallel, resumable.

Work is split into chunks of trials (one shard each). A chunk's shard is written atomically
when the chunk is done, so a run killed at any moment leaves complete shards only, and
`--resume` runs exactly the chunks that are missing: no trial lost or duplicated.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swingctl import __version__
from swingctl.common.errors import UserError
from swingctl.common.run_meta import git_commit, package_versions
from swingctl.config.recipe import Recipe
from swingctl.data import dataset
from swingctl.record.recording import Recorder
from swingctl.rig import worker
from swingctl.rig.factory import hardware_plan
from swingctl.rig.pipeline import TrialResult, TrialSpec, chunks, plan


@dataclass
class CollectRequest:
    recipe: Recipe
    out: Path
    workers: int = 1
    objects: list[str] | None = None
    resume: bool = False
    backend: str = "sim"
    keep_stages: bool = False  # send stage signals back for the recording
    record_poses: bool = False  # body poses for the 3D scene (recording level full)
    render_frames: bool = False  # tactile images (recording level full)
    ray: str | None = None  # a Ray cluster's address: each chunk a Ray task (swingctl.rig.cluster)


@dataclass
class CollectSummary:
    out: Path
    trials_planned: int
    trials_run: int
    trials_skipped: int  # already in the dataset (resume)
    outcomes: dict[str, int] = field(default_factory=dict)
    steps: int = 0
    wall_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return {
            "dataset": str(self.out),
            "trials_planned": self.trials_planned,
            "trials_run": self.trials_run,
            "trials_skipped": self.trials_skipped,
            "outcomes": self.outcomes,
            "steps": self.steps,
            "wall_s": round(self.wall_s, 3),
            "steps_per_s": round(self.steps / self.wall_s) if self.wall_s > 0 else 0,
        }


def selected_trials(recipe: Recipe, objects: list[str] | None) -> list[TrialSpec]:
    trials = plan(recipe)
    if objects:
        for o in objects:
            recipe.object(o)  # an unknown id: refused, with its close matches
        trials = [t for t in trials if t.object.object_id in objects]
    return trials


def _manifest(req: CollectRequest, trials: list[TrialSpec], status: str, **extra: Any) -> dict:
    return {
        "schema_version": dataset.SCHEMA_VERSION,
        "swingctl_version": __version__,
        "recipe": req.recipe.as_dict(),
        "recipe_name": req.recipe.name,
        "recipe_hash": req.recipe.digest(),
        "backend": req.backend,
        "sim_physics": _physics(req),
        # the engine and the learning stack the data was made with (a resume must match mujoco)
        "versions": {k: package_versions()[k] for k in ("mujoco", "numpy", "torch")},
        "git_commit": git_commit(),
        # the dataset's objects, in the recipe's order; the --objects selection (none: all)
        "objects": list(dict.fromkeys(t.object.object_id for t in trials)),
        "object_selection": req.objects or [],
        "trials_planned": len(trials),
        "shake_frames": req.recipe.shake.frames,
        "tilt_angles_deg": list(req.recipe.tilt.angles_deg),
        "status": status,
        **extra,
    }


def _physics(req: CollectRequest) -> int | None:
    if req.backend != "sim":
        return None
    from backends.sim.backend import PHYSICS_VERSION  # MuJoCo: only for the sim

    return PHYSICS_VERSION


def check_output(req: CollectRequest) -> set[int]:
    """Refuse an output folder that holds something else; return the chunks already done."""
    if req.ray is not None and req.backend == "hardware":
        raise UserError("--ray: the hardware backend drives one robot; collect on it locally")
    if req.ray is not None and req.workers > 1:
        raise UserError("--ray and --workers: the cluster's CPUs are the workers; pass one")
    if req.backend == "hardware" and req.workers > 1:
        raise UserError(
            f"--workers {req.workers}: the hardware backend drives one robot; collect on it "
            "with one worker"
        )
    if req.backend == "hardware":
        hardware_plan(req.recipe)  # a trial that would exceed a limit never starts
    out = req.out
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: exists and is not a folder")
    if not out.exists() or not any(out.iterdir()):
        if req.resume:
            raise UserError(f"{out}: nothing to resume (no dataset there)")
        return set()
    if not (out / dataset.MANIFEST).is_file():
        raise UserError(f"{out}: folder is not empty and holds no swingctl dataset")
    old = dataset.read_manifest(out)
    if not req.resume:
        raise UserError(f"{out}: holds a dataset already; pass --resume to continue it")
    # manifests before `object_selection` kept the selection in `objects`
    selection = old.get("object_selection", old.get("objects", []))
    if old.get("recipe_hash") != req.recipe.digest() or selection != (req.objects or []):
        raise UserError(
            f"{out}: holds a dataset of another recipe or object selection; not resuming"
        )
    if old.get("sim_physics") != _physics(req):
        raise UserError(
            f"{out}: holds a dataset of another simulation version "
            f"({old.get('sim_physics')} here, {_physics(req)} now); collect it into a new folder"
        )
    old_mujoco = (old.get("versions") or {}).get("mujoco")
    if req.backend == "sim" and old_mujoco is not None and old_mujoco != _mujoco():
        raise UserError(
            f"{out}: holds a dataset of another MuJoCo version ({old_mujoco} there, "
            f"{_mujoco()} installed); collect it into a new folder, or install "
            f"mujoco=={old_mujoco} (constraints.txt pins the measured one)"
        )
    return dataset.completed_chunks(out)


def _mujoco() -> str | None:
    return package_versions()["mujoco"]


def _results(
    req: CollectRequest,
    jobs: list[tuple[int, list[TrialSpec]]],
    on_trial: Callable[[int], None] = lambda n: None,
) -> Iterator[tuple[int, list[TrialResult]]]:
    """Each chunk's results as it is done; `on_trial(1)` as each trial is done, in the parent."""
    args: worker.WorkerArgs = (
        req.recipe.as_dict(),
        req.backend,
        req.keep_stages,
        req.record_poses,
        req.render_frames,
    )
    if req.ray is not None:
        from swingctl.rig import cluster

        yield from cluster.results(req.ray, args, req.out, req.recipe.shake.frames, jobs, on_trial)
        return
    if req.workers <= 1:
        worker.init(*args, on_trial)
        try:
            yield from map(worker.run_chunk, jobs)
        finally:
            worker.state["backend"].close()
        return
    # spawn, not fork: the parent holds Rerun's threads, which a fork would copy half-alive
    ctx = mp.get_context("spawn")
    done = ctx.SimpleQueue()

    def drain() -> None:
        while not done.empty():
            on_trial(done.get())

    with ctx.Pool(req.workers, initializer=worker.init, initargs=(*args, done)) as pool:
        results = pool.imap_unordered(worker.run_chunk, jobs)
        for _ in jobs:
            while True:  # wait for the next chunk, passing each finished trial on meanwhile
                try:
                    item = results.next(timeout=0.2)
                    break
                except mp.TimeoutError:
                    drain()
            drain()
            yield item


def _chunks(req: CollectRequest, trials: list[TrialSpec]) -> list[tuple[int, list[TrialSpec]]]:
    """The sim's chunks of up to CHUNK_TRIALS; on the robot one trial per shard (chunk id =
    trial id), so Ctrl-C keeps every finished trial of hours of robot time."""
    if req.backend == "hardware":
        return [(t.trial_id, [t]) for t in trials]
    return chunks(trials, req.recipe.trials_per_object)


def collect(
    req: CollectRequest,
    recorder: Recorder,
    on_trials: Callable[[int], None] = lambda n: None,
) -> CollectSummary:
    """Run every missing chunk, write its shard, log its trials; finish the manifest.

    `on_trials(n)`: n more trials are done (the ones a resume finds there, at once; then
    one call per trial as it finishes, whichever worker runs it: the bar's ETA is real)."""
    trials = selected_trials(req.recipe, req.objects)
    done = check_output(req)
    jobs = [(c, ts) for c, ts in _chunks(req, trials) if c not in done]
    skipped = len(trials) - sum(len(ts) for _, ts in jobs)
    if req.ray is not None:
        from swingctl.rig import cluster

        cluster.connect(req.ray)  # an unreachable cluster: refused before any file
    req.out.mkdir(parents=True, exist_ok=True)
    dataset.write_manifest(req.out, _manifest(req, trials, "incomplete"))
    t0 = time.perf_counter()
    run = steps_run = 0
    if skipped:
        on_trials(skipped)
    for chunk, results in _results(req, jobs, on_trials):
        if req.ray is None:  # a Ray task has written its shard on its node already
            dataset.write_shard(req.out, chunk, [r.row for r in results], req.recipe.shake.frames)
        for r in results:
            recorder.log_trial(r.row, r.stages)
        run += len(results)
        steps_run += sum(r.row["steps"] for r in results)
    wall = time.perf_counter() - t0
    table = dataset.read_table(req.out, columns=["outcome", "steps"]) if trials else None
    outcomes = dict(Counter(table.column("outcome").to_pylist())) if table is not None else {}
    steps = int(sum(table.column("steps").to_pylist())) if table is not None else 0
    written = table.num_rows if table is not None else 0
    status = "complete" if written == len(trials) else "incomplete"
    dataset.write_manifest(
        req.out,
        _manifest(
            req, trials, status, trials_written=written, outcomes=outcomes, total_steps=steps
        ),
    )
    return CollectSummary(req.out, len(trials), run, skipped, outcomes, steps_run, wall)


def checked_request(
    r: Recipe,
    out: Path,
    *,
    workers: int,
    objects: list[str] | None,
    resume: bool,
    backend: str,
    ray: str | None,
) -> tuple[CollectRequest, list[TrialSpec]]:
    """`swingctl collect`'s request and its trials, refused before anything runs: an unknown
    id in `objects`, or an `out` folder holding something else."""
    req = CollectRequest(
        recipe=r, out=out, workers=workers, objects=objects, resume=resume, backend=backend, ray=ray
    )
    trials = selected_trials(r, req.objects)  # validates --objects before anything runs
    check_output(req)  # refuses a folder holding something else before anything runs
    return req, trials


def connect_ray(req: CollectRequest) -> None:
    """Join the request's Ray cluster, if it names one: Ray missing or the cluster
    unreachable is refused here, before any file is written."""
    if req.ray is not None:
        from swingctl.rig import cluster

        cluster.connect(req.ray)
