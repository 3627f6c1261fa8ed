"""`swingctl reproduce`: the whole experiment, one command, one progress view.

collect (or reuse / resume) -> train every variant on both splits (+ an ensemble of the
combined model for the confident strategy) -> eval (Tables I, II, Fig. 6) -> Table III:
swingctl/reproduce.py; this module parses the options and renders the result."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from swingctl import console
from swingctl.commands.options import DeviceOpt, JsonOpt, NoRecordOpt, RecipeArg, use_device


def register(app: typer.Typer) -> None:
    app.command("reproduce")(reproduce_command)


OutOpt = Annotated[Path, typer.Option("--out", help="Experiment folder")]
WorkersOpt = Annotated[int, typer.Option(min=1, max=64, help="Collection workers")]
SwingTrialsOpt = Annotated[int, typer.Option(min=1, help="Table III trials per object and target")]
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
) -> None:
    """Collect, train all variants on seen and unseen, evaluate, and run the swing-up table."""
    from swingctl.reproduce import parallel_runs, reproduce
    from swingctl.run_meta import now

    started = now()
    parallel = parallel_runs(train_jobs, use_device(device))
    done = reproduce(
        recipe, out, workers=workers, swing_trials=swing_trials, record=not no_record,
        parallel=parallel, started=started, show_progress=not json,
    )  # fmt: skip
    result, report = done.result, done.report
    if json:
        console.print_json(result)
        return
    rows_ = {
        f"Table I unseen {k}": v
        for k, v in (done.payload.get("table1", {}).get("unseen", {}) or {}).items()
    }
    rows_ |= {f"Table III {k}": v for k, v in result["table3"].items()}
    rows_ |= {k: v for k, v in result["seconds"].items()}
    console.out.print(console.summary_table(f"reproduce {done.recipe_name} -> {out}", rows_))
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
