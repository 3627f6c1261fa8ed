"""Training and evaluation behind `swingctl train`, `eval` and `reproduce` (the commands live in
`swingctl.commands.learn`, which imports this, and torch with it, only when one runs).

Run folders live at RUNS/<variant>-<split>/ (see `swingctl.learn.runs`). Only trials whose
object stayed in hand are learned from and evaluated: a dropped object has no final angle.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from pydantic import ValidationError
from rich.progress import Progress

from stages.train import (
    Arrays,
    Stats,
    TrainSettings,
    angle_model,
    fit,
    fit_head,
    predict_angles,
    predict_head,
    predict_properties,
    to_tensors,
)
from stages.train import embed as embed_tensors
from stages.variants import ANGLE_VARIANTS, BASELINES, FRICTIONS, PROPERTIES, VARIANTS
from swingctl.common.errors import UserError
from swingctl.common.run_meta import now, write_meta
from swingctl.data.dataset import Dataset, atomic_write_bytes, load
from swingctl.data.splits import SPLITS, Split, make_split
from swingctl.learn import intervals, metrics, report
from swingctl.learn import runs as checkpoint
from swingctl.record.recording import Recorder, log_embeddings

EpochCallback = Callable[[int, float, float], None]
EMBEDDING_VARIANTS = ("tilt", "shake", "combined")  # what Table II disentangles
ENSEMBLE_DIR = "combined-unseen-ensemble"  # RUNS/<this>/seed-<k>: K training seeds


# --- data -----------------------------------------------------------------------------------


def load_dataset(path: Path | str) -> Dataset:
    """The dataset's in-hand trials, checked for the tensor shapes the models need."""
    data = load(path, only_ok=True)
    if len(data) == 0:
        raise UserError(f"{path}: no trial kept the object in hand; nothing to learn from")
    if data.tilt.shape[1:] != tuple(checkpoint.TILT_SHAPE) or data.shake.shape[2:] != (12, 14, 2):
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
    fingerprint = checkpoint.dataset_info(data)
    probe = {
        "variant": variant,
        "split": split.name,
        "dataset": fingerprint,
        "settings": settings.model_dump(mode="json"),
    }
    if run_dir is not None:
        checkpoint.check_target(run_dir, probe, force)  # refuse before spending the time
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
        config = checkpoint.make_config(
            variant, split.name, settings, data, result, split.as_dict()
        )
        config["training"]["val_mae_deg"] = summary.get("val_mae_deg")
        checkpoint.save_run(run_dir, result.model, config, result.history)
        write_meta(run_dir, started, [recorder.path], variant=variant, split=split.name)
    return summary


