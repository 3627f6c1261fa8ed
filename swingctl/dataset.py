"""The trial dataset: a folder of Parquet shards and a manifest.

Layout::

    DIR/manifest.json          schema version, recipe and its hash, backend, counts, steps
    DIR/shards/shard-00000.parquet  trials of chunk 0, written atomically (complete or absent)

    DIR/README.md              the dataset card (Hugging Face format), swingctl/dataset_card.py

One row per trial. `tilt` and `shake` are nested fixed-size lists of float32 (schema 3), so
their shapes are stated in the Arrow schema itself and every reader opens them without custom
code: pyarrow, pandas, Polars (an `Array` column), DuckDB (`FLOAT[][][][]`) and Hugging Face
`datasets` (`List(..., length=n)` features, also declared in the shard's `huggingface`
metadata). Schema 2 stored them as Arrow fixed-shape tensor extensions, which `datasets`
cannot open; such shards are read as they are and rewritten to schema 3 (`migrate`) before a
resumed collect adds shards of the new schema. Shards are append-only: a shard is written
once, under a temporary name, then renamed into place.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from backends.base import FIELD_COLS, FIELD_ROWS
from swingctl.errors import UserError

if TYPE_CHECKING:
    from stages.trial import TrialRecord

SCHEMA_VERSION = 4  # 2: contact_mu; 3: tensors as nested fixed-size lists; 4: the specimen
READABLE_VERSIONS = (2, 3, 4)  # older ones are read as they are and migrated on resume
_UMASK = os.umask(0)
os.umask(_UMASK)
MANIFEST = "manifest.json"
SHARDS = "shards"

SCALAR_COLUMNS: dict[str, pa.DataType] = {
    "trial_id": pa.int64(),
    "object_id": pa.string(),
    "seed": pa.int64(),
    "friction": pa.string(),
    "mu": pa.float64(),
    "mass_kg": pa.float64(),
    "com_m": pa.float64(),
    "moi_kgm2": pa.float64(),
    "width_mm": pa.float64(),
    "final_angle_deg": pa.float64(),
    "outcome": pa.string(),
    "grasp_offset_mm": pa.float64(),
    "contact_mu": pa.float64(),  # this grasp's friction (sim; NaN on hardware)
    "steps": pa.int64(),
}
# The object as built (schema 4): the columns above hold its nominal description (what pp is
# given, as the paper gave it), these what the sim's specimen really is; NaN on hardware and
# in older shards.
SPECIMEN_COLUMNS = {
    "actual_mu": "mu",
    "actual_mass_kg": "mass_kg",
    "actual_com_m": "com_m",
    "actual_moi_kgm2": "moi_kgm2",
    "actual_handle_thickness_m": "handle_thickness_m",
}
SCALAR_COLUMNS.update({name: pa.float64() for name in SPECIMEN_COLUMNS})


TENSOR_COLUMNS = ("tilt", "shake")
_HF_DTYPES = {pa.int64(): "int64", pa.string(): "string", pa.float64(): "float64"}


def tensor_type(shape: tuple[int, ...]) -> pa.DataType:
    """float32 values nested in fixed-size lists, outermost first: (3, 12, 14, 2) is a list
    of 3 lists of 12 lists of 14 lists of 2 floats."""
    kind: pa.DataType = pa.float32()
    for size in reversed(shape):
        kind = pa.list_(kind, size)
    return kind


def tensor_array(values: np.ndarray) -> pa.FixedSizeListArray:
    """(N, *shape) float32 values as one nested fixed-size list array of N rows."""
    values = np.ascontiguousarray(values, np.float32)
    arr: pa.Array = pa.array(values.reshape(-1))
    for size in reversed(values.shape[1:]):
        arr = pa.FixedSizeListArray.from_arrays(arr, size)
    return arr


def tensor_shape(kind: pa.DataType) -> tuple[int, ...]:
    """The per-row shape of a tensor column type, in either schema's layout."""
    if isinstance(kind, pa.FixedShapeTensorType):
        return tuple(kind.shape)
    shape = []
    while pa.types.is_fixed_size_list(kind):
        shape.append(kind.list_size)
        kind = kind.value_type
    return tuple(shape)


def tensor_numpy(column: pa.ChunkedArray | pa.Array) -> np.ndarray:
    """A tensor column as an (N, *shape) float32 array, from either schema's layout (nested
    fixed-size lists, or schema 2's fixed-shape tensor extension)."""
    arr = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    if isinstance(arr.type, pa.FixedShapeTensorType):
        return arr.to_numpy_ndarray()
    n, shape = len(arr), []
    while pa.types.is_fixed_size_list(arr.type):
        shape.append(arr.type.list_size)
        arr = arr.flatten()  # honours the array's offset, unlike .values
    if not pa.types.is_float32(arr.type):
        raise UserError(f"a tensor column of {column.type}, not float32 in fixed-size lists")
    return arr.to_numpy(zero_copy_only=False).reshape(n, *shape)


