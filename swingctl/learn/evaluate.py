"""Evaluation behind `swingctl eval` and `reproduce`: Tables I and II, Fig. 6, the findings.

It reads a dataset and the run folders that `swingctl.learn.train` wrote (RUNS/<variant>-<split>/,
see `swingctl.learn.runs`); only trials whose object stayed in hand are evaluated.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from rich.progress import Progress

from stages.train import (
    Arrays,
    Stats,
    TrainSettings,
    fit_head,
    predict_angles,
    predict_head,
    predict_properties,
    to_tensors,
)
from stages.train import embed as embed_tensors
from stages.variants import ANGLE_VARIANTS, FRICTIONS
from swingctl.common.errors import UserError
from swingctl.common.run_meta import now, write_meta
from swingctl.data.dataset import Dataset, atomic_write_bytes
from swingctl.data.splits import SPLITS, make_split
from swingctl.learn import intervals, metrics, report
from swingctl.learn.runs import CONFIG, dataset_fingerprint, load_ensemble, load_run
from swingctl.learn.train import load_dataset, seeds_dir, to_arrays
from swingctl.record.recording import log_embeddings

EMBEDDING_VARIANTS = ("tilt", "shake", "combined")  # what Table II disentangles


def _find_runs(runs_dir: Path, frames: int) -> dict[tuple[str, str], tuple[Any, dict, Path]]:
    if not runs_dir.is_dir():
        raise UserError(f"{runs_dir}: no such runs folder")
    runs: dict[tuple[str, str], tuple[Any, dict, Path]] = {}
    for d in sorted(p for p in runs_dir.iterdir() if (p / CONFIG).is_file()):
        model, config = load_run(d, shake_frames=frames)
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
    fp = dataset_fingerprint(data)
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
    members = _seed_members(data, Path(runs_dir), runs, res.notes)
    rows: list[dict[str, Any]] = []
    figure = None
    for split_name in splits:
        mine = {v: (m, c) for (v, s), (m, c, _) in runs.items() if s == split_name}
        others = {v: m for (v, s), m in members.items() if s == split_name}
        split_rows, split_figure = _evaluate_split(data, split_name, mine, others, res, out, tick)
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
    other_seeds: dict[str, list[tuple[Any, dict]]],
    res: report.Results,
    out: Path,
    tick: Callable[[], None],
) -> tuple[list[dict[str, Any]], str | None]:
    """Fill `res` for one split; return its prediction rows and Fig. 6's file, if drawn.
    `other_seeds`: per variant, its runs of other training seeds: Table I's point is the error
    of their ensemble (the mean of the seeds' predictions), Table II's the mean over the seeds,
    and their intervals resample the seeds (Fig. 6 is the recipe's run's). The rows hold every
    seed's predictions (seed: the run's training seed; None for the baselines), the seeds in
    ascending order, as the prediction matrix's rows are."""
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
    angles: dict[str, np.ndarray] = {}  # (K, N) predictions per learned variant: a row a seed
    seed_preds: dict[str, list[tuple[int, np.ndarray]]] = {}  # per variant: (seed, angles)
    for variant, (model, config) in runs.items():
        seeds = sorted(
            [(model, config), *other_seeds.get(variant, [])],
            key=lambda mc: int(mc[1]["settings"]["seed"]),
        )
        outputs = [_outputs(variant, m, c, train, test, lo, hi) for m, c in seeds]
        if outputs[0][0] is not None:
            pairs = zip(seeds, outputs, strict=True)
            seed_preds[variant] = [
                (int(c["settings"]["seed"]), a) for (_, c), (a, _) in pairs if a is not None
            ]
            angles[variant] = np.stack([a for _, a in seed_preds[variant]])
            res.seed_mae[f"{split_name}/{variant}"] = {
                str(c["settings"]["seed"]): float(np.abs(a - test.angle_deg).mean())
                for (_, c), a in zip(seeds, angles[variant], strict=True)
            }
            res.seed_val_mae[f"{split_name}/{variant}"] = {
                str(c["settings"]["seed"]): c["training"]["val_mae_deg"]
                for _, c in seeds
                if c["training"].get("val_mae_deg") is not None
            }
        per_seed = [t for _, t in outputs if t is not None]
        if per_seed:
            trials2[variant] = {c: np.stack([t[c] for t in per_seed]) for c in per_seed[0]}
        if variant == "combined" and split_name == "unseen":
            figure = _figure(model, Stats.from_dict(config["stats"]), test, objects, out)
        tick()
    t2.update({v: {c: float(x.mean()) for c, x in cols.items()} for v, cols in trials2.items()})
    for name, p in preds.items():
        angles.setdefault(name, p[None])
    _resample(res, split_name, objects, angles, test.angle_deg, trials2)
    rows = []
    every: dict[str, list[tuple[int | None, np.ndarray]]] = {
        name: [(None, p)] for name, p in preds.items()
    }
    for name in [*preds, *(v for v in angles if v not in preds)]:  # the baselines first
        t1[name] = float(intervals.ensemble_errors(angles[name], test.angle_deg).mean())
        for seed_of_run, p in seed_preds.get(name) or every[name]:
            rows += [
                {
                    "trial_id": int(data["trial_id"][split.test[i]]),
                    "object_id": str(objects[i]),
                    "variant": name,
                    "split": split_name,
                    "seed": seed_of_run,
                    "width_mm": float(test.width_mm[i]),
                    "final_angle_deg": float(test.angle_deg[i]),
                    "predicted_angle_deg": float(p[i]),
                }
                for i in range(len(test))
            ]
    return rows, figure


