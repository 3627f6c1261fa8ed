"""`swingctl reproduce`: the whole experiment as one library call, on the Progress it is given.

collect (or reuse / resume) -> train every variant on both splits (+ the unseen split's other
training seeds; combined's double as the confident strategy's ensemble) -> eval (Tables I,
II, Fig. 6) -> Table III.
Everything lands in one folder: dataset/, runs/, report/, recordings/, reproduce.json."""

from __future__ import annotations

import json as jsonlib
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.progress import Progress

from swingctl.common.errors import UserError
from swingctl.config.overrides import load_recipe


@dataclass
class Reproduced:
    recipe_name: str
    report: Path  # the report folder: report.md and table3.md
    result: dict[str, Any]  # as reproduce.json holds it
    payload: dict[str, Any]  # the evaluation's (Tables I, II, findings)


def parallel_runs(train_jobs: int, device: str) -> int:
    """Training runs side by side: as asked, else one on a GPU, else one per CPU core
    (independent runs, one thread each: on 2 cores twice one run's throughput)."""
    from stages.train import cpu_cores

    return train_jobs or (1 if device == "cuda" else cpu_cores())


def _collect_request(r, data_dir: Path, workers: int):
    """The collection of `r` into `data_dir`: resumed, or reused when complete; a folder
    holding another recipe's dataset is refused."""
    from swingctl.data import dataset
    from swingctl.rig.collect import CollectRequest, check_output, selected_trials

    req = CollectRequest(recipe=r, out=data_dir, workers=workers, resume=data_dir.exists())
    trials = selected_trials(r, None)
    reuse = False
    if data_dir.exists() and (data_dir / dataset.MANIFEST).is_file():
        m = dataset.read_manifest(data_dir)
        if m.get("recipe_hash") != r.digest():
            raise UserError(f"{data_dir}: holds a dataset of another recipe; choose another --out")
        reuse = m.get("status") == "complete"
    else:
        req.resume = False
        check_output(req)
    return req, trials, reuse


def _collect(req, recipe: Path, trials: list, recordings: Path | None, bar: Progress):
    """Collect what is missing; the recording it wrote (None without recordings)."""
    from swingctl.record.recording import Recorder, fresh_path
    from swingctl.rig.collect import collect

    r = req.recipe
    task = bar.add_task(f"collect {r.name}", total=len(trials))
    rec_path = None if recordings is None else fresh_path(recordings / "collect.rrd")
    rec = Recorder(
        "collect",
        path=rec_path,
        recipe_name=r.name,
        recipe_text=recipe.read_text(),
        seed=r.seed,
    )
    req.keep_stages = rec.enabled
    with rec:
        collect(req, rec, on_trials=lambda n: bar.advance(task, n))
    bar.update(task, completed=len(trials))
    return rec_path


def _train(r, data_dir: Path, runs: Path, recordings: Path | None, parallel: int, bar: Progress):
    """Every variant on both splits, then every learned variant's other training seeds on the
    unseen split (combined's also the confident strategy's ensemble); the summaries of the
    runs of both splits."""
    from stages.variants import ANGLE_VARIANTS
    from swingctl.learn.train import train_all, train_seeds, training_seeds

    # the recipe's [train], not the dataset's: a tuned best.toml reuses the same data
    summaries = train_all(
        data_dir,
        runs,
        settings=r.train,
        progress=bar,
        recordings_dir=recordings,
        parallel=parallel,
    )
    counts = {v: r.training_seeds for v in ANGLE_VARIANTS}
    counts["combined"] = max(r.training_seeds, r.deploy.ensemble)
    seeds = {v: training_seeds(r.train.seed, n) for v, n in counts.items()}
    train_seeds(data_dir, runs, seeds, settings=r.train, progress=bar, parallel=parallel)
    return summaries


