"""`swingctl swing` (one deployed swing-up) and `swingctl eval-swing` (Table III)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from swingctl import console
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
from swingctl.errors import UserError


def register(app: typer.Typer) -> None:
    app.command("swing")(swing_command)
    app.command("eval-swing")(eval_swing_command)


def swing_command(
    run: Annotated[
        Path, typer.Option("--run", help="Run folder (or a folder of runs: an ensemble)")
    ],
    target: Annotated[float, typer.Option("--target", help="Goal in-hand angle, deg (0-200)")],
    object_id: Annotated[
        str | None,
        typer.Option("--object", help="Object id (default: the first unseen test object)"),
    ] = None,
    recipe: Annotated[
        Path | None,
        typer.Option("--recipe", help="Recipe (default: the one that collected the run's data)"),
    ] = None,
    variant: Annotated[str | None, typer.Option(help="Refuse a run of another variant")] = None,
    strategy: Annotated[
        Literal["closest", "confident"] | None,
        typer.Option(help="closest (the paper) or confident (default: the recipe's \\[deploy])"),
    ] = None,
    seed: Annotated[int, typer.Option(help="Trial seed")] = 0,
    backend: Annotated[
        str | None, typer.Option(help="sim or hardware (default: the recipe's backend)")
    ] = None,
    dry_run: Annotated[
        bool, typer.Option("--dry-run", help="hardware: plan every motion; move nothing")
    ] = False,
    recording: RecordingOpt = None,
    no_record: NoRecordOpt = False,
    connect: ConnectOpt = None,
    json: JsonOpt = False,
    device: DeviceOpt = "auto",
) -> None:
    """Explore an object, choose the width whose predicted angle is closest to TARGET, swing."""
    from swingctl.backend_factory import backend_name, make_backend
    from swingctl.deployment import (
        check_target_angle,
        load_predictor,
        log_swing,
        reach,
        recipe_of,
        result_dict,
        swing_up,
        unreachable_message,
    )

    check_target_angle(target)
    predictor = load_predictor(run, variant, device=use_device(device))
    r = recipe_of(predictor, recipe)
    obj = (
        r.object(object_id)
        if object_id
        else r.object((r.splits.unseen_test_objects or [r.object_specs()[0].object_id])[0])
    )
    backend = backend_name(r, backend)
    settings = r.deploy
    if strategy is not None:
        if strategy not in ("closest", "confident"):
            raise UserError(f"--strategy must be closest or confident, not {strategy!r}")
        settings = settings.model_copy(update={"strategy": strategy})
    if dry_run:
        from swingctl.commands.rig import show_plan

        return show_plan(r, backend, None, json)
    rec = open_recorder(
        "swing",
        f"{r.name}-{obj.object_id}-{target:g}",
        recording=recording,
        no_record=no_record,
        connect=connect,
        recipe_name=r.name,
        seed=seed,
        backend=backend,
    )
    with make_backend(r, backend) as robot:
        up = swing_up(robot, r, obj, seed, target, predictor, settings)
    why = reach(up, obj, predictor)
    result = (
        result_dict(up, obj, settings.strategy)
        | why
        | {
            "variant": predictor.variant,
            "seed": seed,
            "recording": str(rec.path) if rec.path else None,
        }
    )
    with rec:
        log_swing(rec, up, 0)
    if not up.decision.reachable:
        from rich.markup import escape

        message = unreachable_message(target, obj, why)
        console.err.print(f"[yellow]{escape(message)}[/]")
    if json:
        console.print_json(result)
    else:
        console.out.print(console.summary_table(f"swing {obj.object_id} to {target:g} deg", result))


def eval_swing_command(
    recipe: Annotated[Path, typer.Argument(help="Recipe TOML (its unseen test objects)")],
    runs: Annotated[
        Path, typer.Option("--run", "--runs", help="Runs folder with combined-unseen, none-unseen")
    ],
    out: Annotated[
        Path | None, typer.Option("--out", help="Report folder (default: RUNS/../report)")
    ] = None,
    trials: Annotated[int, typer.Option(min=1, help="Trials per object and target")] = 5,
    recording: RecordingOpt = None,
    no_record: NoRecordOpt = False,
    connect: ConnectOpt = None,
    json: JsonOpt = False,
) -> None:
    """Table III: every unseen test object, targets 45/90/135/180 deg, TRIALS trials each."""
    from swingctl import recipe as recipes
    from swingctl.run_meta import now, write_meta
    from swingctl.table3 import methods, run_table3, summarise, table1_unseen, write_report

    started = now()
    r = recipes.load(recipe)
    found = methods(runs)
    report = out or runs.parent / "report"
    total = len(found) * len(r.splits.unseen_test_objects) * 4 * trials
    rec = recipe_recorder(
        "eval-swing", r, recipe, recording, no_record, connect, backend=r.backend
    )  # hw_time on the robot
    with rec, console.progress(not json) as bar:
        task = bar.add_task("swing-up (Table III)", total=total)
        rows = run_table3(
            r, runs, trials_per_target=trials, recorder=rec, on_swing=lambda: bar.advance(task)
        )
    summary = summarise(rows, table1_unseen(report))
    write_report(report, rows, summary)
    write_meta(report, started, [rec.path], runs=str(runs))
    if json:
        console.print_json(summary)
        return
    from swingctl.table3 import markdown

    console.out.print(markdown(summary))
    console.out.print(f"report: {report}")
    if rec.path:
        console.out.print(f"recording: {rec.path}")