def _resample(
    res: report.Results,
    split_name: str,
    objects: np.ndarray,
    angles: dict[str, np.ndarray],
    truth: np.ndarray,
    trials2: dict[str, dict[str, np.ndarray]],
) -> None:
    """Table I's and II's statistics over bootstrap resamples of the split's test objects, the
    same resamples for every variant (paired); a variant's K seeds' predictions (K, N) are
    also drawn with replacement and scored as their ensemble. The splits draw independently
    of each other (`stream`)."""
    codes, n_objects = intervals.object_codes(objects)
    draws = intervals.draw(n_objects, stream=SPLITS.index(split_name))
    res.resamples[split_name] = {
        name: intervals.resampled_ensemble_means(a, truth, codes, draws)
        for name, a in angles.items()
    }
    res.table2_resamples[split_name] = {
        model: {col: intervals.resampled_means(x, codes, draws) for col, x in cols.items()}
        for model, cols in trials2.items()
    }
    res.training_seeds.update(
        {f"{split_name}/{name}": int(np.atleast_2d(a).shape[0]) for name, a in angles.items()}
    )


def _seed_members(
    data: Dataset,
    runs_dir: Path,
    runs: dict[tuple[str, str], tuple[Any, dict, Path]],
    notes: list[str],
) -> dict[tuple[str, str], list[tuple[Any, dict]]]:
    """Per (variant, split): the runs of its other training seeds (RUNS/<variant>-<split>-
    ensemble/, as `reproduce` trains them), beside the run itself. Members trained otherwise
    than the run (other settings than the seed) are left out with a note: mixing them would
    resample two experiments as one."""
    frames = int(data.shake.shape[1])
    fp = dataset_fingerprint(data)
    out = {}
    for (variant, split), (_, config, _) in runs.items():
        folder = seeds_dir(runs_dir, variant, split)
        if not folder.is_dir():
            continue
        members = load_ensemble(folder, variant=variant, split=split, shake_frames=frames)
        if members[0][1]["dataset"].get("fingerprint") != fp:
            raise UserError(f"{folder} was trained on another dataset; retrain it on this one")
        own = _but_seed(config)
        same = [(m, c) for m, c in members if _but_seed(c) == own]
        if len(same) < len(members):
            notes.append(
                f"{folder.name}: {len(members) - len(same)} run(s) trained with other settings "
                f"than {variant}-{split} left out of the intervals"
            )
        seed = config["settings"]["seed"]
        out[(variant, split)] = [(m, c) for m, c in same if c["settings"]["seed"] != seed]
    return out


def _but_seed(config: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in config["settings"].items() if k != "seed"}


def _outputs(
    variant: str,
    model: Any,
    config: dict[str, Any],
    train: Arrays,
    test: Arrays,
    lo: np.ndarray,
    hi: np.ndarray,
) -> tuple[np.ndarray | None, dict[str, np.ndarray] | None]:
    """One run's predicted angles of the test trials (an angle variant) and its Table II per
    trial (a property variant, or an embedding disentangled); None where it has none."""
    stats = Stats.from_dict(config["stats"])
    if variant not in ANGLE_VARIANTS:
        return None, _table2_trials(*predict_properties(model, stats, test), test, lo, hi)
    angles = predict_angles(model, stats, test)
    if variant in EMBEDDING_VARIANTS:
        return angles, _disentangle(model, stats, config, train, test, lo, hi)
    return angles, None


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

    from stages.numerics import pinned

    grid = np.linspace(float(widths_mm.min()), float(widths_mm.max()), 60)
    w = torch.from_numpy(((grid - stats.width_mean) / stats.width_std).astype(np.float32))
    out = {}
    model.eval()
    with torch.no_grad(), pinned():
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
    """One row per test trial, variant and training seed (`seed`: the run's; null for the
    baselines, which have none): Table I's cell is the mean over trials of |the mean of the
    seeds' predictions - final|, and its interval resamples objects and seeds as the report's
    does."""
    types = {
        "trial_id": pa.int64(),
        "object_id": pa.string(),
        "variant": pa.string(),
        "split": pa.string(),
        "seed": pa.int64(),
        "width_mm": pa.float64(),
        "final_angle_deg": pa.float64(),
        "predicted_angle_deg": pa.float64(),
    }
    table = pa.table({c: pa.array([r[c] for r in rows], type=t) for c, t in types.items()})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    atomic_write_bytes(path, sink.getvalue().to_pybytes())