def _cached(
    run_dir: Path, data: Dataset, variant: str, split: str, s: TrainSettings
) -> dict | None:
    """The summary of an identical run already on disk, or None."""
    try:
        old = checkpoint.read_config(run_dir)
    except UserError:
        return None
    probe = {
        "variant": variant,
        "split": split,
        "settings": s.model_dump(mode="json"),
        "dataset": checkpoint.dataset_info(data),
    }
    if checkpoint.identity(old) != checkpoint.identity(probe):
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
    A seed whose identical run is already in `reuse_from` (reproduce: the recipe's own
    combined-unseen run) is copied from there instead of trained again. `parallel`: the
    seeds left to train go side by side in that many processes (see `run_jobs`).
    """
    data = load_dataset(dataset_dir)
    base = settings or settings_for(data)
    sp = make_split(data, split, base.val_fraction_for(split))
    out: list[dict[str, Any] | None] = []
    jobs: list[TrainJob] = []
    where: list[int] = []
    for seed in seeds:
        s = base.model_copy(update={"seed": int(seed)})
        run_dir = Path(out_dir) / f"seed-{seed}"
        summary = _cached(run_dir, data, variant, split, s)
        source = Path(reuse_from) if reuse_from is not None else None
        same = source is not None and _cached(source, data, variant, split, s)
        if summary is None and source is not None and same:
            import shutil

            shutil.rmtree(run_dir, ignore_errors=True)
            shutil.copytree(source, run_dir)
            summary = _cached(run_dir, data, variant, split, s)
        out.append(summary)
        if summary is None:
            where.append(len(out) - 1)
            settings_json = s.model_dump(mode="json")
            jobs.append(
                TrainJob(str(dataset_dir), variant, split, settings_json, str(run_dir), None, force)
            )

    def one(job: TrainJob) -> dict[str, Any]:
        s = TrainSettings(**job.settings)
        return train_run(data, variant, sp, s, Path(job.run_dir), force=force, progress=progress)

    for i, summary in zip(where, run_jobs(jobs, parallel, run_one=one), strict=True):
        out[i] = summary
    return [s for s in out if s is not None]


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


def _find_runs(runs_dir: Path, frames: int) -> dict[tuple[str, str], tuple[Any, dict, Path]]:
    if not runs_dir.is_dir():
        raise UserError(f"{runs_dir}: no such runs folder")
    runs: dict[tuple[str, str], tuple[Any, dict, Path]] = {}
    for d in sorted(p for p in runs_dir.iterdir() if (p / checkpoint.CONFIG).is_file()):
        model, config = checkpoint.load_run(d, shake_frames=frames)
        key = (config["variant"], config["split"])
        if key in runs:
            raise UserError(f"{runs[key][2]} and {d} both hold {key[0]}/{key[1]}; keep one")
        runs[key] = (model, config, d)
    if not runs:
        raise UserError(f"{runs_dir}: no run folders (RUNS/<variant>-<split>/config.json)")
    return runs


def _table2_trials(
    pred_props: np.ndarray, pred_fric: np.ndarray, test: Arrays, lo: np.ndarray, hi: np.ndarray
) -> dict[str, np.ndarray]:
    """Table II per test trial: friction right (1) or wrong (0), each property's 0-1 error;
    a row of the table is their mean, and its interval resamples them by object."""
    return {
        "friction_acc": (np.asarray(pred_fric) == test.friction).astype(np.float64),
        **metrics.property_trial_errors(pred_props, test.props, lo, hi),
    }


def evaluate(
    dataset_dir: Path | str,
    runs_dir: Path | str,
    report_dir: Path | str,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Evaluate every run under RUNS on its split's test trials; write the report folder.

    Returns the report as JSON-ready data (also written to REPORT/report.json).
    """
    started = now()
    data = load_dataset(dataset_dir)
    runs = _find_runs(Path(runs_dir), int(data.shake.shape[1]))
    fp = checkpoint.dataset_fingerprint(data)
    for _model, config, d in runs.values():
        if config["dataset"].get("fingerprint") != fp:
            raise UserError(
                f"{d} was trained on another dataset (or another version of it); "
                "retrain it on this one"
            )
    out = Path(report_dir)
    out.mkdir(parents=True, exist_ok=True)
    splits = [s for s in SPLITS if any(k[1] == s for k in runs)]
    task = progress.add_task("evaluate", total=len(runs) + len(splits) + 1) if progress else None

    def tick() -> None:
        if progress is not None and task is not None:
            progress.advance(task)

    res = report.Results()
    members = Path(runs_dir) / ENSEMBLE_DIR
    seeds = _seed_errors(data, members) if "unseen" in splits and members.is_dir() else {}
    res.seed_mae = {k: float(v.mean()) for k, v in seeds.items()}
    rows: list[dict[str, Any]] = []
    figure = None
    for split_name in splits:
        mine = {v: (m, c) for (v, s), (m, c, _) in runs.items() if s == split_name}
        split_rows, split_figure = _evaluate_split(
            data, split_name, mine, res, out, tick, seeds if split_name == "unseen" else {}
        )
        rows += split_rows
        figure = figure or split_figure
        tick()
    if figure is None:
        res.notes.append("Fig. 6 needs a combined run on the unseen split; none was found.")
    res.scale = _scale(data, runs)
    res.notes.append(
        "random: uniform over the training angle range (Table I) or over each "
        "property's range and the friction classes (Table II), seeded by the recipe."
    )
    _write_predictions(out / "predictions.parquet", rows)
    payload = report.write_report(res, out, figure)
    write_meta(out, started, runs=str(runs_dir), dataset=str(dataset_dir))
    tick()
    return payload


def _scale(data: Dataset, runs: dict[tuple[str, str], tuple[Any, dict, Path]]) -> dict[str, Any]:
    """How big the experiment was: what says whether it can test the paper's claims."""
    scale: dict[str, Any] = {
        "trials_per_object": data.manifest.get("recipe", {}).get("trials_per_object"),
    }
    combined = runs.get(("combined", "unseen"))
    if combined is not None:
        config = combined[1]
        scale["combined_unseen_epochs"] = config["training"]["epochs"]
        scale["combined_unseen_best_epoch"] = config["training"]["best_epoch"]
        scale["combined_unseen_max_epochs"] = config["settings"]["epochs"]
    return scale


