"""`swingctl reproduce`: the whole experiment, one command, one progress view.

collect (or reuse / resume) -> train every variant on both splits (+ an ensemble of the
combined model for the confident strategy) -> eval (Tables I, II, Fig. 6) -> Table III."""

from __future__ import annotations

import json as jsonlib
import time
from pathlib import Path
from typing import Annotated

import typer

from swingctl import console
from swingctl.commands.options import DeviceOpt, JsonOpt, NoRecordOpt, use_device
from swingctl.errors import UserError


def register(app: typer.Typer) -> None:
    app.command("reproduce")(reproduce_command)


def reproduce_command(
    recipe: Annotated[Path, typer.Argument(help="Recipe TOML file")],
    out: Annotated[Path, typer.Option("--out", help="Experiment folder")] = Path("runs/experiment"),
    workers: Annotated[int, typer.Option(min=1, max=64, help="Collection workers")] = 2,
    swing_trials: Annotated[
        int, typer.Option(min=1, help="Table III trials per object and target")
    ] = 5,
    no_record: NoRecordOpt = False,
    json: JsonOpt = False,
    device: DeviceOpt = "auto",
    train_jobs: Annotated[
        int,
        typer.Option(
            min=0, max=64, help="Training runs side by side (0: one per CPU core; 1 on a GPU)"
        ),
    ] = 0,
) -> None:
    """Collect, train all variants on seen and unseen, evaluate, and run the swing-up table."""
    from stages.train import cpu_cores
    from swingctl import dataset
    from swingctl.collect import CollectRequest, check_output, collect, selected_trials
    from swingctl.commands.rig import load_recipe
    from swingctl.learning import evaluate, train_all, train_ensemble
    from swingctl.recording import Recorder, fresh_path
    from swingctl.run_meta import now, write_meta
    from swingctl.table3 import ENSEMBLE_DIR, run_table3, summarise, table1_unseen, write_report

    started = now()
    dev = use_device(device)
    # independent runs side by side, one thread each: on 2 cores twice one run's throughput
    parallel = train_jobs or (1 if dev == "cuda" else cpu_cores())
    r = load_recipe(recipe)
    data_dir, runs, report = out / "dataset", out / "runs", out / "report"
    recordings = None if no_record else out / "recordings"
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
    t0 = time.perf_counter()
    timings = {}
    written: list[Path | None] = []  # the recordings this run writes
    with console.progress(not json) as bar:
        if not reuse:
            task = bar.add_task(f"collect {r.name}", total=len(trials))
            rec_path = None if recordings is None else fresh_path(recordings / "collect.rrd")
            written.append(rec_path)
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
        timings["collect_s"] = time.perf_counter() - t0
        t = time.perf_counter()
        # the recipe's [train], not the dataset's: a tuned best.toml reuses the same data
        summaries = train_all(
            data_dir,
            runs,
            settings=r.train,
            progress=bar,
            recordings_dir=recordings,
            parallel=parallel,
        )
        train_ensemble(
            data_dir,
            runs / ENSEMBLE_DIR,
            seeds=range(r.deploy.ensemble),
            settings=r.train,
            progress=bar,
            parallel=parallel,
            reuse_from=runs / "combined-unseen",  # the recipe's seed: trained just above
        )
        timings["train_s"] = time.perf_counter() - t
        t = time.perf_counter()
        payload = evaluate(data_dir, runs, report, progress=bar)
        timings["eval_s"] = time.perf_counter() - t
        t = time.perf_counter()
        n_swings = 3 * len(r.splits.unseen_test_objects) * 4 * swing_trials
        task = bar.add_task("swing-up (Table III)", total=n_swings)
        swing_rec = Recorder(
            "eval-swing",
            path=None if recordings is None else fresh_path(recordings / "eval-swing.rrd"),
            recipe_name=r.name,
            seed=r.seed,
        )
        written.append(swing_rec.path)
        with swing_rec:
            rows = run_table3(
                r,
                runs,
                trials_per_target=swing_trials,
                recorder=swing_rec,
                on_swing=lambda: bar.advance(task),
            )
        table3 = summarise(rows, table1_unseen(report))
        write_report(report, rows, table3)
        write_meta(report, started, [swing_rec.path], runs=str(runs))
        timings["swing_s"] = time.perf_counter() - t
    result = {
        "out": str(out),
        "reused_dataset": reuse,
        "runs_trained": sum(not s.get("cached") for s in summaries),
        "table1": payload.get("table1"),
        "findings": payload.get("findings"),
        "too_small": payload.get("too_small", []),
        "table3": {m: s["mean_error_deg"] for m, s in table3["methods"].items()},
        "table3_checks": table3["checks"],
        "seconds": {k: round(v, 1) for k, v in timings.items()}
        | {"total": round(time.perf_counter() - t0, 1)},
    }
    if recordings is not None:  # train_all's: recordings/train-<variant>-<split>.rrd
        trained = [s for s in summaries if not s.get("cached")]
        written += [recordings / f"train-{s['variant']}-{s['split']}.rrd" for s in trained]
    result["meta"] = jsonlib.loads(write_meta(out, started, written).read_text())
    (out / "reproduce.json").write_text(jsonlib.dumps(result, indent=2, default=float) + "\n")
    if json:
        console.print_json(result)
        return
    rows_ = {
        f"Table I unseen {k}": v
        for k, v in (payload.get("table1", {}).get("unseen", {}) or {}).items()
    }
    rows_ |= {f"Table III {k}": v for k, v in result["table3"].items()}
    rows_ |= {k: v for k, v in result["seconds"].items()}
    console.out.print(console.summary_table(f"reproduce {r.name} -> {out}", rows_))
    print_findings(result["findings"] or [], result["too_small"])
    console.out.print(f"report: {report / 'report.md'} and {report / 'table3.md'}")
    if result["meta"]["recordings"]:
        console.out.print(f"recordings: {', '.join(result['meta']['recordings'])}")


def print_findings(findings: list[dict], too_small: list[str]) -> None:
    """What the run says of the paper's claims, and whether it is big enough to say it."""
    from rich.markup import escape
    from rich.table import Table

    if too_small:
        console.out.print(
            "[bold yellow]Too small to test the paper's claims:[/] "
            + escape("; ".join(too_small))
            + " (recipes/quick.toml is the smallest run that can)"
        )
    t = Table(title="Findings (the paper's claims, here)", title_justify="left")
    t.add_column("claim")
    t.add_column("holds")
    t.add_column("evidence")
    for f in findings:
        mark = {True: "yes", False: "NO", None: "-"}[f["holds"]]
        t.add_row(escape(f["claim"]), mark, escape(f["evidence"]))
    console.out.print(t)
