"""The trial dataset: a folder of Parquet shards and a manifest.

Layout::

    DIR/manifest.json          schema version, recipe and its hash, backend, counts, steps
    DIR/shards/shard-00000.parquet  trials of chunk 0, written atomically (complete or absent)

One row per trial. `tilt` and `shake` are Arrow fixed-shape tensors, so their shapes are
stated in the schema and plain pyarrow or pandas can read them. Shards are append-only:
a shard is written once, under a temporary name, then renamed into place.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from swingctl.errors import UserError

SCHEMA_VERSION = 2  # 2: contact_mu
_UMASK = os.umask(0)
os.umask(_UMASK)
MANIFEST = "manifest.json"
SHARDS = "shards"
FIELD_SHAPE = (12, 14, 2)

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


def schema(shake_frames: int) -> pa.Schema:
    tensor = pa.fixed_shape_tensor
    fields = [pa.field(name, kind) for name, kind in SCALAR_COLUMNS.items()]
    fields += [
        pa.field("tilt", tensor(pa.float32(), (3, *FIELD_SHAPE))),
        pa.field("shake", tensor(pa.float32(), (shake_frames, *FIELD_SHAPE))),
    ]
    meta = {
        "swingctl.schema_version": str(SCHEMA_VERSION),
        "swingctl.tilt_shape": json.dumps([3, *FIELD_SHAPE]),
        "swingctl.shake_shape": json.dumps([shake_frames, *FIELD_SHAPE]),
        "swingctl.tilt_angles": "field at 0, 20 and 45 degrees",
        "swingctl.field_units": "marker pitches; last axis (dx, dy) on the gel",
    }
    return pa.schema(fields, metadata=meta)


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


def shard_path(root: Path, chunk: int) -> Path:
    return root / SHARDS / f"shard-{chunk:05d}.parquet"


def write_shard(root: Path, chunk: int, rows: list[dict[str, Any]], shake_frames: int) -> None:
    """Write one chunk of trials as a shard, atomically."""
    sch = schema(shake_frames)
    cols: dict[str, pa.Array] = {
        name: pa.array([r[name] for r in rows], type=kind) for name, kind in SCALAR_COLUMNS.items()
    }
    for name in ("tilt", "shake"):
        stacked = np.stack([np.asarray(r[name], dtype=np.float32) for r in rows])
        cols[name] = pa.FixedShapeTensorArray.from_numpy_ndarray(np.ascontiguousarray(stacked))
    table = pa.Table.from_arrays([cols[f.name] for f in sch], schema=sch)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd")
    atomic_write_bytes(shard_path(root, chunk), sink.getvalue().to_pybytes())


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
    manifest = read_json(path, "manifest", f"{root}: not a swingctl dataset (no {MANIFEST})")
    if manifest.get("schema_version") != SCHEMA_VERSION:
        raise UserError(
            f"{path}: schema version {manifest.get('schema_version')!r}, "
            f"this swingctl reads {SCHEMA_VERSION}"
        )
    return manifest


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
    files = sorted((Path(root) / SHARDS).glob("shard-*.parquet"))
    if not files:
        raise UserError(f"{root}: the dataset holds no trials yet")
    if columns is not None and "trial_id" not in columns:
        columns = ["trial_id", *columns]
    try:
        tables = [pq.read_table(f, columns=columns) for f in files]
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
    tilt = table.column("tilt").combine_chunks().to_numpy_ndarray()
    shake = table.column("shake").combine_chunks().to_numpy_ndarray()
    data = Dataset(root, manifest, columns, tilt, shake)
    return data.subset(data["outcome"] == "ok") if only_ok else data
