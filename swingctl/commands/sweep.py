"""`swingctl sweep`: Optuna over the model and the width sampling (see swingctl.sweep.study)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import typer
from rich.table import Table

from swingctl.commands.options import DeviceOpt, JsonOpt, NoRecordOpt, use_device
from swingctl.common import console

if TYPE_CHECKING:
    from swingctl.sweep.study import SweepRequest


def register(app: typer.Typer) -> None:
    app.command("sweep")(sweep_command)


RecipeSpaceArg = Annotated[
    Path, typer.Argument(help="Recipe TOML file (its \\[sweep] table is the space)")
]
StudyOpt = Annotated[str, typer.Option("--study", help="Study name (workers join it by name)")]
TrialsOpt = Annotated[
    int, typer.Option("--trials", min=1, help="Finished trials the STUDY should hold")
]
StorageOpt = Annotated[
    str | None,
    typer.Option(help="Study storage URL: postgresql://USER@HOST/DB (default: OUT/sweep.db)"),
]
SpaceOpt = Annotated[
    Literal["model", "sampling", "both"],
    typer.Option(help="What to tune: the \\[train] model, the \\[deploy] sampling, or both"),
]
OutOpt = Annotated[Path | None, typer.Option(help="Output folder (runs/sweep-STUDY)")]
DatasetOpt = Annotated[
    Path | None, typer.Option(help="Dataset folder (default data/<recipe name>)")
]
HeartbeatOpt = Annotated[
    str | None, typer.Option(hidden=True, help="INTERVAL,GRACE seconds (tests)")
]


def sweep_command(
    recipe: RecipeSpaceArg,
    study: StudyOpt,
    trials: TrialsOpt,
    storage: StorageOpt = None,
    space: SpaceOpt = "model",
    out: OutOpt = None,
    dataset: DatasetOpt = None,
    heartbeat: HeartbeatOpt = None,
    no_record: NoRecordOpt = False,
    json: JsonOpt = False,
    device: DeviceOpt = "auto",
) -> None:
    """Tune by cross-validation over the training objects; write best.toml and plots."""
    from swingctl.common.run_meta import now, write_meta
    from swingctl.sweep import study as sw

    use_device(device)  # every fold's fit trains there
    started = now()
    req = sw.SweepRequest(
        recipe_path=recipe, study=study, trials=trials, dataset=dataset, storage=storage,
        space=space, out=out or Path("runs") / f"sweep-{study}", record=not no_record,
        heartbeat=heartbeat,
    )  # fmt: skip
    result = _run_shown(req, show=not json)
    write_meta(req.out, started, [result["files"].get("recording")], study=study)
    if json:
        console.print_json(result)
        return
    console.out.print(_table(result))
    title = f"sweep {study} ({result['space']}: {result['objective']})"
    console.out.print(console.summary_table(title, _summary_rows(result)))


def _run_shown(req: SweepRequest, show: bool = True) -> dict[str, Any]:
    """`run` behind a progress view (stderr, on a terminal, if `show`): the finished trials
    of the study, and the epochs of the fold being fitted."""
    from swingctl.sweep.study import Hooks, run

    with console.progress(show) as bar:
        overall = bar.add_task(f"sweep {req.study}", total=req.trials)
        fold = bar.add_task("trial", total=1, visible=False)

        def on_progress(done: int, total: int) -> None:
            bar.update(overall, completed=min(done, total))

        def on_epoch(label: str, epoch: int, total: int) -> None:
            bar.update(fold, description=label, completed=epoch, total=total, visible=True)

        result = run(req, Hooks(on_progress=on_progress, on_epoch=on_epoch))
        bar.update(fold, visible=False)
    return result


def _summary_rows(result: dict[str, Any]) -> dict[str, Any]:
    return {
        "storage": result["storage"],
        **{f"trials {k}": v for k, v in result["states"].items() if v},
        "run here": result["trials_run_here"],
        **({"best.toml": _chosen(result["best"])} if result["best"] else {}),
        **{k: v for k, v in result["files"].items() if v},
        "seconds": result["seconds"],
    }


def _table(result: dict[str, Any]) -> Table:
    t = Table(title=f"best trials ({result['objective']}, lower is better)", title_justify="left")
    t.add_column("trial", justify="right")
    t.add_column("value", justify="right")
    keys = sorted({k for row in result["top"] for k in row["params"]})
    for k in keys:
        t.add_column(k.split(".", 1)[1], justify="right")
    for row in result["top"]:
        cells = [_cell(row["params"].get(k)) for k in keys]
        t.add_row(str(row["number"]), f"{row['value']:.3f}", *cells)
    return t


def _chosen(best: dict[str, Any]) -> str:
    return f"trial {best['number']}: {best['why']}"


def _cell(v: Any) -> str:
    if v is None:
        return "-"
    return f"{v:.3g}" if isinstance(v, float) else str(v)
