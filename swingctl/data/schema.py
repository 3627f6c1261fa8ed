"""The dataset's schema: its columns, the Parquet types of its tensors, shard paths, atomic writes.

What every reader and writer of a dataset agrees on (dataset.py writes and reads rows,
card.py describes them); it imports no other module of the dataset.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from backends.base import FIELD_COLS, FIELD_ROWS
from swingctl.common.errors import UserError

# 2: contact_mu; 3: tensors as nested fixed-size lists; 4: the specimen; 5: the swing's series
SCHEMA_VERSION = 5
READABLE_VERSIONS = (2, 3, 4, 5)  # older ones are read as they are and migrated on resume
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
# The swing as a fit needs it (schema 5): one value per control sample of the swing, as many as
# it had (empty where no swing ran, and in older shards). The command is what the robot was
# told (the stage's trajectory), the measurement what its joints did; both (wrist_z m,
# wrist_angle rad, gripper_width m). The angle is the in-hand angle as measured (sim: from the
# object's pose; hardware: the angle camera).
SWING_SERIES = ("swing_time_s", "swing_angle_deg")
SWING_JOINTS = ("swing_command", "swing_measured")
SWING_COLUMNS: dict[str, pa.DataType] = {
    **{name: pa.list_(pa.float32()) for name in SWING_SERIES},
    **{name: pa.list_(pa.list_(pa.float32(), 3)) for name in SWING_JOINTS},
}
JOINT_AXES = ("wrist_z_m", "wrist_angle_rad", "gripper_width_m")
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


def series_array(rows: list[np.ndarray | None], width: int | None = None) -> pa.ListArray:
    """Per-row float32 series of any length (None: empty) as one list array; `width`: each
    sample a fixed-size list of that many values ((S, width) per row)."""
    arrs = [np.zeros((0,) if width is None else (0, width)) if r is None else r for r in rows]
    lengths = np.array([len(a) for a in arrs], np.int32)
    offsets = pa.array(np.concatenate([[0], np.cumsum(lengths)]).astype(np.int32))
    flat = np.concatenate(
        [np.asarray(a, np.float32).reshape(-1) for a in arrs] or [np.zeros(0, np.float32)]
    )
    values: pa.Array = pa.array(flat.astype(np.float32))
    if width is not None:
        values = pa.FixedSizeListArray.from_arrays(values, width)
    return pa.ListArray.from_arrays(offsets, values)


def series_numpy(column: pa.ChunkedArray | pa.Array) -> list[np.ndarray]:
    """A series column as one float32 array per row ((S,) or (S, width))."""
    arr = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    out = []
    for i in range(len(arr)):
        item = arr[i].values
        if pa.types.is_fixed_size_list(item.type):
            width = item.type.list_size
            out.append(item.flatten().to_numpy(zero_copy_only=False).reshape(-1, width))
        else:
            out.append(item.to_numpy(zero_copy_only=False))
    return out


def hf_feature(kind: pa.DataType) -> dict[str, Any]:
    """The Hugging Face `datasets` feature (its `Features.to_dict` form) of a column type."""
    if pa.types.is_fixed_size_list(kind):
        return {"feature": hf_feature(kind.value_type), "length": kind.list_size, "_type": "List"}
    if pa.types.is_list(kind):
        return {"feature": hf_feature(kind.value_type), "_type": "List"}
    if pa.types.is_float32(kind):
        return {"dtype": "float32", "_type": "Value"}
    return {"dtype": _HF_DTYPES[kind], "_type": "Value"}


def schema(shake_frames: int) -> pa.Schema:
    fields = [pa.field(name, kind) for name, kind in SCALAR_COLUMNS.items()]
    fields += [
        pa.field("tilt", tensor_type((3, FIELD_ROWS, FIELD_COLS, 2))),
        pa.field("shake", tensor_type((shake_frames, FIELD_ROWS, FIELD_COLS, 2))),
        *(pa.field(name, kind) for name, kind in SWING_COLUMNS.items()),
    ]
    features = {f.name: hf_feature(f.type) for f in fields}
    meta = {
        "swingctl.schema_version": str(SCHEMA_VERSION),
        "swingctl.tilt_shape": json.dumps([3, FIELD_ROWS, FIELD_COLS, 2]),
        "swingctl.shake_shape": json.dumps([shake_frames, FIELD_ROWS, FIELD_COLS, 2]),
        "swingctl.tilt_angles": "field at 0, 20 and 45 degrees",
        "swingctl.field_units": "marker pitches; last axis (dx, dy) on the gel",
        "swingctl.swing_joint_axes": json.dumps(JOINT_AXES),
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
    columns NaN and the swing's series empty where an older shard has none."""
    for name in SPECIMEN_COLUMNS:
        if name not in table.column_names and "tilt" in table.column_names:  # a whole shard
            table = table.append_column(name, pa.array(np.full(len(table), np.nan)))
    for name, kind in SWING_COLUMNS.items():
        if name not in table.column_names and "tilt" in table.column_names:
            width = None if name in SWING_SERIES else 3
            table = table.append_column(name, series_array([None] * len(table), width).cast(kind))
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


def shard_path(root: Path, chunk: int) -> Path:
    return root / SHARDS / f"shard-{chunk:05d}.parquet"


def shard_files(root: Path) -> list[Path]:
    return sorted((Path(root) / SHARDS).glob("shard-*.parquet"))
