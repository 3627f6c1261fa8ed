"""`swingctl dataset info`'s summary of a dataset: objects, trials per object, outcomes, width
and angle ranges, schema, per material. It reads the scalar columns only (never the
tensors), so it is quick on a paper-sized dataset."""

from __future__ import annotations

from pathlib import Path
from typing import Any

INFO_COLUMNS = ["object_id", "friction", "mass_kg", "com_m", "moi_kgm2", "width_mm",
                "final_angle_deg", "outcome"]  # fmt: skip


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

    from swingctl.data import dataset, schema

    manifest = dataset.read_manifest(root)
    files = schema.shard_files(root)
    rows = (
        dataset.read_table(root, columns=INFO_COLUMNS).to_pydict()
        if files
        else {c: [] for c in ["trial_id", *INFO_COLUMNS]}
    )
    shapes: dict[str, list[int]] = {}
    shard_versions = sorted({schema.shard_schema_version(f) for f in files})
    if files:
        sch = pq.read_schema(files[0])
        shapes = {n: list(schema.tensor_shape(sch.field(n).type)) for n in schema.TENSOR_COLUMNS}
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
        "current_schema_version": schema.SCHEMA_VERSION,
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
