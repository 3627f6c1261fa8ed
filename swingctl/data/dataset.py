"""The trial dataset: a folder of Parquet shards and a manifest.

Layout::

    DIR/manifest.json          schema version, recipe and its hash, backend, counts, steps
    DIR/shards/shard-00000.parquet  trials of chunk 0, written atomically (complete or absent)

    DIR/README.md              the dataset card (Hugging Face format), swingctl/data/card.py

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
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from swingctl.common.errors import UserError
from swingctl.data import card
from swingctl.data.schema import (
    MANIFEST,
    READABLE_VERSIONS,
    SCALAR_COLUMNS,
    SCHEMA_VERSION,
    SHARDS,
    SPECIMEN_COLUMNS,
    SWING_COLUMNS,
    SWING_SERIES,
    TENSOR_COLUMNS,
    atomic_write_bytes,
    schema,
    series_array,
    series_numpy,
    shard_files,
    shard_path,
    shard_schema_version,
    tensor_array,
    tensor_numpy,
    upgrade_table,
    write_json,
)

if TYPE_CHECKING:
    from stages.trial import TrialRecord


def write_rows(path: Path, rows: list[dict[str, Any]]) -> None:
    """A list of flat rows as one Parquet file, atomically (reports' per-swing tables)."""
    sink = pa.BufferOutputStream()
    pq.write_table(pa.Table.from_pylist(rows), sink)
    atomic_write_bytes(path, sink.getvalue().to_pybytes())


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
        **swing_series(record),
    }


def swing_series(record: TrialRecord) -> dict[str, np.ndarray | None]:
    """The swing's series (SWING_COLUMNS) of a trial; None where its swing did not run."""
    measured, command = record.stages.get("swing"), record.commands.get("swing")
    if measured is None or command is None:
        return dict.fromkeys(SWING_COLUMNS)
    n = min(len(measured.time_s), command.n_samples)
    return {
        "swing_time_s": measured.time_s[:n],
        "swing_angle_deg": np.rad2deg(measured.object_angle[:n]),
        "swing_command": np.stack(
            [command.wrist_z, command.wrist_angle, command.gripper_width], axis=1
        )[:n],
        "swing_measured": np.stack(
            [measured.wrist_z, measured.wrist_angle, measured.gripper_width], axis=1
        )[:n],
    }


def write_shard(root: Path, chunk: int, rows: list[dict[str, Any]], shake_frames: int) -> None:
    """Write one chunk of trials as a shard, atomically."""
    sch = schema(shake_frames)
    cols: dict[str, pa.Array] = {
        name: pa.array([r[name] for r in rows], type=kind) for name, kind in SCALAR_COLUMNS.items()
    }
    for name in TENSOR_COLUMNS:
        cols[name] = tensor_array(np.stack([np.asarray(r[name], dtype=np.float32) for r in rows]))
    for name, kind in SWING_COLUMNS.items():  # rows made before schema 5 have none: empty
        width = None if name in SWING_SERIES else 3
        cols[name] = series_array([r.get(name) for r in rows], width).cast(kind)
    if Path(root).resolve() not in _migrated:  # a resumed schema-2 dataset: its shards first,
        migrate(root)  # so that all of them share one schema
        _migrated.add(Path(root).resolve())
    _write_table(
        shard_path(root, chunk), pa.Table.from_arrays([cols[f.name] for f in sch], schema=sch)
    )


_migrated: set[Path] = set()  # dataset folders whose shards this process has checked


def mark_migrated(root: Path) -> None:
    """Tell this process that ROOT's shards were migrated already (by the collect driver)."""
    _migrated.add(Path(root).resolve())


def _write_table(path: Path, table: pa.Table) -> None:
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd")
    atomic_write_bytes(path, sink.getvalue().to_pybytes())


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
    if manifest.get("schema_version") == SCHEMA_VERSION:  # never a manifest of 3 over shards of 2
        migrate(root)
    write_json(Path(root) / MANIFEST, manifest)
    card.write(Path(root), manifest, current_engine=current_engine)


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
        tables = [_read_shard(f, columns) for f in files]
        return pa.concat_tables(tables).sort_by("trial_id")
    except (OSError, pa.ArrowException) as exc:
        raise UserError(f"{root}: corrupt shard ({exc})") from None


def read_swings(root: Path | str, columns: list[str] | None = None) -> dict[str, Any]:
    """The swing's series of every trial (schema 5; empty in older shards) beside the scalar
    `columns` (default: all), sorted by trial id: scalars as numpy arrays, each series as a
    list of one float32 array per trial."""
    names = list(SCALAR_COLUMNS) if columns is None else columns
    table = read_table(Path(root), [*dict.fromkeys([*names, *SWING_COLUMNS])])
    out: dict[str, Any] = {n: table.column(n).to_numpy() for n in names}
    out.update({n: series_numpy(table.column(n)) for n in SWING_COLUMNS})
    return out


def _read_shard(path: Path, columns: list[str] | None) -> pa.Table:
    """One shard in the current schema; a swing column an older shard lacks comes empty."""
    if columns is None:
        return upgrade_table(pq.read_table(path))
    have = set(pq.read_schema(path).names)
    table = upgrade_table(pq.read_table(path, columns=[c for c in columns if c in have]))
    for name in columns:
        if name not in have and name in SWING_COLUMNS:
            width = None if name in SWING_SERIES else 3
            empty = series_array([None] * len(table), width).cast(SWING_COLUMNS[name])
            table = table.append_column(name, empty)
    return table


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