def _evaluate_split(
    data: Dataset,
    split_name: str,
    runs: dict[str, tuple[Any, dict]],
    res: report.Results,
    out: Path,
    tick: Callable[[], None],
    combined_seeds: dict[str, np.ndarray],
) -> tuple[list[dict[str, Any]], str | None]:
    """Fill `res` for one split; return its prediction rows and Fig. 6's file, if drawn.
    `combined_seeds`: the ensemble's per-trial errors by training seed (for the intervals)."""
    arrays = to_arrays(data)
    seed = int(data.manifest.get("recipe", {}).get("seed", 0))
    lo, hi = arrays.props.min(0), arrays.props.max(0)  # the paper's 0-1 scale: whole dataset
    any_settings = TrainSettings(**next(iter(runs.values()))[1]["settings"])
    split = make_split(data, split_name, any_settings.val_fraction_for(split_name))
    # The disentangle heads learn from all training trials: they have no early stopping.
    train = arrays.take(np.union1d(split.train, split.val))
    test = arrays.take(split.test)
    res.split_sizes[split_name] = {
        "train": len(split.train),
        "val": len(split.val),
        "test": len(split.test),
        "test_objects": len(set(data["object_id"][split.test])),
        "train_objects": len(set(data["object_id"][np.union1d(split.train, split.val)])),
    }
    if split_name == "unseen":  # on the training objects only, like everything that explains
        known = np.setdiff1d(np.arange(len(data)), split.test)
        res.diagnostics["trial_state_share"] = metrics.state_share(
            data["object_id"][known],
            data["width_mm"][known],
            data["final_angle_deg"][known],
            np.stack([data[c][known] for c in ("grasp_offset_mm", "contact_mu")], axis=1),
        )
        slopes = metrics.com_slopes(
            data["friction"][known],
            data["width_mm"][known],
            data["mass_kg"][known],
            data["com_m"][known],
            data["final_angle_deg"][known],
        )
        res.diagnostics.update({f"com_slope_{k}": v for k, v in slopes.items()})
        moments = metrics.tilt_moments(data.tilt[known])
        for prop in ("mass_kg", "com_m"):
            res.diagnostics[f"tilt_linear_{prop}"] = metrics.leave_one_object_out(
                moments, data[prop][known], data["object_id"][known]
            )
    t1, t2 = res.table1.setdefault(split_name, {}), res.table2.setdefault(split_name, {})
    objects = data["object_id"][split.test]
    preds = {
        "random": metrics.random_angles(len(test), train.angle_deg, seed),
        "noise-floor": metrics.noise_floor(
            data["object_id"], arrays.width_mm, arrays.angle_deg, split.test
        )[1],
    }
    trials2 = {
        "random": _table2_trials(
            *metrics.random_properties(test.props, lo, hi, len(FRICTIONS), seed), test, lo, hi
        )
    }
    figure = None
    for variant, (model, config) in runs.items():
        stats = Stats.from_dict(config["stats"])
        if variant in ANGLE_VARIANTS:
            preds[variant] = predict_angles(model, stats, test)
        else:
            trials2[variant] = _table2_trials(*predict_properties(model, stats, test), test, lo, hi)
        if variant in EMBEDDING_VARIANTS:
            trials2[variant] = _disentangle(model, stats, config, train, test, lo, hi)
        if variant == "combined" and split_name == "unseen":
            figure = _figure(model, stats, test, objects, out)
        tick()
    t2.update({v: {c: float(x.mean()) for c, x in cols.items()} for v, cols in trials2.items()})
    errors = {name: np.abs(p - test.angle_deg) for name, p in preds.items()}
    if "combined" in runs and combined_seeds:
        errors["combined"] = _with_seeds(errors["combined"], runs["combined"][1], combined_seeds)
    _resample(res, split_name, objects, errors, trials2)
    rows = []
    for name, p in preds.items():
        t1[name] = metrics.mae(p, test.angle_deg)
        rows += [
            {
                "trial_id": int(data["trial_id"][split.test[i]]),
                "object_id": str(objects[i]),
                "variant": name,
                "split": split_name,
                "width_mm": float(test.width_mm[i]),
                "final_angle_deg": float(test.angle_deg[i]),
                "predicted_angle_deg": float(p[i]),
            }
            for i in range(len(test))
        ]
    return rows, figure


def _with_seeds(
    errors: np.ndarray, config: dict[str, Any], seeds: dict[str, np.ndarray]
) -> np.ndarray:
    """(K, N): the recipe's run's per-trial errors, then every other training seed's."""
    own = str(config["settings"]["seed"])
    return np.stack([errors] + [e for k, e in seeds.items() if k != own])