def _table3(r, runs: Path, report: Path, recordings: Path | None, swing_trials: int,
            started: str, bar: Progress):  # fmt: skip
    """Table III: every method's swing-ups on the unseen objects, written to the report;
    its summary and the recording it wrote."""
    from swingctl.common.run_meta import write_meta
    from swingctl.deploy.table3 import (
        drop_calibration,
        methods,
        run_table3,
        summarise,
        table1_unseen,
        write_report,
    )
    from swingctl.record.recording import Recorder, fresh_path

    n_methods = len(methods(runs, max_drop=r.deploy.max_drop))
    n_swings = n_methods * len(r.splits.unseen_test_objects) * 4 * swing_trials
    task = bar.add_task("swing-up (Table III)", total=n_swings)
    swing_rec = Recorder(
        "eval-swing",
        path=None if recordings is None else fresh_path(recordings / "eval-swing.rrd"),
        recipe_name=r.name,
        seed=r.seed,
    )
    with swing_rec:
        rows = run_table3(
            r,
            runs,
            trials_per_target=swing_trials,
            recorder=swing_rec,
            on_swing=lambda: bar.advance(task),
        )
    table3 = summarise(rows, table1_unseen(report), drop_calibration(r, runs), r.deploy.max_drop)
    write_report(report, rows, table3)
    write_meta(report, started, [swing_rec.path], runs=str(runs))
    return table3, swing_rec.path


TABLE3_HEADLINE = ("error_all_deg", "success_rate", "in_hand_error_deg")


def table3_headline(method: dict[str, Any]) -> dict[str, Any]:
    """One Table III method's error over all swings, success rate and in-hand-only error, each
    with its 95 % interval, and its drops."""
    keys = [k for name in TABLE3_HEADLINE for k in (name, f"{name}_interval")]
    return {k: method[k] for k in keys} | {"dropped": method["dropped"], "swings": method["swings"]}


def reproduce(
    recipe: Path,
    out: Path,
    *,
    workers: int,
    swing_trials: int,
    record: bool,
    parallel: int,
    started: str,
    bar: Progress,
    train_seed: int | None = None,
) -> Reproduced:
    """Collect, train all variants on seen and unseen, evaluate, and run the swing-up table;
    write OUT/reproduce.json and OUT/meta.json. `train_seed` replaces the recipe's [train] seed
    (the first of its training seeds)."""
    from swingctl.common.run_meta import write_meta
    from swingctl.learn.evaluate import evaluate
    from swingctl.learn.family import family

    r = load_recipe(recipe, train_seed=train_seed)
    data_dir, runs, report = out / "dataset", out / "runs", out / "report"
    recordings = out / "recordings" if record else None
    req, trials, reuse = _collect_request(r, data_dir, workers)
    t0 = time.perf_counter()
    timings = {}
    written: list[Path | None] = []  # the recordings this run writes
    if not reuse:
        written.append(_collect(req, recipe, trials, recordings, bar))
    timings["collect_s"] = time.perf_counter() - t0
    t = time.perf_counter()
    summaries = _train(r, data_dir, runs, recordings, parallel, bar)
    timings["train_s"] = time.perf_counter() - t
    t = time.perf_counter()
    payload = evaluate(data_dir, runs, report, progress=bar)
    timings["eval_s"] = time.perf_counter() - t
    t = time.perf_counter()
    table3, swing_path = _table3(r, runs, report, recordings, swing_trials, started, bar)
    written.append(swing_path)
    timings["swing_s"] = time.perf_counter() - t
    result = {
        "out": str(out),
        "reused_dataset": reuse,
        "runs_trained": sum(not s.get("cached") for s in summaries),
        "table1": payload.get("table1"),
        "table1_intervals": payload.get("table1_intervals"),
        "findings": payload.get("findings"),
        "findings_basis": payload.get("findings_basis"),
        "pp_seen_to_unseen": payload.get("pp_seen_to_unseen"),
        "too_small": payload.get("too_small", []),
        "table3": {m: s["mean_error_deg"] for m, s in table3["methods"].items()},  # in hand only
        "table3_intervals": {m: table3_headline(s) for m, s in table3["methods"].items()},
        "table3_checks": table3["checks"],
        "verdicts": family(payload.get("findings") or [], table3.get("check_tests", {})),
        "seconds": {k: round(v, 1) for k, v in timings.items()}
        | {"total": round(time.perf_counter() - t0, 1)},
        "report": str(report / "report.md"),
        "recordings": None if recordings is None else str(recordings),
    }
    if recordings is not None:  # train_all's: recordings/train-<variant>-<split>.rrd
        trained = [s for s in summaries if not s.get("cached")]
        written += [recordings / f"train-{s['variant']}-{s['split']}.rrd" for s in trained]
    result["meta"] = jsonlib.loads(write_meta(out, started, written).read_text())
    (out / "reproduce.json").write_text(jsonlib.dumps(result, indent=2, default=float) + "\n")
    return Reproduced(r.name, report, result, payload)
