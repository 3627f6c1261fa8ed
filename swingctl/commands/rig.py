"""`swingctl collect` and `swingctl stage NAME`: the rig's stages, alone or as a dataset."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from swingctl import console
from swingctl.commands.options import (
    ConnectOpt,
    JsonOpt,
    LevelOpt,
    NoRecordOpt,
    RecordingOpt,
    recipe_recorder,
)
from swingctl.errors import UserError

BackendOpt = typer.Option("--backend", help="sim or hardware (default: the recipe's backend)")
DryRunOpt = typer.Option(
    "--dry-run", help="hardware: plan every motion and check every limit; move nothing"
)
STAGES = ("grasp", "tilt", "shake", "swing", "reset", "scene")
Stage = Literal["grasp", "tilt", "shake", "swing", "reset", "scene"]
DEFAULT_RECIPE = Path("recipes/smoke.toml")


def load_recipe(path: Path, *, seed: int | None = None, trials_per_object: int | None = None):
    from swingctl import recipe as recipes

    r = recipes.load(path)
    update = {}
    if seed is not None:
        update["seed"] = seed
    if trials_per_object is not None:
        if trials_per_object < 1:
            raise UserError("--trials-per-object must be at least 1")
        update["trials_per_object"] = trials_per_object
    return recipes.from_dict({**r.as_dict(), **update}, str(path)) if update else r


def register(app: typer.Typer) -> None:
    app.command("collect")(collect_command)
    app.command("stage")(stage_command)


def _object_ids(args: list[str] | None) -> list[str] | None:
    """`--objects a,b --objects c` -> [a, b, c]; none given -> None (every object)."""
    ids = [o.strip() for arg in args or [] for o in arg.split(",") if o.strip()]
    return ids or None


def collect_command(
    recipe: Annotated[Path, typer.Argument(help="Recipe TOML file")],
    out: Annotated[Path, typer.Option("--out", help="Dataset folder")] = Path("data/dataset"),
    workers: Annotated[int, typer.Option(min=1, max=64, help="Worker processes")] = 1,
    objects: Annotated[
        list[str] | None,
        typer.Option(help="Object ids, comma-separated or the option repeated"),
    ] = None,
    trials_per_object: Annotated[int | None, typer.Option(help="Override the recipe")] = None,
    seed: Annotated[int | None, typer.Option(help="Override the recipe's seed")] = None,
    resume: Annotated[bool, typer.Option(help="Continue the dataset in --out")] = False,
    backend: Annotated[str | None, BackendOpt] = None,
    dry_run: Annotated[bool, DryRunOpt] = False,
    recording: RecordingOpt = None,
    no_record: NoRecordOpt = False,
    connect: ConnectOpt = None,
    record_level: LevelOpt = "frames",
    json: JsonOpt = False,
    ray: Annotated[
        str | None,
        typer.Option(
            "--ray",
            metavar="ADDRESS",
            help="Run each chunk as a task on this Ray cluster (HOST:PORT or auto); --out "
            "must be a folder every node shares (docs/scale.md)",
        ),
    ] = None,
) -> None:
    """Run grasp, tilt, shake, swing (random width) and reset for every trial of RECIPE."""
    from swingctl.backend_factory import backend_name
    from swingctl.collect import CollectRequest, check_output, collect, selected_trials

    r = load_recipe(recipe, seed=seed, trials_per_object=trials_per_object)
    backend = backend_name(r, backend)
    req = CollectRequest(
        recipe=r,
        out=out,
        workers=workers,
        objects=_object_ids(objects),
        resume=resume,
        backend=backend,
        ray=ray,
    )
    trials = selected_trials(r, req.objects)  # validates --objects before anything runs
    check_output(req)  # refuses a folder holding something else before anything runs
    if dry_run:
        return show_plan(r, backend, None, json)
    if ray is not None:  # Ray missing or the cluster unreachable: refused before any file
        from swingctl import ray_collect

        ray_collect.connect(ray)
    rec = recipe_recorder(
        "collect", r, recipe, recording, no_record, connect, level=record_level, backend=backend
    )
    req.keep_stages = rec.enabled
    req.record_poses = req.render_frames = rec.enabled and rec.level == "full"
    with rec, console.progress(not json) as bar:
        task = bar.add_task(f"collect {r.name}", total=len(trials))
        summary = collect(req, rec, on_trials=lambda n: bar.advance(task, n))
        bar.update(task, completed=len(trials))
    result = summary.as_dict() | {"recording": str(rec.path) if rec.path else None}
    if json:
        console.print_json(result)
        return
    rows = {k: v for k, v in result.items() if k != "outcomes"}
    rows |= {f"outcome {k}": v for k, v in summary.outcomes.items()}
    console.out.print(console.summary_table(f"collect {r.name}", rows))


def show_plan(r, backend: str, stage: str | None, as_json: bool) -> None:
    """--dry-run: the trial's motions on the rig, planned and checked, nothing moved."""
    if backend != "hardware":
        raise UserError("--dry-run plans the real rig's motions; it needs --backend hardware")
    from swingctl.backend_factory import hardware_plan
    from swingctl.commands.hw import print_plan

    print_plan(hardware_plan(r, stage), r.name, as_json)


