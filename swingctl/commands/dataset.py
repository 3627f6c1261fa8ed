"""`swingctl dataset info DIR`, `swingctl dataset migrate DIR` and `swingctl dataset export DIR`:
what a dataset holds, its shards and card brought to the current schema, and the dataset in
another format (LeRobotDataset v3.0: swingctl/export/lerobot.py).

`info` reads the scalar columns only (never the tensors; swingctl/data/summary.py), so it
is quick on a paper-sized dataset. Heavy modules are imported inside the commands:
`swingctl --help` stays light.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import typer

if TYPE_CHECKING:
    from rich.table import Table

app = typer.Typer(
    name="dataset",
    help="Look into a dataset folder (info), bring an older one to the current schema (migrate), "
    "or write it in another format (export).",
    no_args_is_help=True,
)

DirArg = Annotated[Path, typer.Argument(help="A dataset folder (as `swingctl collect` writes)")]
JsonFlag = Annotated[bool, typer.Option("--json", help="Print the results as JSON")]


def register(root: typer.Typer) -> None:
    root.add_typer(app, name="dataset")


def _fmt(r: list[float] | None, digits: int = 2) -> str:
    return "-" if r is None else f"{r[0]:.{digits}f}..{r[1]:.{digits}f}"


@app.command("info")
def info_command(path: DirArg, json: JsonFlag = False) -> None:
    """Objects, trials per object, outcomes, width and angle ranges, schema, per material."""
    from swingctl.common import console
    from swingctl.data.summary import summarise

    s = summarise(path)
    if json:
        console.print_json(s)
        return
    console.out.print(console.summary_table(f"dataset {path}", _overview(s)))
    console.out.print(_objects_table(s))
    console.out.print(_materials_table(s))


def _overview(s: dict[str, Any]) -> dict[str, Any]:
    outcomes = ", ".join(f"{k} {v}" for k, v in s["outcomes"].items()) or "-"
    return {
        "recipe": s["recipe"],
        "backend": s["backend"],
        "sim physics": s["sim_physics"],
        "schema": f"{s['schema_version']} (shards {s['shard_schema_versions']}, "
        f"current {s['current_schema_version']})",
        "status": s["status"],
        "trials": f"{s['trials']} of {s['trials_planned']} in {s['shards']} shards",
        "outcomes": outcomes,
        "width (mm)": _fmt(s["width_mm"]),
        "final angle, ok (deg)": _fmt(s["final_angle_deg"], 1),
        **{f"{k} shape": " x ".join(map(str, v)) for k, v in s["tensor_shapes"].items()},
    }


def _objects_table(s: dict[str, Any]) -> Table:
    from rich.table import Table

    objects = Table(title="Objects", title_justify="left")
    for col in ("object", "material", "mass g", "com mm", "moi g m^2", "trials", "outcomes",
                "width mm", "final angle deg"):  # fmt: skip
        objects.add_column(col)
    for oid, o in s["objects"].items():
        objects.add_row(
            oid,
            o["material"],
            f"{o['mass_kg'] * 1e3:.1f}",
            f"{o['com_m'] * 1e3:.0f}",
            f"{o['moi_kgm2'] * 1e3:.3f}",
            str(o["trials"]),
            ", ".join(f"{k} {v}" for k, v in o["outcomes"].items()),
            _fmt(o["width_mm"]),
            _fmt(o["final_angle_deg"], 1),
        )
    return objects


def _materials_table(s: dict[str, Any]) -> Table:
    from rich.table import Table

    materials = Table(title="Per material", title_justify="left")
    for col in ("material", "objects", "trials", "ok", "mean final angle deg", "final angle deg"):
        materials.add_column(col)
    for name, m in s["materials"].items():
        mean = m["mean_final_angle_deg"]
        materials.add_row(
            name,
            str(m["objects"]),
            str(m["trials"]),
            str(m["ok"]),
            "-" if mean is None else f"{mean:.1f}",
            _fmt(m["final_angle_deg"], 1),
        )
    return materials


@app.command("migrate")
def migrate_command(path: DirArg, json: JsonFlag = False) -> None:
    """Rewrite the shards of an older schema in the current one (values bit for bit), then
    the manifest's schema version and the dataset card."""
    from swingctl.common import console
    from swingctl.data import dataset

    manifest = dataset.read_manifest(path)
    rewritten = dataset.migrate(path)
    old = manifest.get("schema_version")
    manifest["schema_version"] = dataset.SCHEMA_VERSION
    if old != dataset.SCHEMA_VERSION:
        manifest.setdefault("migrated_from_schema_version", old)
    dataset.write_manifest(path, manifest, current_engine=False)  # not the collect's engine
    result = {
        "dataset": str(path),
        "from_schema_version": old,
        "schema_version": dataset.SCHEMA_VERSION,
        "shards_rewritten": len(rewritten),
    }
    if json:
        console.print_json(result)
    else:
        console.out.print(console.summary_table(f"migrated {path}", result))


@app.command("export")
def export_command(
    path: DirArg,
    out: Annotated[Path, typer.Option("--out", help="The exported dataset's folder")],
    format: Annotated[
        Literal["lerobot"], typer.Option("--format", help="lerobot: LeRobotDataset v3.0")
    ] = "lerobot",
    force: Annotated[
        bool, typer.Option("--force", help="Replace OUT if it exists (once the export is done)")
    ] = False,
    resume: Annotated[
        bool,
        typer.Option("--resume", help="Continue an interrupted export of the same dataset"),
    ] = False,
    json: JsonFlag = False,
) -> None:
    """Write the dataset as a LeRobotDataset (v3.0): one episode per trial, a frame per tactile
    read; atomic (OUT appears complete or not at all) and resumable."""
    from swingctl.common import console
    from swingctl.export import lerobot

    with console.progress() as bar:
        task = bar.add_task("export", total=None)
        summary = lerobot.export(
            path,
            out,
            force=force,
            resume=resume,
            on_start=lambda n: bar.update(task, total=n),
            on_episodes=lambda n: bar.advance(task, n),
        )
    if json:
        console.print_json(summary)
        return
    rows = dict(summary)
    rows["bytes"] = (
        f"{summary['bytes'] / 1e6:.1f} MB (dataset {summary['source_bytes'] / 1e6:.1f} MB)"
    )
    rows.pop("source_bytes")
    rows["skipped_trials"] = (
        ", ".join(f"{k} {v}" for k, v in summary["skipped_trials"].items()) or "-"
    )
    console.out.print(console.summary_table(f"exported {path} to {out}", rows))
