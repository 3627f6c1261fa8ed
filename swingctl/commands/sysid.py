"""`swingctl sysid DATASET --recipe R --out FIT`: the recipe's [sim.physics] fitted to a rig's
trials; `swingctl compare DATASET --recipe R`: the gap between them without fitting."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from swingctl.commands.options import JsonOpt
from swingctl.common import console
from swingctl.common.errors import UserError

DatasetArg = Annotated[Path, typer.Argument(help="Dataset folder (a rig's trials, schema 5)")]
RecipeOpt = Annotated[
    Path, typer.Option("--recipe", help="The sim's recipe: its \\[sim.physics] is the start")
]
HeldoutOpt = Annotated[
    str | None,
    typer.Option("--heldout", help="Objects held out, comma-separated (default: every third)"),
]
WorkersOpt = Annotated[
    int, typer.Option("--workers", min=1, max=64, help="Replay processes (one per core)")
]
SameSeedsOpt = Annotated[
    bool,
    typer.Option(
        "--same-seeds",
        help="Replay a sim dataset with its trials' own seeds (its own noise draws)",
    ),
]


def register(app: typer.Typer) -> None:
    app.command("sysid")(sysid_command)
    app.command("compare")(compare_command)


def _inputs(data: Path, recipe_path: Path) -> tuple[Any, Any, dict[str, Any]]:
    from swingctl.config import recipe as recipes
    from swingctl.data import dataset
    from swingctl.sysid.replay import load_trials

    r = recipes.load(recipe_path)
    manifest = dataset.read_manifest(data)
    trials = load_trials(data, r)
    shards = [(p.name, p.stat().st_size) for p in dataset.shard_files(data)]
    key = {
        "dataset": str(data.resolve()),
        "shards": shards,
        "recipe": r.digest(),
        "physics": r.sim.physics.model_dump(),
        "manifest_recipe": manifest.get("recipe_hash"),
    }
    return r, trials, key


def _heldout(text: str | None) -> list[str] | None:
    return None if text is None else [x.strip() for x in text.split(",") if x.strip()]


def sysid_command(
    data: DatasetArg,
    recipe: RecipeOpt,
    out: Annotated[Path | None, typer.Option("--out", help="The fit's folder")] = None,
    params: Annotated[
        str | None,
        typer.Option(
            "--params",
            help="\\[sim.physics] keys to fit, comma-separated (default: the plastic's and the "
            "tape's mu where present, wrist_angle_kp, angle_latency_s, gel_modulus_pa, gel_lag_s)",
        ),
    ] = None,
    heldout: HeldoutOpt = None,
    no_fit: Annotated[
        bool, typer.Option("--no-fit", help="Only the residuals at the recipe's physics")
    ] = False,
    max_iters: Annotated[int, typer.Option("--max-iters", min=1, help="Gauss-Newton steps")] = 12,
    gel_trials: Annotated[
        int, typer.Option("--gel-trials", min=2, help="CMA-ES evaluations of the gel model")
    ] = 24,
    same_seeds: SameSeedsOpt = False,
    workers: WorkersOpt = 2,
    resume: Annotated[
        bool, typer.Option("--resume", help="Continue an interrupted fit in --out")
    ] = False,
    no_record: Annotated[bool, typer.Option("--no-record", help="Write no recording")] = False,
    json: JsonOpt = False,
) -> None:
    r"""Fit the recipe's \[sim.physics] to the dataset's trials (replayed in the sim), with 95 %
    intervals and an identifiability check; writes FIT/fitted.toml, FIT/report.md, FIT/fit.json
    and FIT/sysid.rrd (measured against simulated angle, per held-out trial)."""
    if no_fit:
        compare_command(data, recipe, heldout, same_seeds, workers, json)
        return
    if out is None:
        raise UserError("sysid needs --out FIT (or --no-fit for the residuals alone)")
    from swingctl.sysid import params as fit_params
    from swingctl.sysid import report
    from swingctl.sysid.fit import fit
    from swingctl.sysid.replay import Processes

    if out.exists() and any(out.iterdir()) and not resume:
        raise UserError(f"{out}: exists and is not empty; --resume continues a fit there")
    r, trials, key = _inputs(data, recipe)
    chosen = fit_params.parse(params, sorted(set(trials.material)))
    with console.progress(not json) as bar, Processes(workers) as processes:
        task = bar.add_task("replays", total=None)

        def on_eval(stage: str, n: int) -> None:
            bar.update(task, advance=1, description=f"replays ({stage} {n})")

        try:
            result = fit(
                r,
                trials,
                chosen,
                out,
                heldout=_heldout(heldout),
                max_iters=max_iters,
                gel_trials=gel_trials,
                same_seeds=same_seeds,
                resume=resume,
                on_eval=on_eval,
                inputs=key,
                processes=processes,
            )
        except KeyboardInterrupt:
            console.error_line(f"interrupted; `--resume` continues the fit in {out}")
            raise SystemExit(130) from None
    payload = report.write(out, r, result, str(data), recording=not no_record)
    if json:
        console.print_json(payload)
        return
    _render(result, out)


def _render(result: Any, out: Path) -> None:
    from rich.table import Table

    t = Table(title="sysid: \\[sim.physics] fitted", title_justify="left")
    for col in ("parameter", "where", "start", "estimate", "95 % interval", "bound", "ident."):
        t.add_column(col)
    for e in result.estimates:
        iv = f"[{e.value - e.half_width:.4g}, {e.value + e.half_width:.4g}]"
        t.add_row(e.name, e.where, f"{e.start:.4g}", f"{e.value:.4g}", iv,
                  "yes" if e.at_bound else "", "yes" if e.identifiable else "NO")  # fmt: skip
    console.out.print(t)
    for stage, ident in result.identifiability.items():
        sv = ", ".join(f"{v:.3g}" for v in ident.singular_values)
        console.out.print(f"identifiability ({stage}): singular values / largest: {sv}")
        for a, b, rr in ident.confounded():
            console.out.print(f"  confounded: {a} and {b} (correlation {rr:+.2f})")
    _residual_table(result.before, result.after)
    console.out.print(f"wrote {out / 'fitted.toml'}, {out / 'report.md'}")


def _residual_table(before: Any, after: Any | None) -> None:
    rows = {
        "final-angle MAE (deg)": "final_mae_deg",
        "angle-trajectory RMSE (deg)": "angle_rmse_deg",
        "tactile field RMSE (pitches)": "tactile_rmse",
        "replays dropped": "dropped",
        "trials": "trials",
    }
    from rich.table import Table

    t = Table(title="held-out residuals", title_justify="left")
    t.add_column("")
    t.add_column("before" if after is not None else "at the recipe's physics")
    if after is not None:
        t.add_column("after")

    def cell(res: Any, k: str) -> str:
        v = getattr(res, k)
        return "-" if v is None else f"{v:.4g}"

    for label, k in rows.items():
        t.add_row(label, cell(before, k), *([cell(after, k)] if after is not None else []))
    console.out.print(t)
    if before.trials and before.dropped == before.trials:
        console.out.print(
            "every replay lost the object: a rig's widths run in the sim at width - "
            "\\[sim.physics] width_offset_mm (its handle across the pads minus the sim's 10 mm; "
            "docs/sysid.md)"
        )


def compare_command(
    data: DatasetArg,
    recipe: RecipeOpt,
    heldout: HeldoutOpt = None,
    same_seeds: SameSeedsOpt = False,
    workers: WorkersOpt = 2,
    json: JsonOpt = False,
) -> None:
    r"""The residuals of the dataset's trials replayed at the recipe's \[sim.physics], without
    fitting: on the held-out objects (--heldout) or, by default, on every trial."""
    import numpy as np

    from swingctl.sysid.fit import residuals, split_objects
    from swingctl.sysid.replay import Processes

    r, trials, _ = _inputs(data, recipe)
    if heldout is not None:
        _, held = split_objects(list(trials.object_id), _heldout(heldout))
        trials = trials.take(np.flatnonzero(np.isin(trials.object_id, held)))
    with Processes(workers) as processes:
        res, _ = residuals(r, r.sim.physics, trials, same_seeds=same_seeds, processes=processes)
    if json:
        console.print_json(res.as_dict())
        return
    _residual_table(res, None)
