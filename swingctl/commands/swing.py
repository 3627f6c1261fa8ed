"""`swingctl swing` (one deployed swing-up) and `swingctl eval-swing` (Table III)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from swingctl.commands import render
from swingctl.commands.options import (
    ConnectOpt,
    DeviceOpt,
    JsonOpt,
    NoRecordOpt,
    RecordingOpt,
    open_recorder,
    recipe_recorder,
    use_device,
)
from swingctl.common import console

RunOpt = Annotated[
    Path, typer.Option("--run", help="Run folder (or a folder of runs: an ensemble)")
]
TargetOpt = Annotated[float, typer.Option("--target", help="Goal in-hand angle, deg (0-200)")]
ObjectOpt = Annotated[
    str | None, typer.Option("--object", help="Object id (default: the first unseen test object)")
]
SwingRecipeOpt = Annotated[
    Path | None,
    typer.Option("--recipe", help="Recipe (default: the one that collected the run's data)"),
]
VariantOpt = Annotated[str | None, typer.Option(help="Refuse a run of another variant")]
StrategyOpt = Annotated[
    Literal["closest", "confident"] | None,
    typer.Option(help="closest (the paper) or confident (default: the recipe's \\[deploy])"),
]
BackendOpt = Annotated[
    str | None, typer.Option(help="sim or hardware (default: the recipe's backend)")
]
DryRunOpt = Annotated[
    bool, typer.Option("--dry-run", help="hardware: plan every motion; move nothing")
]
ClosedLoopOpt = Annotated[
    bool,
    typer.Option(
        "--closed-loop",
        help="Re-tighten on the recipe's feedback sensor (\\[swing.feedback]) when the "
        "predicted stop reaches the target",
    ),
]
RecipeArg = Annotated[Path, typer.Argument(help="Recipe TOML (its unseen test objects)")]
RunsOpt = Annotated[
    Path, typer.Option("--run", "--runs", help="Runs folder with combined-unseen, none-unseen")
]
ReportOpt = Annotated[
    Path | None, typer.Option("--out", help="Report folder (default: RUNS/../report)")
]
TrialsOpt = Annotated[int, typer.Option(min=1, help="Trials per object and target")]
LatencySweepOpt = Annotated[
    str | None,
    typer.Option(
        "--latency-sweep",
        metavar="MS,MS,...",
        help="Also run the closed loop at each sensor latency (ms), e.g. 0,10,25,50,100,150",
    ),
]
RatesOpt = Annotated[
    str | None,
    typer.Option(
        "--rates",
        metavar="HZ,HZ,...",
        help="Sensor rates of the latency study (default: the recipe's)",
    ),
]


def register(app: typer.Typer) -> None:
    app.command("swing")(swing_command)
    app.command("eval-swing")(eval_swing_command)


def swing_command(
    run: RunOpt,
    target: TargetOpt,
    object_id: ObjectOpt = None,
    recipe: SwingRecipeOpt = None,
    variant: VariantOpt = None,
    strategy: StrategyOpt = None,
    seed: Annotated[int, typer.Option(help="Trial seed")] = 0,
    backend: BackendOpt = None,
    closed_loop: ClosedLoopOpt = False,
    dry_run: DryRunOpt = False,
    recording: RecordingOpt = None,
    no_record: NoRecordOpt = False,
    connect: ConnectOpt = None,
    json: JsonOpt = False,
    device: DeviceOpt = "auto",
) -> None:
    """Explore an object, choose the width whose predicted angle is closest to TARGET, swing."""
    from swingctl.deploy.swing_up import pick_object, prepare, run_swing
    from swingctl.rig.factory import backend_name

    predictor, r = prepare(run, target, recipe, variant, use_device(device), closed_loop)
    obj, backend = pick_object(r, object_id), backend_name(r, backend)
    if dry_run:
        return render.show_plan(r, backend, None, json)
    rec = open_recorder(
        "swing", f"{r.name}-{obj.object_id}-{target:g}", recording=recording, no_record=no_record,
        connect=connect, recipe_name=r.name, seed=seed, backend=backend,
    )  # fmt: skip
    result, warning = run_swing(
        r, predictor, obj, target, seed, backend, strategy, closed_loop, rec
    )
    if warning is not None:
        from rich.markup import escape

        console.err.print(f"[yellow]{escape(warning)}[/]")
    if json:
        return console.print_json(result)
    console.out.print(console.summary_table(f"swing {obj.object_id} to {target:g} deg", result))


def eval_swing_command(
    recipe: RecipeArg,
    runs: RunsOpt,
    out: ReportOpt = None,
    trials: TrialsOpt = 5,
    closed_loop: ClosedLoopOpt = False,
    latency_sweep: LatencySweepOpt = None,
    rates: RatesOpt = None,
    resume: Annotated[bool, typer.Option(help="Continue an interrupted run in --out")] = False,
    recording: RecordingOpt = None,
    no_record: NoRecordOpt = False,
    connect: ConnectOpt = None,
    json: JsonOpt = False,
) -> None:
    """Table III: every unseen test object, targets 45/90/135/180 deg, TRIALS trials each."""
    from swingctl.common.journal import Journal
    from swingctl.config import recipe as recipes
    from swingctl.deploy.eval_swing import evaluate, study_grid, swings

    r = recipes.load(recipe)
    latencies, rate_list = study_grid(r, latency_sweep, rates)
    report = out or runs.parent / "report"
    journal = Journal(report, resume)
    total = swings(r, runs, trials, closed_loop, len(latencies) * len(rate_list))
    rec = recipe_recorder("eval-swing", r, recipe, recording, no_record, connect, backend=r.backend)
    with rec, console.progress(not json) as bar:
        task = bar.add_task("swing-up (Table III)", total=total)
        summary = evaluate(
            r, runs, report, rec, trials=trials, closed_loop=closed_loop, latencies_ms=latencies,
            rates_hz=rate_list, on_swing=lambda: bar.advance(task), journal=journal,
        )  # fmt: skip
    if json:
        return console.print_json(summary)
    from swingctl.deploy.eval_swing import render

    console.out.print(render(summary))
    console.out.print(f"report: {report}" + (f"\nrecording: {rec.path}" if rec.path else ""))
