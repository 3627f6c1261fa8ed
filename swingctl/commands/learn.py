"""`swingctl train` and `swingctl eval`. The work is in `swingctl.learn.train`, imported when a
command runs: it brings torch, which every other command (and every collect worker, which
re-imports the CLI) would otherwise pay for at start-up."""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any, Literal

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from stages.variants import BASELINES
from swingctl.commands import render
from swingctl.commands.options import DeviceOpt, use_device
from swingctl.common.console import error_line
from swingctl.common.errors import UserError

# the choices shown in help; tests check them against stages.variants and swingctl.data.splits
Variant = Literal["none", "pp", "tilt", "shake", "combined", "end-to-end"]
Split = Literal["seen", "unseen"]
SPLIT_NAMES = ("seen", "unseen")


@contextlib.contextmanager
def _user_errors() -> Iterator[None]:
    """Bad input: one line on stderr, exit code 2, no traceback (as the CLI does elsewhere)."""
    try:
        yield
    except UserError as exc:
        error_line(str(exc))
        raise typer.Exit(2) from None


@contextlib.contextmanager
def _progress(console: Console) -> Iterator[Progress]:
    bar = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        disable=not console.is_terminal,  # a log or a pipe gets the closing tables, no frames
    )
    with bar:
        try:
            yield bar
        except BaseException:
            bar.live.transient = True  # an error leaves its one line, not an empty bar
            raise


def _consoles(as_json: bool) -> tuple[Console, Console]:
    """(for progress, for tables): with --json both go to stderr so stdout is only JSON."""
    err = Console(stderr=True)
    return err, (err if as_json else Console())


TrainRecipeOpt = Annotated[
    Path | None,
    typer.Option(help="take the train settings from this recipe (e.g. a sweep's best.toml)"),
]
TrainRecordingOpt = Annotated[Path | None, typer.Option(help="Rerun .rrd file to write")]
TrainNoRecordOpt = Annotated[bool, typer.Option("--no-record", help="write no recording")]


def train_command(
    dataset: Annotated[Path, typer.Argument(help="dataset folder (swingctl collect)")],
    variant: Annotated[Variant, typer.Option(help="model variant (Table I, end-to-end: II)")],
    split: Annotated[Split, typer.Option(help="seen: 90/10 per object; unseen: held-out objects")],
    out: Annotated[Path, typer.Option(help="run folder to write")],
    seed: Annotated[int | None, typer.Option(help="training seed (default: recipe)")] = None,
    epochs: Annotated[int | None, typer.Option(help="at most this many epochs")] = None,
    recipe: TrainRecipeOpt = None,
    recording: TrainRecordingOpt = None,
    no_record: TrainNoRecordOpt = False,
    force: Annotated[bool, typer.Option("--force", help="replace another run in --out")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print the summary as JSON")] = False,
    device: DeviceOpt = "auto",
) -> None:
    """Train one model variant on one split (never touches the test trials)."""
    from swingctl.config import recipe as recipes
    from swingctl.data.splits import make_split
    from swingctl.learn import train as learning

    with _user_errors():
        use_device(device)
        learning.check_variant(variant)
        if variant in BASELINES:
            raise UserError(f"{variant!r} is a baseline with nothing to train")
        if recording is not None and no_record:
            raise UserError("--recording and --no-record contradict each other")
        base = recipes.load(recipe).train if recipe is not None else None
        data = learning.load_dataset(dataset)
        settings = learning.settings_for(data, seed=seed, epochs=epochs, base=base)
        sp = make_split(data, split, settings.val_fraction_for(split))
        path = None if no_record else recording or Path(f"recordings/train-{variant}-{split}.rrd")
        pcon, tcon = _consoles(as_json)
        with learning.recorder(data, settings, path) as rec, _progress(pcon) as progress:
            summary = learning.train_run(
                data, variant, sp, settings, out, force=force, recorder=rec, progress=progress
            )
        summary["recording"] = str(path) if path is not None else None
        if as_json:
            typer.echo(json.dumps(summary, indent=2))
        _train_table(tcon, summary)


def _train_table(console: Console, s: dict[str, Any]) -> None:
    t = Table(title=f"train {s['variant']} / {s['split']}")
    t.add_column("quantity")
    t.add_column("value", justify="right")
    sizes = s["trials"]
    t.add_row("trials train / val / test", f"{sizes['train']} / {sizes['val']} / {sizes['test']}")
    t.add_row("epochs (best)", f"{s['epochs']} ({s['best_epoch']})")
    t.add_row("train loss", f"{s['train_loss']:.4f}")
    t.add_row("val loss", f"{s['val_loss']:.4f}")
    if s.get("val_mae_deg") is not None:
        t.add_row("val MAE (deg)", f"{s['val_mae_deg']:.2f}")
    t.add_row("seconds", f"{s['seconds']:.1f}")
    t.add_row("run folder", str(s["run"]))
    t.add_row("recording", str(s.get("recording")))
    console.print(t)


def eval_command(
    dataset: Annotated[Path, typer.Argument(help="dataset folder the runs were trained on")],
    runs: Annotated[Path, typer.Option(help="folder of run folders <variant>-<split>/")],
    out: Annotated[Path, typer.Option(help="report folder to write")],
    as_json: Annotated[bool, typer.Option("--json", help="print the report as JSON")] = False,
) -> None:
    """Evaluate every run: Tables I and II, Fig. 6, findings, predictions.parquet."""
    from swingctl.learn.evaluate import evaluate

    with _user_errors():
        pcon, tcon = _consoles(as_json)
        start = time.perf_counter()
        with _progress(pcon) as progress:
            payload = evaluate(dataset, runs, out, progress)
        if as_json:
            typer.echo(json.dumps(payload, indent=2))
        _eval_tables(tcon, payload, out, time.perf_counter() - start)


def _mae_cell(row: dict[str, Any], split: str) -> str:
    """'45.5 [40.1, 50.2] (12.9)': ours, its 95 % interval where it has one, the paper's."""
    ours, paper = row[f"{split}_mae_deg"], row[f"{split}_paper_deg"]
    lo, hi = row.get(f"{split}_mae_deg_ci_low"), row.get(f"{split}_mae_deg_ci_high")
    return (
        ("-" if ours is None else f"{ours:.1f}")
        + ("" if lo is None else f" [{lo:.1f}, {hi:.1f}]")
        + ("" if paper is None else f" ({paper:.1f})")
    )


def _eval_tables(console: Console, payload: dict[str, Any], out: Path, seconds: float) -> None:
    t = Table(title="Table I: final-angle MAE, deg [95 % interval] (paper)")
    t.add_column("variant")
    for s in SPLIT_NAMES:
        t.add_column(s, justify="right")
    for row in payload["table1_rows"]:
        t.add_row(row["variant"], *(_mae_cell(row, s) for s in SPLIT_NAMES))
    console.print(t)
    console.print(render.findings_table(payload))
    if payload.get("too_small"):
        console.print(
            "[bold yellow]Too small to test the paper's claims:[/] "
            + escape("; ".join(payload["too_small"]))
        )
    console.print(f"report in {out} ({seconds:.1f} s)")


def register(app: typer.Typer) -> None:
    """Add `train` and `eval` to the swingctl app."""
    app.command("train")(train_command)
    app.command("eval")(eval_command)
