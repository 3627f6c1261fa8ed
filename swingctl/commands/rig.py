"""`swingctl collect` and `swingctl stage NAME`: the rig's stages, alone or as a dataset."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

import typer

from swingctl.commands import render
from swingctl.commands.options import (
    ConnectOpt,
    JsonOpt,
    LevelOpt,
    NoRecordOpt,
    RecipeArg,
    RecordingOpt,
    recipe_recorder,
)
from swingctl.common import console
from swingctl.config.overrides import load_recipe

if TYPE_CHECKING:
    from swingctl.record.recording import Recorder
    from swingctl.rig.collect import CollectRequest, CollectSummary
    from swingctl.rig.pipeline import TrialSpec

BackendOpt = Annotated[
    str | None, typer.Option("--backend", help="sim or hardware (default: the recipe's backend)")
]
DryRunOpt = Annotated[
    bool,
    typer.Option(
        "--dry-run", help="hardware: plan every motion and check every limit; move nothing"
    ),
]
Stage = Literal["grasp", "tilt", "shake", "swing", "reset", "scene"]
DEFAULT_RECIPE = Path("recipes/smoke.toml")
OutDirOpt = Annotated[Path, typer.Option("--out", help="Dataset folder")]
WorkersOpt = Annotated[int, typer.Option(min=1, max=64, help="Worker processes")]
ObjectsOpt = Annotated[
    list[str] | None, typer.Option(help="Object ids, comma-separated or the option repeated")
]
TrialsOpt = Annotated[int | None, typer.Option(help="Override the recipe")]
SeedOverrideOpt = Annotated[int | None, typer.Option(help="Override the recipe's seed")]
ResumeOpt = Annotated[bool, typer.Option(help="Continue the dataset in --out")]
RayOpt = Annotated[
    str | None,
    typer.Option(
        "--ray",
        metavar="ADDRESS",
        help="Run each chunk as a task on this Ray cluster (HOST:PORT or auto); --out "
        "must be a folder every node shares (docs/scale.md)",
    ),
]
StageArg = Annotated[Stage, typer.Argument(help="The stage (scene: write the rig's MJCF)")]
StageRecipeOpt = Annotated[Path, typer.Option("--recipe", help="Recipe TOML file")]
ObjectOpt = Annotated[
    str | None,
    typer.Option("--object", help="Object id (`swingctl objects RECIPE`; default: the first)"),
]
TrialSeedOpt = Annotated[int, typer.Option(help="Trial seed")]
WidthOpt = Annotated[
    float | None, typer.Option(help="Swing width, mm (needed by swing; the recipe's range)")
]
SceneOutOpt = Annotated[Path | None, typer.Option("--out", help="scene: MJCF file to write")]


def register(app: typer.Typer) -> None:
    app.command("collect")(collect_command)
    app.command("stage")(stage_command)


def _object_ids(args: list[str] | None) -> list[str] | None:
    """`--objects a,b --objects c` -> [a, b, c]; none given -> None (every object)."""
    ids = [o.strip() for arg in args or [] for o in arg.split(",") if o.strip()]
    return ids or None


def collect_command(
    recipe: RecipeArg,
    out: OutDirOpt = Path("data/dataset"),
    workers: WorkersOpt = 1,
    objects: ObjectsOpt = None,
    trials_per_object: TrialsOpt = None,
    seed: SeedOverrideOpt = None,
    resume: ResumeOpt = False,
    backend: BackendOpt = None,
    dry_run: DryRunOpt = False,
    recording: RecordingOpt = None,
    no_record: NoRecordOpt = False,
    connect: ConnectOpt = None,
    record_level: LevelOpt = "frames",
    json: JsonOpt = False,
    ray: RayOpt = None,
) -> None:
    """Run grasp, tilt, shake, swing (random width) and reset for every trial of RECIPE."""
    from swingctl.rig.collect import checked_request, connect_ray
    from swingctl.rig.factory import backend_name

    r = load_recipe(recipe, seed=seed, trials_per_object=trials_per_object)
    req, trials = checked_request(
        r, out, workers=workers, objects=_object_ids(objects), resume=resume,
        backend=backend_name(r, backend), ray=ray,
    )  # fmt: skip
    if dry_run:
        return render.show_plan(r, req.backend, None, json)
    connect_ray(req)  # Ray missing or the cluster unreachable: refused before any file
    rec = recipe_recorder(
        "collect", r, recipe, recording, no_record, connect, level=record_level, backend=req.backend
    )
    summary = _collect_shown(req, rec, trials, not json)
    result = summary.as_dict() | {"recording": str(rec.path) if rec.path else None}
    if json:
        return console.print_json(result)
    rows = {k: v for k, v in result.items() if k != "outcomes"}
    rows |= {f"outcome {k}": v for k, v in summary.outcomes.items()}
    console.out.print(console.summary_table(f"collect {r.name}", rows))


def _collect_shown(
    req: CollectRequest, rec: Recorder, trials: list[TrialSpec], show: bool
) -> CollectSummary:
    """`collect` with a progress bar (on a terminal, if `show`); the stage signals, poses and
    frames kept as far as the recorder's level asks for them."""
    from swingctl.rig.collect import collect

    req.keep_stages = rec.enabled
    req.record_poses = req.render_frames = rec.enabled and rec.level == "full"
    with rec, console.progress(show) as bar:
        task = bar.add_task(f"collect {req.recipe.name}", total=len(trials))
        summary = collect(req, rec, on_trials=lambda n: bar.advance(task, n))
        bar.update(task, completed=len(trials))
    return summary


def stage_command(
    name: StageArg,
    recipe: StageRecipeOpt = DEFAULT_RECIPE,
    object_id: ObjectOpt = None,
    seed: TrialSeedOpt = 0,
    width: WidthOpt = None,
    out: SceneOutOpt = None,
    backend_given: BackendOpt = None,
    dry_run: DryRunOpt = False,
    recording: RecordingOpt = None,
    no_record: NoRecordOpt = False,
    connect: ConnectOpt = None,
    record_level: LevelOpt = "frames",
    json: JsonOpt = False,
) -> None:
    """Run one stage alone on one object (after the grasp it needs), or write the scene."""
    from swingctl.rig import stage as stage_run
    from swingctl.rig.factory import backend_name as resolve_backend

    stage_run.check_stage(name)
    r = load_recipe(recipe)
    backend_name = resolve_backend(r, backend_given)
    spec = r.object(object_id) if object_id is not None else r.object_specs()[0]
    if name == "scene":
        stage_run.write_scene(r, spec, out)
        return console.out.print(
            f"wrote {out} ({spec.object_id}); open it with: python -m mujoco.viewer --mjcf {out}"
        )
    w = stage_run.stage_width(r, name, width)
    if dry_run:
        return render.show_plan(r, backend_name, name, json)
    rec = recipe_recorder(
        f"stage-{name}", r, recipe, recording, no_record, connect,
        name=f"{r.name}-{spec.object_id}", seed=seed, level=record_level, backend=backend_name,
    )  # fmt: skip
    result = stage_run.run_stage(r, backend_name, spec, seed, w, name, rec)
    if json:
        console.print_json(result)
    else:
        console.out.print(console.summary_table(f"stage {name}", result))