def hf_feature(kind: pa.DataType) -> dict[str, Any]:
    """The Hugging Face `datasets` feature (its `Features.to_dict` form) of a column type."""
    if pa.types.is_fixed_size_list(kind):
        return {"feature": hf_feature(kind.value_type), "length": kind.list_size, "_type": "List"}
    if pa.types.is_float32(kind):
        return {"dtype": "float32", "_type": "Value"}
    return {"dtype": _HF_DTYPES[kind], "_type": "Value"}


def schema(shake_frames: int) -> pa.Schema:
    fields = [pa.field(name, kind) for name, kind in SCALAR_COLUMNS.items()]
    fields += [
        pa.field("tilt", tensor_type((3, FIELD_ROWS, FIELD_COLS, 2))),
        pa.field("shake", tensor_type((shake_frames, FIELD_ROWS, FIELD_COLS, 2))),
    ]
    features = {f.name: hf_feature(f.type) for f in fields}
    meta = {
        "swingctl.schema_version": str(SCHEMA_VERSION),
        "swingctl.tilt_shape": json.dumps([3, FIELD_ROWS, FIELD_COLS, 2]),
        "swingctl.shake_shape": json.dumps([shake_frames, FIELD_ROWS, FIELD_COLS, 2]),
        "swingctl.tilt_angles": "field at 0, 20 and 45 degrees",
        "swingctl.field_units": "marker pitches; last axis (dx, dy) on the gel",
        # what `datasets.load_dataset("parquet", ...)` takes as the features
        "huggingface": json.dumps({"info": {"features": features}}),
    }
    return pa.schema(fields, metadata=meta)


def shard_schema_version(path: Path) -> int:
    """2 for a shard that stores fixed-shape tensor extensions, else what it says."""
    sch = pq.read_schema(path)
    if isinstance(sch.field("tilt").type, pa.FixedShapeTensorType):
        return 2
    return int((sch.metadata or {}).get(b"swingctl.schema_version", SCHEMA_VERSION))


def upgrade_table(table: pa.Table) -> pa.Table:
    """A shard's table in the current schema: tensors as nested fixed-size lists, the specimen
    columns NaN where an older shard has none."""
    for name in SPECIMEN_COLUMNS:
        if name not in table.column_names and "tilt" in table.column_names:  # a whole shard
            table = table.append_column(name, pa.array(np.full(len(table), np.nan)))
    for name in TENSOR_COLUMNS:
        if name in table.column_names and isinstance(
            table.schema.field(name).type, pa.FixedShapeTensorType
        ):
            i = table.column_names.index(name)
            table = table.set_column(i, name, tensor_array(tensor_numpy(table.column(name))))
    return table


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write `data` to `path` so that a reader sees the old file or the new one, never half."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp makes 0600; a dataset is for sharing
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(path: Path, payload: dict[str, Any]) -> None:
    atomic_write_bytes(path, (json.dumps(payload, indent=2, sort_keys=True) + "\n").encode())


def write_rows(path: Path, rows: list[dict[str, Any]]) -> None:
    """A list of flat rows as one Parquet file, atomically (reports' per-swing tables)."""
    sink = pa.BufferOutputStream()
    pq.write_table(pa.Table.from_pylist(rows), sink)
    atomic_write_bytes(path, sink.getvalue().to_pybytes())


def shard_path(root: Path, chunk: int) -> Path:
    return root / SHARDS / f"shard-{chunk:05d}.parquet"


def trial_row(record: TrialRecord) -> dict[str, Any]:
    """The dataset row of a trial (SCALAR_COLUMNS and TENSOR_COLUMNS): the one place a row is
    made."""
    obj, state = record.object, record.state
    return {
        "trial_id": record.trial_id,
        "object_id": obj.object_id,
        "seed": record.seed,
        "friction": obj.material,
        "mu": obj.mu,
        "mass_kg": obj.mass_kg,
        "com_m": obj.com_m,
        "moi_kgm2": obj.moi_kgm2,
        "width_mm": record.width_mm,
        "final_angle_deg": record.final_angle_deg,
        "outcome": record.outcome,
        "grasp_offset_mm": float(state.grasp_offset_mm),
        "contact_mu": float(state.contact_mu),
        "steps": state.steps,
        **{
            col: float("nan") if state.actual is None else float(getattr(state.actual, attr))
            for col, attr in SPECIMEN_COLUMNS.items()
        },
        "tilt": record.exploration.tilt,
        "shake": record.exploration.shake,
    }


def write_shard(root: Path, chunk: int, rows: list[dict[str, Any]], shake_frames: int) -> None:
    """Write one chunk of trials as a shard, atomically."""
    sch = schema(shake_frames)
    cols: dict[str, pa.Array] = {
        name: pa.array([r[name] for r in rows], type=kind) for name, kind in SCALAR_COLUMNS.items()
    }
    for name in TENSOR_COLUMNS:
        cols[name] = tensor_array(np.stack([np.asarray(r[name], dtype=np.float32) for r in rows]))
    if Path(root).resolve() not in _migrated:  # a resumed schema-2 dataset: its shards first,
        migrate(root)  # so that all of them share one schema
        _migrated.add(Path(root).resolve())
    _write_table(
        shard_path(root, chunk), pa.Table.from_arrays([cols[f.name] for f in sch], schema=sch)
    )