def _resample(
    res: report.Results,
    split_name: str,
    objects: np.ndarray,
    errors: dict[str, np.ndarray],
    trials2: dict[str, dict[str, np.ndarray]],
) -> None:
    """Table I's and II's statistics over bootstrap resamples of the split's test objects, the
    same resamples for every variant (paired); a (K, N) error matrix also resamples its K
    training seeds. The splits draw independently of each other (`stream`)."""
    codes, n_objects = intervals.object_codes(objects)
    draws = intervals.draw(n_objects, stream=SPLITS.index(split_name))
    res.resamples[split_name] = {
        name: intervals.resampled_means(e, codes, draws) for name, e in errors.items()
    }
    res.table2_resamples[split_name] = {
        model: {col: intervals.resampled_means(x, codes, draws) for col, x in cols.items()}
        for model, cols in trials2.items()
    }
    res.training_seeds.update(
        {f"{split_name}/{name}": int(np.atleast_2d(e).shape[0]) for name, e in errors.items()}
    )


def _seed_errors(data: Dataset, members: Path) -> dict[str, np.ndarray]:
    """Unseen test trials' absolute errors of every training seed of the ensemble: how much
    Table I's one seed could have read otherwise."""
    arrays = to_arrays(data)
    frames = int(data.shake.shape[1])
    runs = checkpoint.load_ensemble(
        members, variant="combined", split="unseen", shake_frames=frames
    )
    if runs[0][1]["dataset"].get("fingerprint") != checkpoint.dataset_fingerprint(data):
        raise UserError(f"{members} was trained on another dataset; retrain it on this one")
    settings = TrainSettings(**runs[0][1]["settings"])
    test = arrays.take(make_split(data, "unseen", settings.val_fraction_for("unseen")).test)
    return {
        str(config["settings"]["seed"]): np.abs(
            predict_angles(angle_model(model), Stats.from_dict(config["stats"]), test)
            - test.angle_deg
        )
        for model, config in runs
    }


def _disentangle(
    model: Any,
    stats: Stats,
    config: dict,
    train: Arrays,
    test: Arrays,
    lo: np.ndarray,
    hi: np.ndarray,
) -> dict[str, np.ndarray]:
    """Table II: the three-layer MLP on the frozen embedding, trained on the split's train
    (per test trial, as `_table2_trials`)."""
    settings = TrainSettings(**config["settings"])
    variant = config["variant"]
    e_train = embed_tensors(model, to_tensors(train, stats, variant))
    e_test = embed_tensors(model, to_tensors(test, stats, variant))
    head = fit_head(e_train, train.friction, train.props, settings)
    return _table2_trials(*predict_head(head, e_test), test, lo, hi)


def _predicted_curves(
    model: Any, stats: Stats, emb: np.ndarray, objects: np.ndarray, widths_mm: np.ndarray
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per object: the predicted final angle over the width range, the mean of the curves that
    each of its explorations (test trials) gives: what the model expects of that object."""
    import torch

    grid = np.linspace(float(widths_mm.min()), float(widths_mm.max()), 60)
    w = torch.from_numpy(((grid - stats.width_mean) / stats.width_std).astype(np.float32))
    out = {}
    model.eval()
    with torch.no_grad():
        for name in sorted(set(objects.tolist())):
            e = torch.from_numpy(np.asarray(emb[objects == name], dtype=np.float32))
            per_trial = [
                model.predict(e_i.expand(len(w), -1), w[:, None]).numpy().reshape(-1) for e_i in e
            ]
            pred = np.mean(per_trial, axis=0) * stats.angle_std + stats.angle_mean
            out[str(name)] = (grid, pred.astype(np.float64))
    return out


def _figure(model: Any, stats: Stats, test: Arrays, objects: np.ndarray, out: Path) -> str:
    emb = embed_tensors(model, to_tensors(test, stats, "combined"))
    scores, explained = metrics.pca(emb, 2)
    curves = _predicted_curves(model, stats, emb, objects, test.width_mm)
    report.figure6(
        out / "fig6.png", scores, objects, test.width_mm, test.angle_deg, explained, curves
    )
    log_embeddings(out / "fig6.rrd", emb, objects, scores)  # the same points, in Rerun
    return "fig6.png"


def _write_predictions(path: Path, rows: list[dict[str, Any]]) -> None:
    cols = [
        "trial_id",
        "object_id",
        "variant",
        "split",
        "width_mm",
        "final_angle_deg",
        "predicted_angle_deg",
    ]
    table = pa.table({c: [r[c] for r in rows] for c in cols})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    atomic_write_bytes(path, sink.getvalue().to_pybytes())
