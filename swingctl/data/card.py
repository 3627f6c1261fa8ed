"""The dataset card: `README.md` in a dataset folder, in the Hugging Face card format.

A YAML header (between `---` lines) that the Hub and `datasets` read: the features of every
column (the same as the shards' `huggingface` schema metadata), the one `train` split and its
files, and the tags; then, for people, what the columns mean and their units, the recipe, the
engine and physics versions, and how the dataset was collected and is loaded. So a dataset
folder can be shared as it is. The YAML is written by hand (no YAML library needed here):
every string is a JSON string, which YAML reads as a double-quoted scalar.
"""

from __future__ import annotations

import json
from importlib import metadata
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from swingctl.data import schema

CARD = "README.md"

# column -> (unit, meaning); every column of the schema has one (a test checks it)
COLUMNS: dict[str, tuple[str, str]] = {
    "trial_id": ("-", "the trial's number in the recipe's plan (unique, 0-based)"),
    "object_id": ("-", "the template object: material-disk mass@position, e.g. foam-7.3g@115mm"),
    "seed": ("-", "the trial's random seed (grasp offset, actuation and marker noise)"),
    "friction": ("-", "the handle's surface material: foam, tape (slick) or plastic"),
    "mu": ("-", "the material's nominal friction coefficient"),
    "mass_kg": ("kg", "the object's mass (handle, pole rack and disk)"),
    "com_m": ("m", "the centre of mass's distance below the grasp point"),
    "moi_kgm2": ("kg m^2", "the moment of inertia about the grasp point"),
    "width_mm": ("mm", "the gripper width chosen for the swing (the control parameter)"),
    "final_angle_deg": ("deg", "the in-hand angle after the swing (the label); NaN: no swing"),
    "outcome": ("-", "ok, dropped (in the swing), dropped_in_exploration or grasp_failed"),
    "grasp_offset_mm": ("mm", "this grasp's random offset from the nominal grasp (sim; NaN on hw)"),
    "contact_mu": ("-", "this grasp's friction coefficient at the pad (sim; NaN on hardware)"),
    "steps": ("-", "simulation steps the trial took (0 on hardware)"),
    "tilt": ("marker pitches", "the marker displacement field (rows, cols, dx/dy) per tilt angle"),
    "shake": ("marker pitches", "the marker displacement field at each frame of the shake"),
    "swing_time_s": ("s", "each swing control sample's time from its start (empty: no swing)"),
    "swing_angle_deg": ("deg", "the in-hand angle at each swing sample, as measured"),
    "swing_command": ("m, rad, m", "per swing sample, told: wrist z, wrist angle, gripper width"),
    "swing_measured": ("m, rad, m", "per swing sample, measured: wrist z, angle, gripper width"),
}  # fmt: skip


def _q(value: object) -> str:
    """A YAML scalar: JSON strings and numbers are valid YAML."""
    return json.dumps(value)


def _yaml_type(kind: pa.DataType, indent: str) -> list[str]:
    """A column's `dtype:`/`list:` lines in the card's `features` list (datasets' YAML form)."""
    if pa.types.is_fixed_size_list(kind):
        inner = kind.value_type
        if pa.types.is_fixed_size_list(inner):
            lines = [f"{indent}list:", *_yaml_type(inner, indent + "  ")]
        else:
            lines = [f"{indent}list: {_q(schema.hf_feature(inner)['dtype'])}"]
        return [*lines, f"{indent}length: {kind.list_size}"]
    if pa.types.is_list(kind):
        inner = kind.value_type
        if pa.types.is_fixed_size_list(inner):
            return [f"{indent}list:", *_yaml_type(inner, indent + "  ")]
        return [f"{indent}list: {_q(schema.hf_feature(inner)['dtype'])}"]
    return [f"{indent}dtype: {_q(schema.hf_feature(kind)['dtype'])}"]


def _versions(manifest: dict[str, Any], current_engine: bool) -> dict[str, str]:
    """Engine and physics versions: the manifest's, else (a card written at collect time)
    the installed engine's."""
    versions = manifest.get("versions")
    recorded: dict[str, Any] = versions if isinstance(versions, dict) else {}
    engine = manifest.get("mujoco_version") or recorded.get("mujoco")
    if engine is None and current_engine and manifest.get("backend") == "sim":
        try:
            engine = metadata.version("mujoco")
        except metadata.PackageNotFoundError:
            engine = None
    physics = manifest.get("sim_physics")
    return {
        "backend": str(manifest.get("backend", "unknown")),
        "mujoco": str(engine) if engine else "not recorded",
        "sim_physics": "not the sim" if physics is None else str(physics),
        "swingctl": str(manifest.get("swingctl_version", "unknown")),
        "schema_version": str(manifest.get("schema_version", schema.SCHEMA_VERSION)),
    }