def _stage_result(name: str, record) -> dict:
    """What `stage NAME` prints of the trial that ran it."""
    grasp = record.stages["grasp"]
    if name == "grasp":
        return {"in_hand": grasp.in_hand, "width_mm": float(grasp.gripper_width[-1] * 1000)}
    if name in ("tilt", "shake"):
        import numpy as np

        fields = getattr(record.exploration, name)
        mag = np.linalg.norm(fields, axis=-1)
        measured = record.stages.get(name, grasp)
        return {
            "frames": int(len(fields)),
            "mean_displacement": [round(float(x), 5) for x in mag.mean(axis=(1, 2))],
            "in_hand": measured.in_hand,
        }
    if name == "swing":
        return {
            "width_mm": record.width_mm,
            "final_angle_deg": record.final_angle_deg,
            "outcome": record.outcome,
        }
    return {"reached_box": record.reached_box}


def stage_command(
    name: Annotated[Stage, typer.Argument(help="The stage (scene: write the rig's MJCF)")],
    recipe: Annotated[Path, typer.Option("--recipe", help="Recipe TOML file")] = DEFAULT_RECIPE,
    object_id: Annotated[
        str | None,
        typer.Option("--object", help="Object id (`swingctl objects RECIPE`; default: the first)"),
    ] = None,
    seed: Annotated[int, typer.Option(help="Trial seed")] = 0,
    width: Annotated[
        float | None, typer.Option(help="Swing width, mm (needed by swing; the recipe's range)")
    ] = None,
    out: Annotated[Path | None, typer.Option("--out", help="scene: MJCF file to write")] = None,
    backend_given: Annotated[str | None, BackendOpt] = None,
    dry_run: Annotated[bool, DryRunOpt] = False,
    recording: RecordingOpt = None,
    no_record: NoRecordOpt = False,
    connect: ConnectOpt = None,
    record_level: LevelOpt = "frames",
    json: JsonOpt = False,
) -> None:
    """Run one stage alone on one object (after the grasp it needs), or write the scene."""
    from stages import trial
    from swingctl.backend_factory import backend_name as resolve_backend
    from swingctl.backend_factory import make_backend
    from swingctl.dataset import trial_row

    if name not in STAGES:
        raise UserError(f"unknown stage {name!r} (one of: {', '.join(STAGES)})")
    r = load_recipe(recipe)
    backend_name = resolve_backend(r, backend_given)
    spec = r.object(object_id) if object_id is not None else r.object_specs()[0]
    object_id = spec.object_id
    if name == "scene":
        return _write_scene(r, spec, out)
    lo, hi = r.swing.width_range_mm
    if name == "swing" and width is None:
        raise UserError(f"stage swing needs --width MM (the recipe's range is {lo:g}-{hi:g} mm)")
    w = (lo + hi) / 2 if width is None else width
    if name == "swing" and not lo <= w <= hi:
        raise UserError(f"--width {w:g} mm is outside the recipe's range {lo:g}-{hi:g} mm")
    if dry_run:
        return show_plan(r, backend_name, name, json)
    rec = recipe_recorder(
        f"stage-{name}",
        r,
        recipe,
        recording,
        no_record,
        connect,
        name=f"{r.name}-{object_id}",
        seed=seed,
        level=record_level,
        backend=backend_name,
    )
    full = rec.enabled and rec.level == "full"
    with make_backend(r, backend_name, record_poses=full, render_frames=full) as backend:
        record = trial.run(backend, r, spec, seed, w, only={"grasp", name})
    result = {"stage": name, "object_id": object_id, "seed": seed}
    result |= _stage_result(name, record)
    with rec:
        rec.log_trial(trial_row(record), record.stages)
    result["recording"] = str(rec.path) if rec.path else None
    if json:
        console.print_json(result)
    else:
        console.out.print(console.summary_table(f"stage {name}", result))


def _write_scene(r, spec, out: Path | None) -> None:
    import mujoco

    from backends.sim import rig

    if out is None:
        raise UserError("stage scene needs --out FILE.xml")
    if out.exists():
        raise UserError(f"{out}: exists; not overwriting")
    model = rig.compile_model(spec)
    out.parent.mkdir(parents=True, exist_ok=True)
    mujoco.mj_saveLastXML(str(out), model)
    console.out.print(
        f"wrote {out} ({spec.object_id}); open it with: python -m mujoco.viewer --mjcf {out}"
    )
