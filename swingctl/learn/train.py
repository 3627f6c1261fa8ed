"""Training behind `swingctl train` and `reproduce`: the jobs, their pool, the ensemble.

The commands (`swingctl.commands.learn`) import this, and torch with it, only when one runs.
Run folders live at RUNS/<variant>-<split>/ (see `swingctl.learn.runs`). Only trials whose
object stayed in hand are learned from: a dropped object has no final angle.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError
from rich.progress import Progress

from stages.train import (
    Arrays,
    TrainSettings,
    angle_model,
    fit,
    predict_angles,
)
from stages.variants import ANGLE_VARIANTS, BASELINES, FRICTIONS, PROPERTIES, VARIANTS
from swingctl.common.errors import UserError
from swingctl.common.run_meta import now, write_meta
from swingctl.data.dataset import Dataset, load
from swingctl.data.splits import SPLITS, Split, make_split
from swingctl.learn import metrics
from swingctl.learn.runs import (
    TILT_SHAPE,
    check_target,
    dataset_info,
    identity,
    make_config,
    numerics_policy,
    read_config,
    save_run,
)
from swingctl.record.recording import Recorder

EpochCallback = Callable[[int, float, float], None]


# --- data -----------------------------------------------------------------------------------


def load_dataset(path: Path | str) -> Dataset:
    """The dataset's in-hand trials, checked for the tensor shapes the models need."""
    data = load(path, only_ok=True)
    if len(data) == 0:
        raise UserError(f"{path}: no trial kept the object in hand; nothing to learn from")
    if data.tilt.shape[1:] != tuple(TILT_SHAPE) or data.shake.shape[2:] != (12, 14, 2):
        raise UserError(
            f"{path}: tactile tensors of shape {data.tilt.shape[1:]} and "
            f"{data.shake.shape[1:]}, expected (3, 12, 14, 2) and (T, 12, 14, 2)"
        )
    return data


def to_arrays(data: Dataset) -> Arrays:
    friction = data["friction"]
    unknown = sorted(set(friction.tolist()) - set(FRICTIONS))
    if unknown:
        raise UserError(f"unknown friction classes {unknown}; known: {', '.join(FRICTIONS)}")
    return Arrays(
        tilt=data.tilt,
        shake=data.shake,
        width_mm=data["width_mm"].astype(np.float64),
        angle_deg=data["final_angle_deg"].astype(np.float64),
        friction=np.array([FRICTIONS.index(f) for f in friction.tolist()], dtype=np.int64),
        props=np.stack([data[p].astype(np.float64) for p in PROPERTIES], axis=1),
    )


def settings_for(
    data: Dataset,
    *,
    seed: int | None = None,
    epochs: int | None = None,
    base: TrainSettings | None = None,
) -> TrainSettings:
    """The recipe's [train] settings (or `base`), with command-line overrides."""
    raw = (
        base.model_dump() if base is not None else data.manifest.get("recipe", {}).get("train", {})
    )
    updates = {k: v for k, v in (("seed", seed), ("epochs", epochs)) if v is not None}
    try:
        return TrainSettings(**{**(raw or {}), **updates})
    except ValidationError as exc:
        where = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        raise UserError(f"bad train settings: {where}") from None


def check_variant(variant: str) -> None:
    if variant not in VARIANTS:
        raise UserError(f"unknown variant {variant!r}; choose one of: {', '.join(VARIANTS)}")


# --- training -------------------------------------------------------------------------------