def render(root: Path, manifest: dict[str, Any], *, current_engine: bool = False) -> str:
    """The card's text for the dataset at `root` (counts from the shards as they are)."""
    files = schema.shard_files(root)
    frames = int(manifest.get("shake_frames") or 0)
    if files and not frames:
        frames = schema.tensor_shape(pq.read_schema(files[0]).field("shake").type)[0]
    sch = schema.schema(frames)
    rows = sum(pq.ParquetFile(f).metadata.num_rows for f in files)
    size = sum(
        pq.ParquetFile(f).metadata.row_group(g).total_byte_size
        for f in files
        for g in range(pq.ParquetFile(f).metadata.num_row_groups)
    )
    download = sum(f.stat().st_size for f in files)
    versions = _versions(manifest, current_engine)
    name = str(manifest.get("recipe_name") or root.name)
    head = [
        "---",
        f"pretty_name: {_q(f'SwingBot tactile swing-up trials: {name}')}",
        "license: other",
        "task_categories:",
        '- "robotics"',
        "tags:",
        *(f"- {_q(t)}" for t in ("tactile", "gelsight", "swing-up", "swingbot", "swingctl")),
        "size_categories:",
        f"- {_q(_size_category(rows))}",
        "configs:",
        '- config_name: "default"',
        "  data_files:",
        '  - split: "train"',
        f"    path: {_q(f'{schema.SHARDS}/*.parquet')}",
        "dataset_info:",
        "  features:",
    ]
    for f in sch:
        head += [f"  - name: {_q(f.name)}", *_yaml_type(f.type, "    ")]
    head += [
        "  splits:",
        '  - name: "train"',
        f"    num_bytes: {size}",
        f"    num_examples: {rows}",
        f"  download_size: {download}",
        f"  dataset_size: {size}",
        "---",
    ]
    return "\n".join(head) + "\n" + _body(manifest, name, rows, frames, versions)


def _size_category(rows: int) -> str:
    for limit, label in ((1_000, "n<1K"), (10_000, "1K<n<10K"), (100_000, "10K<n<100K")):
        if rows < limit:
            return label
    return "100K<n<1M"


def _body(
    manifest: dict[str, Any], name: str, rows: int, frames: int, versions: dict[str, str]
) -> str:
    angles = manifest.get("tilt_angles_deg") or [0.0, 20.0, 45.0]
    shapes = {"tilt": f"{len(angles)} x 12 x 14 x 2", "shake": f"{frames} x 12 x 14 x 2"}
    lines = [
        f"# SwingBot tactile swing-up trials: `{name}`",
        "",
        "Trials of the SwingBot experiment (Wang et al., IROS 2020): a parallel gripper with a",
        "GelSight finger holds an object by its handle, tilts and shakes it, then swings it up",
        "with a chosen gripper width. One row per trial: the object and its properties, the",
        "tactile marker fields of the exploration, the width and the final in-hand angle.",
        f"Collected by swingctl with `swingctl collect` on the `{versions['backend']}` backend.",
        "",
        "## Columns",
        "",
        "| column | type | unit | meaning |",
        "|---|---|---|---|",
    ]
    for f in schema.schema(frames):
        kind = f"float32, {shapes[f.name]}" if f.name in shapes else str(f.type)
        unit, meaning = COLUMNS.get(f.name, ("-", ""))
        lines.append(f"| `{f.name}` | {kind} | {unit} | {meaning} |")
    angle_text = ", ".join(f"{a:g}" for a in angles)
    lines += [
        "",
        f"`tilt` holds the field at the tilt angles {angle_text} deg (the first is upright),",
        "each averaged over the end of its hold; `shake` the field at every frame of the shake.",
        "A field is 12 rows x 14 columns of markers, the last axis the marker's (dx, dy) on the",
        "gel in marker pitches. Tensors are nested fixed-size lists of float32.",
        "",
        "## Versions and collection",
        "",
        "| | |",
        "|---|---|",
        f"| recipe | `{name}` (hash `{manifest.get('recipe_hash', '?')}`) |",
        f"| backend | {versions['backend']} |",
        f"| MuJoCo | {versions['mujoco']} |",
        f"| sim physics version | {versions['sim_physics']} |",
        f"| swingctl | {versions['swingctl']} |",
        f"| dataset schema version | {versions['schema_version']} |",
        f"| trials | {rows} of {manifest.get('trials_planned', '?')} planned"
        f" ({manifest.get('status', '?')}) |",
        f"| outcomes | {_outcomes(manifest)} |",
        "",
        "Collection is deterministic for a given recipe and seed on the sim backend: the same",
        "command reproduces the same rows bit for bit (same MuJoCo and physics versions).",
        "",
        "```",
        f"swingctl collect RECIPE.toml --out {name}",
        f"swingctl dataset info {name}",
        f"swingctl view {name}",
        "```",
        "",
        "## Loading",
        "",
        "```python",
        "import datasets, polars, duckdb, pyarrow.parquet as pq",
        'ds = datasets.load_dataset("parquet", data_files="shards/*.parquet", split="train")',
        'tilt = ds.with_format("numpy")["tilt"]  # (N, 3, 12, 14, 2) float32',
        'df = polars.read_parquet("shards/*.parquet")  # tilt: Array(Float32, (3, 12, 14, 2))',
        "duckdb.sql(\"select object_id, avg(final_angle_deg) from 'shards/*.parquet' group by 1\")",
        'table = pq.read_table("shards")',
        "```",
        "",
        "## Recipe",
        "",
        "```json",
        json.dumps(manifest.get("recipe", {}), indent=2, sort_keys=True),
        "```",
        "",
    ]
    return "\n".join(lines)


def _outcomes(manifest: dict[str, Any]) -> str:
    outcomes = manifest.get("outcomes") or {}
    return ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())) or "not counted yet"


def write(root: Path, manifest: dict[str, Any], *, current_engine: bool = True) -> Path:
    """Write the card beside the manifest, atomically."""
    path = Path(root) / CARD
    text = render(Path(root), manifest, current_engine=current_engine)
    schema.atomic_write_bytes(path, text.encode())
    return path