_migrated: set[Path] = set()  # dataset folders whose shards this process has checked


def _write_table(path: Path, table: pa.Table) -> None:
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd")
    atomic_write_bytes(path, sink.getvalue().to_pybytes())


def shard_files(root: Path) -> list[Path]:
    return sorted((Path(root) / SHARDS).glob("shard-*.parquet"))


def migrate(root: Path) -> list[Path]:
    """Rewrite every shard of an older schema in the current one (values bit for bit, each
    shard atomically: a reader sees the old shard or the new one); return those rewritten."""
    done = []
    for path in shard_files(root):
        if shard_schema_version(path) == SCHEMA_VERSION:
            continue
        table = upgrade_table(pq.read_table(path))
        frames = table.schema.field("shake").type.list_size
        _write_table(path, table.select([f.name for f in schema(frames)]).cast(schema(frames)))
        done.append(path)
    return done


def completed_chunks(root: Path) -> set[int]:
    """Chunks whose shard is in place (a shard is never half-written)."""
    folder = root / SHARDS
    if not folder.is_dir():
        return set()
    return {int(p.stem.split("-")[1]) for p in folder.glob("shard-*.parquet")}


def read_json(path: Path, what: str, missing: str) -> Any:
    """A JSON file's content, or a UserError that says `missing` or why it is unreadable."""
    if not path.is_file():
        raise UserError(missing)
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: unreadable {what} ({exc})") from None


def read_manifest(root: Path) -> dict[str, Any]:
    path = Path(root) / MANIFEST
    if not Path(root).is_dir():
        raise UserError(f"{root}: no such dataset folder")
    manifest = read_json(path, "manifest", f"{root}: not a swingctl dataset (no {MANIFEST})")
    if not isinstance(manifest, dict):
        raise UserError(f"{path}: not a swingctl dataset manifest")
    if manifest.get("schema_version") not in READABLE_VERSIONS:
        raise UserError(
            f"{path}: dataset schema version {manifest.get('schema_version')!r}; this swingctl "
            f"reads versions {', '.join(map(str, READABLE_VERSIONS))}"
        )
    return manifest


def write_manifest(root: Path, manifest: dict[str, Any], *, current_engine: bool = True) -> None:
    """The manifest, then the dataset card beside it (README.md) from it and the shards;
    `current_engine`: the installed MuJoCo collected it (the card names its version where the
    manifest does not)."""
    from swingctl import dataset_card

    if manifest.get("schema_version") == SCHEMA_VERSION:  # never a manifest of 3 over shards of 2
        migrate(root)
    write_json(Path(root) / MANIFEST, manifest)
    dataset_card.write(Path(root), manifest, current_engine=current_engine)


@dataclass
class Dataset:
    """A loaded dataset: scalar columns as numpy arrays, and the tensors."""

    root: Path
    manifest: dict[str, Any]
    columns: dict[str, np.ndarray]
    tilt: np.ndarray  # (N, 3, 12, 14, 2) float32
    shake: np.ndarray  # (N, T, 12, 14, 2) float32

    def __len__(self) -> int:
        return len(self.columns["trial_id"])

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def subset(self, mask: np.ndarray) -> Dataset:
        return Dataset(
            self.root,
            self.manifest,
            {k: v[mask] for k, v in self.columns.items()},
            self.tilt[mask],
            self.shake[mask],
        )


def read_table(root: Path, columns: list[str] | None = None) -> pa.Table:
    """Every shard as one table sorted by trial id (`columns`: just those, e.g. no tensors)."""
    files = shard_files(root)
    if not files:
        raise UserError(f"{root}: the dataset holds no trials yet")
    if columns is not None and "trial_id" not in columns:
        columns = ["trial_id", *columns]
    try:
        tables = [upgrade_table(pq.read_table(f, columns=columns)) for f in files]
        return pa.concat_tables(tables).sort_by("trial_id")
    except (OSError, pa.ArrowException) as exc:
        raise UserError(f"{root}: corrupt shard ({exc})") from None


def load(root: Path | str, *, only_ok: bool = False) -> Dataset:
    """Load a whole dataset; `only_ok` keeps the trials whose object stayed in hand."""
    root = Path(root)
    manifest = read_manifest(root)
    table = read_table(root)
    missing = {*SCALAR_COLUMNS, "tilt", "shake"} - set(table.column_names)
    if missing:
        raise UserError(f"{root}: dataset lacks columns {sorted(missing)}")
    columns = {name: table.column(name).to_numpy() for name in SCALAR_COLUMNS}
    tilt = tensor_numpy(table.column("tilt"))
    shake = tensor_numpy(table.column("shake"))
    data = Dataset(root, manifest, columns, tilt, shake)
    return data.subset(data["outcome"] == "ok") if only_ok else data