def train_run(
    data: Dataset,
    variant: str,
    split: Split,
    settings: TrainSettings,
    run_dir: Path | None = None,
    *,
    force: bool = False,
    recorder: Recorder | None = None,
    on_epoch: EpochCallback | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Train one variant on one split; save it to `run_dir` if given. Returns a summary.

    `on_epoch(epoch, train_loss, val_loss)` may raise to stop (Optuna pruning).
    """
    started = now()
    check_variant(variant)
    recorder = recorder or Recorder("train")
    arrays = to_arrays(data)
    fingerprint = dataset_info(data)
    probe = {
        "variant": variant,
        "split": split.name,
        "dataset": fingerprint,
        "settings": settings.model_dump(mode="json"),
        "numerics": numerics_policy(),
    }
    if run_dir is not None:
        check_target(run_dir, probe, force)  # refuse before spending the time
    task = None
    if progress is not None:
        task = progress.add_task(f"train {variant}/{split.name}", total=settings.epochs)

    def epoch_done(epoch: int, train_loss: float, val_loss: float) -> None:
        recorder.set_time("epoch", sequence=epoch)
        recorder.scalar("train/loss", train_loss)
        recorder.scalar("val/loss", val_loss)
        if progress is not None and task is not None:
            progress.update(
                task,
                completed=epoch,
                description=f"train {variant}/{split.name} val {val_loss:.4f}",
            )
        if on_epoch is not None:
            on_epoch(epoch, train_loss, val_loss)

    result = fit(variant, arrays.take(split.train), arrays.take(split.val), settings, epoch_done)
    if progress is not None and task is not None:
        progress.update(task, completed=settings.epochs)
    summary: dict[str, Any] = {
        "variant": variant,
        "split": split.name,
        "trials": split.as_dict(),
        "epochs": len(result.history),
        "best_epoch": result.best_epoch,
        "train_loss": result.history[result.best_epoch - 1]["train_loss"],
        "val_loss": result.best_val_loss,
        "seconds": round(result.seconds, 2),
        "seed": settings.seed,
        "run": str(run_dir) if run_dir is not None else None,
    }
    if variant in ANGLE_VARIANTS:
        val = arrays.take(split.val)
        pred = predict_angles(angle_model(result.model), result.stats, val)
        summary["val_mae_deg"] = metrics.mae(pred, val.angle_deg)
    if run_dir is not None:
        config = make_config(variant, split.name, settings, data, result, split.as_dict())
        config["training"]["val_mae_deg"] = summary.get("val_mae_deg")
        save_run(run_dir, result.model, config, result.history)
        write_meta(run_dir, started, [recorder.path], variant=variant, split=split.name)
    return summary


def _cached(
    run_dir: Path, data: Dataset, variant: str, split: str, s: TrainSettings
) -> dict | None:
    """The summary of an identical run already on disk, or None."""
    try:
        old = read_config(run_dir)
    except UserError:
        return None
    probe = {
        "variant": variant,
        "split": split,
        "settings": s.model_dump(mode="json"),
        "dataset": dataset_info(data),
        "numerics": numerics_policy(),
    }
    if identity(old) != identity(probe):
        return None
    t = old.get("training", {})
    return {
        "variant": variant,
        "split": split,
        "trials": old.get("split_sizes"),
        "epochs": t.get("epochs"),
        "best_epoch": t.get("best_epoch"),
        "train_loss": None,
        "val_loss": t.get("best_val_loss"),
        "val_mae_deg": t.get("val_mae_deg"),
        "seconds": t.get("seconds"),
        "seed": s.seed,
        "run": str(run_dir),
        "cached": True,
    }


@dataclass(frozen=True)
class TrainJob:
    """One training run of `train_all` / `train_ensemble`, runnable in another process."""

    dataset_dir: str
    variant: str
    split: str
    settings: dict[str, Any]
    run_dir: str
    recording: str | None
    force: bool


_job_data: dict[str, Dataset] = {}


def _run_job(job: TrainJob, threads: int | None = None) -> dict[str, Any]:
    """Train one job (in this process or a pool worker; a worker loads the dataset once)."""
    if threads is not None:  # a pool worker: its share of the cores, whatever the load says
        from stages.train import set_default_threads

        set_default_threads(threads)
    data = _job_data.get(job.dataset_dir)
    if data is None:
        data = _job_data.setdefault(job.dataset_dir, load_dataset(job.dataset_dir))
    s = TrainSettings(**job.settings)
    split = make_split(data, job.split, s.val_fraction_for(job.split))
    path = Path(job.recording) if job.recording is not None else None
    with recorder(data, s, path) as rec:
        return train_run(
            data, job.variant, split, s, Path(job.run_dir), force=job.force, recorder=rec
        )


def _pool_init(device: str) -> None:
    from stages.train import set_default_device

    set_default_device(device)


def run_jobs(
    jobs: list[TrainJob],
    parallel: int,
    on_done: Callable[[int], None] = lambda i: None,
    run_one: Callable[[TrainJob], dict[str, Any]] | None = None,
) -> list[dict[str, Any]]:
    """Every job's summary, in the jobs' order. With `parallel` > 1 the runs go side by side in
    that many processes of `auto_threads(parallel)` threads each: the runs are independent,
    and on 2 cores two one-thread runs beat one two-thread run (whose threads wait for each
    other). `run_one`: the in-process runner (keeps the progress bar's per-epoch view)."""
    from stages.train import auto_threads, default_device

    if parallel <= 1 or len(jobs) <= 1:
        out = []
        for i, job in enumerate(jobs):
            out.append((run_one or _run_job)(job))
            on_done(i)
        return out
    import concurrent.futures as cf
    import multiprocessing as mp

    threads = auto_threads(parallel)
    results: dict[int, dict[str, Any]] = {}
    # spawn, not fork: the parent holds torch's and Rerun's threads
    with cf.ProcessPoolExecutor(
        min(parallel, len(jobs)),
        mp_context=mp.get_context("spawn"),
        initializer=_pool_init,
        initargs=(default_device(),),
    ) as pool:
        futures = {pool.submit(_run_job, job, threads): i for i, job in enumerate(jobs)}
        for fut in cf.as_completed(futures):
            i = futures[fut]
            results[i] = fut.result()  # a run's UserError reaches the command as itself
            on_done(i)
    return [results[i] for i in range(len(jobs))]


def train_all(
    dataset_dir: Path | str,
    runs_dir: Path | str,
    variants: Iterable[str] = (*ANGLE_VARIANTS, "end-to-end"),
    splits: Iterable[str] = SPLITS,
    settings: TrainSettings | None = None,
    progress: Progress | None = None,
    *,
    recordings_dir: Path | None = None,
    force: bool = False,
    reuse: bool = True,
    parallel: int = 1,
) -> list[dict[str, Any]]:
    """Train every variant on every split into RUNS/<variant>-<split>/.

    `settings` defaults to the recipe's [train]. A run folder that already holds the identical
    run (same variant, split, settings and dataset) is kept when `reuse`; `random` has nothing
    to train and is skipped. Recordings go to `recordings_dir`/train-<variant>-<split>.rrd.
    `parallel`: runs side by side in that many processes (see `run_jobs`).
    """
    data = load_dataset(dataset_dir)
    settings = settings or settings_for(data)
    todo = [v for v in variants if v not in BASELINES]
    for v in todo:
        check_variant(v)
    splits = list(splits)
    overall = progress.add_task("train all", total=len(todo) * len(splits)) if progress else None
    summaries: list[dict[str, Any] | None] = []
    jobs: list[TrainJob] = []
    where: list[int] = []
    for split_name in splits:
        for variant in todo:
            run_dir = Path(runs_dir) / f"{variant}-{split_name}"
            summary = _cached(run_dir, data, variant, split_name, settings) if reuse else None
            summaries.append(summary)
            if summary is not None:
                if progress is not None and overall is not None:
                    progress.advance(overall)
                continue
            path = None
            if recordings_dir is not None:
                path = str(Path(recordings_dir) / f"train-{variant}-{split_name}.rrd")
            where.append(len(summaries) - 1)
            jobs.append(
                TrainJob(
                    str(dataset_dir),
                    variant,
                    split_name,
                    settings.model_dump(mode="json"),
                    str(run_dir),
                    path,
                    force,
                )
            )
    _job_data[str(dataset_dir)] = data  # the in-process runs reuse what is loaded

    def one(job: TrainJob) -> dict[str, Any]:
        split = make_split(data, job.split, settings.val_fraction_for(job.split))
        path = Path(job.recording) if job.recording is not None else None
        with recorder(data, settings, path) as rec:
            return train_run(
                data,
                job.variant,
                split,
                settings,
                Path(job.run_dir),
                force=force,
                recorder=rec,
                progress=progress,
            )

    def done(_: int) -> None:
        if progress is not None and overall is not None:
            progress.advance(overall)

    try:
        for i, summary in zip(where, run_jobs(jobs, parallel, done, one), strict=True):
            summaries[i] = summary
    finally:
        _job_data.pop(str(dataset_dir), None)
    return [s for s in summaries if s is not None]


def seeds_dir(runs_dir: Path | str, variant: str, split: str = "unseen") -> Path:
    """RUNS/<variant>-<split>-ensemble/: that run's K training seeds, as seed-<k>/ each."""
    return Path(runs_dir) / f"{variant}-{split}-ensemble"


ENSEMBLE_DIR = seeds_dir("", "combined").name  # deploy's confident strategy reads this one


def training_seeds(first: int, n: int) -> list[int]:
    """The seeds of an experiment's K training runs of one variant: the recipe's, then the
    next ones, so that another recipe seed draws other runs, not the same ones again."""
    return [first + k for k in range(n)]


def train_ensemble(
    dataset_dir: Path | str,
    out_dir: Path | str,
    variant: str = "combined",
    split: str = "unseen",
    seeds: Sequence[int] = (0, 1, 2, 3, 4),
    settings: TrainSettings | None = None,
    progress: Progress | None = None,
    *,
    force: bool = False,
    reuse_from: Path | None = None,
    parallel: int = 1,
) -> list[dict[str, Any]]:
    """K training seeds of one variant into OUT/seed-<k>/ (load with `load_ensemble(OUT)`).

    The split and its validation carve stay the recipe's; only the weights' seed changes.
    A seed whose identical run is already in `reuse_from` (reproduce: the recipe's own run)
    is copied from there instead of trained again. `parallel`: the seeds left to train go
    side by side in that many processes (see `run_jobs`).
    """
    members = [_Member(variant, Path(out_dir), tuple(seeds), reuse_from)]
    return _train_members(dataset_dir, split, members, settings, progress, force, parallel)[0]


def train_seeds(
    dataset_dir: Path | str,
    runs_dir: Path | str,
    seeds: Mapping[str, Sequence[int]],
    split: str = "unseen",
    settings: TrainSettings | None = None,
    progress: Progress | None = None,
    *,
    parallel: int = 1,
) -> dict[str, list[dict[str, Any]]]:
    """Every variant's training seeds into `seeds_dir(RUNS, variant, split)`, all in one pool
    (two variants' last seeds train side by side); the recipe's own run, RUNS/<variant>-<split>,
    is copied in rather than trained again. A member of another seed is removed: the
    evaluation reads every member, and a stale one would mix another experiment into it."""
    members = [
        _Member(v, seeds_dir(runs_dir, v, split), tuple(k), Path(runs_dir) / f"{v}-{split}")
        for v, k in seeds.items()
    ]
    for m in members:
        keep = {f"seed-{k}" for k in m.seeds}
        for old in m.out_dir.glob("seed-*") if m.out_dir.is_dir() else []:
            if old.name not in keep:
                shutil.rmtree(old)
    done = _train_members(dataset_dir, split, members, settings, progress, False, parallel)
    return {m.variant: d for m, d in zip(members, done, strict=True)}


@dataclass(frozen=True)
class _Member:
    """One variant's seeds: where they go, and the run folder an identical one may come from."""

    variant: str
    out_dir: Path
    seeds: tuple[int, ...]
    reuse_from: Path | None


def _train_members(
    dataset_dir: Path | str,
    split: str,
    members: list[_Member],
    settings: TrainSettings | None,
    progress: Progress | None,
    force: bool,
    parallel: int,
) -> list[list[dict[str, Any]]]:
    """Train (or reuse, or copy in) every member's seeds; the summaries, member by member."""
    data = load_dataset(dataset_dir)
    base = settings or settings_for(data)
    sp = make_split(data, split, base.val_fraction_for(split))
    out: list[list[dict[str, Any] | None]] = []
    jobs: list[TrainJob] = []
    where: list[tuple[int, int]] = []
    for i, m in enumerate(members):
        out.append([])
        for seed in m.seeds:
            s = base.model_copy(update={"seed": int(seed)})
            run_dir = m.out_dir / f"seed-{seed}"
            summary = _cached(run_dir, data, m.variant, split, s)
            source = m.reuse_from
            if summary is None and source and _cached(source, data, m.variant, split, s):
                shutil.rmtree(run_dir, ignore_errors=True)
                shutil.copytree(source, run_dir)
                summary = _cached(run_dir, data, m.variant, split, s)
            out[i].append(summary)
            if summary is None:
                where.append((i, len(out[i]) - 1))
                settings_json = s.model_dump(mode="json")
                jobs.append(
                    TrainJob(
                        str(dataset_dir), m.variant, split, settings_json, str(run_dir), None, force
                    )
                )

    def one(job: TrainJob) -> dict[str, Any]:
        s = TrainSettings(**job.settings)
        return train_run(
            data, job.variant, sp, s, Path(job.run_dir), force=force, progress=progress
        )

    for (i, j), summary in zip(where, run_jobs(jobs, parallel, run_one=one), strict=True):
        out[i][j] = summary
    return [[s for s in member if s is not None] for member in out]


def recorder(data: Dataset, settings: TrainSettings, path: Path | None) -> Recorder:
    recipe = data.manifest.get("recipe", {})
    return Recorder(
        "train",
        path=path,
        recipe_name=str(recipe.get("name", "")),
        recipe_text=json.dumps(recipe, indent=2, default=str),
        seed=settings.seed,
    )


# --- evaluation -----------------------------------------------------------------------------
