"""`swingctl dataset info DIR` and `swingctl dataset migrate DIR`: what a dataset holds, and
its shards and card brought to the current schema.

`info` reads the scalar columns only (never the tensors), so it is quick on a paper-sized
dataset. Heavy modules are imported inside the commands: `swingctl --help` stays light.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

app = typer.Typer(
    name="dataset",
    help="Look into a dataset folder (info), or bring an older one to the current schema.",
    no_args_is_help=True,
)

DirArg = Annotated[Path, typer.Argument(help="A dataset folder (as `swingctl collect` writes)")]
JsonFlag = Annotated[bool, typer.Option("--json", help="Print the results as JSON")]
INFO_COLUMNS = ["object_id", "friction", "mass_kg", "com_m", "moi_kgm2", "width_mm",
                "final_angle_deg", "outcome"]  # fmt: skip


def register(root: typer.Typer) -> None:
    root.add_typer(app, name="dataset")


def _range(values: list[float]) -> list[float] | None:
    finite = [v for v in values if v == v]  # NaN != NaN
    return [min(finite), max(finite)] if finite else None


def _mean(values: list[float]) -> float | None:
    finite = [v for v in values if v == v]
    return sum(finite) / len(finite) if finite else None


def summarise(root: Path) -> dict[str, Any]:
    """Objects, trials per object, outcomes, width and angle ranges, schema, per material."""
    from collections import Counter

    import pyarrow.parquet as pq

    from swingctl import dataset

    manifest = dataset.read_manifest(root)
    files = dataset.shard_files(root)
    rows = (
        dataset.read_table(root, columns=INFO_COLUMNS).to_pydict()
        if files
        else {c: [] for c in ["trial_id", *INFO_COLUMNS]}
    )
    shapes: dict[str, list[int]] = {}
    shard_versions = sorted({dataset.shard_schema_version(f) for f in files})
    if files:
        sch = pq.read_schema(files[0])
        shapes = {n: list(dataset.tensor_shape(sch.field(n).type)) for n in dataset.TENSOR_COLUMNS}
    n = len(rows["trial_id"])
    ok = [rows["outcome"][i] == "ok" for i in range(n)]
    objects: dict[str, dict[str, Any]] = {}
    for i in range(n):
        o = objects.setdefault(
            rows["object_id"][i],
            {
                "material": rows["friction"][i],
                "mass_kg": rows["mass_kg"][i],
                "com_m": rows["com_m"][i],
                "moi_kgm2": rows["moi_kgm2"][i],
                "trials": 0,
                "outcomes": Counter(),
                "_widths": [],
                "_angles": [],
            },
        )
        o["trials"] += 1
        o["outcomes"][rows["outcome"][i]] += 1
        o["_widths"].append(rows["width_mm"][i])
        if ok[i]:
            o["_angles"].append(rows["final_angle_deg"][i])
    materials: dict[str, dict[str, Any]] = {}
    for _, o in sorted(objects.items()):
        m = materials.setdefault(
            o["material"], {"objects": 0, "trials": 0, "ok": 0, "_angles": [], "_widths": []}
        )
        m["objects"] += 1
        m["trials"] += o["trials"]
        m["ok"] += o["outcomes"].get("ok", 0)
        m["_angles"] += o["_angles"]
        m["_widths"] += o["_widths"]
        o["outcomes"] = dict(sorted(o["outcomes"].items()))
        o["width_mm"] = _range(o.pop("_widths"))
        o["final_angle_deg"] = _range(o.pop("_angles"))
    for m in materials.values():
        m["ok_fraction"] = m["ok"] / m["trials"] if m["trials"] else None
        m["mean_final_angle_deg"] = _mean(m["_angles"])
        m["final_angle_deg"] = _range(m.pop("_angles"))
        m["width_mm"] = _range(m.pop("_widths"))
    return {
        "dataset": str(root),
        "schema_version": manifest.get("schema_version"),
        "shard_schema_versions": shard_versions,
        "current_schema_version": dataset.SCHEMA_VERSION,
        "recipe": manifest.get("recipe_name"),
        "backend": manifest.get("backend"),
        "sim_physics": manifest.get("sim_physics"),
        "status": manifest.get("status"),
        "shards": len(files),
        "trials": n,
        "trials_planned": manifest.get("trials_planned"),
        "outcomes": dict(sorted(Counter(rows["outcome"]).items())),
        "width_mm": _range(rows["width_mm"]),
        "final_angle_deg": _range(
            [a for a, k in zip(rows["final_angle_deg"], ok, strict=True) if k]
        ),
        "tensor_shapes": shapes,
        "objects": dict(sorted(objects.items())),
        "materials": dict(sorted(materials.items())),
    }


def _fmt(r: list[float] | None, digits: int = 2) -> str:
    return "-" if r is None else f"{r[0]:.{digits}f}..{r[1]:.{digits}f}"


@app.command("info")
def info_command(path: DirArg, json: JsonFlag = False) -> None:
    """Objects, trials per object, outcomes, width and angle ranges, schema, per material."""
    from rich.table import Table

    from swingctl import console

    s = summarise(path)
    if json:
        console.print_json(s)
        return
    outcomes = ", ".join(f"{k} {v}" for k, v in s["outcomes"].items()) or "-"
    console.out.print(
        console.summary_table(
            f"dataset {path}",
            {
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
            },
        )
    )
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
    console.out.print(objects)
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
    console.out.print(materials)


@app.command("migrate")
def migrate_command(path: DirArg, json: JsonFlag = False) -> None:
    """Rewrite the shards of an older schema in the current one (values bit for bit), then
    the manifest's schema version and the dataset card."""
    from swingctl import console, dataset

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
