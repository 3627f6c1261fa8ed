"""`swingctl reproduce`: the whole experiment, one command, one progress view.

collect (or reuse / resume) -> train every variant on both splits (+ the unseen split's other
training seeds; combined's double as the confident strategy's ensemble) -> eval (Tables I,
II, Fig. 6) -> Table III:
swingctl/reproduce.py; this module parses the options and renders the result."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.markup import escape

from swingctl.commands import render
from swingctl.commands.options import DeviceOpt, JsonOpt, NoRecordOpt, RecipeArg, use_device
from swingctl.common import console


def register(app: typer.Typer) -> None:
    app.command("reproduce")(reproduce_command)


OutOpt = Annotated[Path, typer.Option("--out", help="Experiment folder")]
WorkersOpt = Annotated[int, typer.Option(min=1, max=64, help="Collection workers")]
SwingTrialsOpt = Annotated[int, typer.Option(min=1, help="Table III trials per object and target")]
TrainSeedOpt = Annotated[
    int | None,
    typer.Option(
        help="First training seed, instead of the recipe's \\[train] seed (the dataset stays the "
        "same): another seed should move the numbers inside their intervals, not a finding"
    ),
]
TrainJobsOpt = Annotated[
    int,
    typer.Option(
        min=0, max=64, help="Training runs side by side (0: one per CPU core; 1 on a GPU)"
    ),
]


def reproduce_command(
    recipe: RecipeArg,
    out: OutOpt = Path("runs/experiment"),
    workers: WorkersOpt = 2,
    swing_trials: SwingTrialsOpt = 5,
    no_record: NoRecordOpt = False,
    json: JsonOpt = False,
    device: DeviceOpt = "auto",
    train_jobs: TrainJobsOpt = 0,
    train_seed: TrainSeedOpt = None,
) -> None:
    """Collect, train all variants on seen and unseen, evaluate, and run the swing-up table."""
    from swingctl.common.run_meta import now
    from swingctl.reproduce import parallel_runs, reproduce

    started = now()
    parallel = parallel_runs(train_jobs, use_device(device))
    with console.progress(not json) as bar:
        done = reproduce(
            recipe, out, workers=workers, swing_trials=swing_trials, record=not no_record,
            parallel=parallel, started=started, bar=bar, train_seed=train_seed,
        )  # fmt: skip
    result, report = done.result, done.report
    if json:
        console.print_json(result)
        return
    console.out.print(
        console.summary_table(f"reproduce {done.recipe_name} -> {out}", _rows(result))
    )
    print_findings(result)
    # unwrapped: a path or a command split over two lines cannot be pasted
    report_line = f"report: {report / 'report.md'} (Table III: {report / 'table3.md'})"
    console.out.print(escape(report_line), soft_wrap=True)
    if result["recordings"] is not None:
        view = f"recordings: swingctl view {result['recordings']}"
        console.out.print(escape(view), soft_wrap=True)


def _rows(result: dict) -> dict[str, Any]:
    """The summary: Table I's unseen row and Table III's methods with their 95 % intervals,
    and the time each step took."""
    from swingctl.learn.intervals import fmt_interval

    cis = (result.get("table1_intervals") or {}).get("unseen", {})
    rows = {
        f"Table I unseen {k}": escape(f"{v:.1f} {fmt_interval(cis.get(k))}")
        for k, v in (result.get("table1") or {}).get("unseen", {}).items()
    }
    for m, s in result["table3_intervals"].items():
        rows[f"Table III {m}, all swings"] = escape(
            f"{s['error_all_deg']:.1f} {fmt_interval(s['error_all_deg_interval'])}, success "
            f"{s['success_rate']:.0%} {fmt_interval(s['success_rate_interval'], '{:.0%}')}"
        )
    return rows | result["seconds"]


def print_findings(result: dict) -> None:
    """What the run says of the paper's claims, and whether it is big enough to say it."""

    if result["too_small"]:
        console.out.print(
            "[bold yellow]Too small to test the paper's claims:[/] "
            + escape("; ".join(result["too_small"]))
            + " (recipes/quick.toml is the smallest run that can)"
        )
    console.out.print(render.findings_table(result))
    if result.get("verdicts"):
        console.out.print(render.verdicts_table(result["verdicts"]))
