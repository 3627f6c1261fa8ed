"""The one recording convention of every swingctl command (README, "Recordings").

Entity paths
    tactile/field      tensor (12 x 14 x 2, marker pitches) at every tactile read
    tactile/markers    the same field as 2D arrows on the marker grid (pixels)
    tactile/frame      the tactile image (rendered in sim, captured on hardware), level full
    robot/wrist/z, robot/wrist/angle, robot/gripper/width   measured along every stage
    object/angle       the in-hand angle (deg)
    scene/...          the rig's bodies in 3D, level full
    trial/outcome, trial/final_angle, trial/width, trial/stage
    train/..., val/..., deploy/...
    recipe             the recipe, a static text document
Timelines
    trial     sequence: the trial id
    sim_time  seconds (hw_time on hardware): trial k starts at k x TRIAL_SLOT_S, so trials
              follow each other on one axis and never overlap
    epoch     sequence, for training curves
"""

from __future__ import annotations

import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import Literal

import numpy as np
import pyarrow as pa
import rerun as rr

from backends.base import FIELD_COLS, FIELD_ROWS, TrajectoryResult

APPLICATION_ID = "swingctl"
TRIAL_SLOT_S = 5.0  # longer than any trial
MARKER_PITCH_PX = 20.0  # drawing scale of the marker grid
ARROW_GAIN = 8.0  # arrows are drawn this many times longer than the displacement
Level = Literal["summary", "frames", "full"]
LEVELS: tuple[str, ...] = ("summary", "frames", "full")
STAGE_ORDER = ("grasp", "tilt", "shake", "swing")


def marker_grid_px() -> np.ndarray:
    """The marker grid's rest positions in the drawing, (H*W, 2) pixels."""
    rows, cols = np.mgrid[0:FIELD_ROWS, 0:FIELD_COLS]
    return (np.stack([cols, rows], -1).reshape(-1, 2) + 0.5) * MARKER_PITCH_PX


class Recorder:
    """A Rerun recording stream that saves to a file and/or streams to a viewer.

    A recorder with neither a file nor a viewer accepts every call and does nothing, so
    callers never branch on whether recording is on.
    """

    def __init__(
        self,
        command: str,
        *,
        path: Path | None = None,
        connect: str | None = None,
        recipe_name: str = "",
        recipe_text: str = "",
        seed: int | None = None,
        level: Level = "frames",
        time_name: str = "sim_time",
    ) -> None:
        self.path = path
        self.level = level
        self.time_name = time_name
        self.stream: rr.RecordingStream | None = None
        if path is None and connect is None:
            return
        stream = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
        sinks: list = []
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(path)))
        if connect is not None:
            sinks.append(rr.GrpcSink(connect))
        stream.set_sinks(*sinks)
        parts = [command, recipe_name, "" if seed is None else f"seed={seed}"]
        stream.send_recording_name(" ".join(p for p in parts if p))
        stream.send_property(
            "swingctl",
            rr.AnyValues(command=command, recipe=recipe_name, seed=-1 if seed is None else seed),
        )
        if recipe_text:
            stream.log("recipe", rr.TextDocument(recipe_text), static=True)
        self.stream = stream

    @property
    def enabled(self) -> bool:
        return self.stream is not None

    def set_time(
        self, timeline: str, *, sequence: int | None = None, seconds: float | None = None
    ) -> None:
        if self.stream is None:
            return
        if sequence is not None:
            self.stream.set_time(timeline, sequence=sequence)
        else:
            self.stream.set_time(timeline, duration=float(seconds))

    def scalar(self, entity: str, value: float) -> None:
        if self.stream is not None:
            self.stream.log(entity, rr.Scalars(float(value)))

    def log(self, entity: str, archetype, *, static: bool = False) -> None:
        if self.stream is not None:
            self.stream.log(entity, archetype, static=static)

    def send_columns(self, entity: str, indexes: list, columns) -> None:
        if self.stream is not None:
            self.stream.send_columns(entity, indexes=indexes, columns=columns)

    def close(self) -> None:
        if self.stream is not None:
            self.stream.flush()
            self.stream.disconnect()
            self.stream = None

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- the trial convention ----------------------------------------------------------
    def log_field(self, field: np.ndarray) -> None:
        """One tactile read: the tensor and the arrows over the marker grid."""
        if self.stream is None:
            return
        self.stream.log("tactile/field", rr.Tensor(field, dim_names=["row", "col", "xy"]))
        vectors = np.asarray(field, np.float32).reshape(-1, 2) * MARKER_PITCH_PX * ARROW_GAIN
        self.stream.log("tactile/markers", rr.Arrows2D(origins=marker_grid_px(), vectors=vectors))

    def log_fields(self, times: np.ndarray, fields: np.ndarray, trial_id: int) -> None:
        """Many tactile reads at once (columns: one call, not one per frame)."""
        if self.stream is None:
            return
        n = len(fields)
        idx = [
            rr.TimeColumn(self.time_name, duration=times),
            rr.TimeColumn("trial", sequence=np.full(n, trial_id)),
        ]
        self.stream.send_columns("tactile/field", indexes=idx, columns=[tensor_column(fields)])
        grid = marker_grid_px()
        vectors = np.asarray(fields, np.float32).reshape(-1, 2) * MARKER_PITCH_PX * ARROW_GAIN
        arrows = rr.Arrows2D.columns(vectors=vectors, origins=np.tile(grid, (n, 1)))
        self.stream.send_columns(
            "tactile/markers", indexes=idx, columns=arrows.partition([len(grid)] * n)
        )

    def log_trajectory(self, measured: TrajectoryResult, trial_id: int, start_s: float) -> None:
        """A stage's measured signals, on the trial's stretch of the time axis."""
        if self.stream is None:
            return
        t = start_s + measured.time_s
        idx = [
            rr.TimeColumn(self.time_name, duration=t),
            rr.TimeColumn("trial", sequence=np.full(len(t), trial_id)),
        ]
        series = {
            "robot/wrist/z": measured.wrist_z * 1000.0,
            "robot/wrist/angle": np.rad2deg(measured.wrist_angle),
            "robot/gripper/width": measured.gripper_width * 1000.0,
            "object/angle": np.rad2deg(measured.object_angle),
        }
        for entity, values in series.items():
            self.stream.send_columns(
                entity, indexes=idx, columns=rr.Scalars.columns(scalars=values)
            )

    def log_trial(self, row: Mapping, stages: Mapping[str, TrajectoryResult]) -> None:
        """Everything of one trial: stage signals, every tactile read, the outcome."""
        if self.stream is None:
            return
        tid = int(row["trial_id"])
        start = tid * TRIAL_SLOT_S
        self.stream.set_time("trial", sequence=tid)
        for name in STAGE_ORDER:
            measured = stages.get(name)
            if measured is None:
                continue
            self.stream.set_time(self.time_name, duration=start)
            self.stream.log("trial/stage", rr.TextLog(name))
            if self.level != "summary":
                self.log_trajectory(measured, tid, start)
            reads = measured.tactile if self.level != "summary" or name == "tilt" else []
            if reads:
                self.log_fields(
                    np.array([start + r.time_s for r in reads]),
                    np.stack([r.field for r in reads]),
                    tid,
                )
            start += float(measured.time_s[-1]) if len(measured.time_s) else 0.0
        self.stream.set_time(self.time_name, duration=start)
        self.stream.log("trial/outcome", rr.TextLog(f"{row['object_id']}: {row['outcome']}"))
        self.stream.log("trial/width", rr.Scalars(float(row["width_mm"])))
        if np.isfinite(row["final_angle_deg"]):
            self.stream.log("trial/final_angle", rr.Scalars(float(row["final_angle_deg"])))


class _ArrowBatch:
    """A ready Arrow array that Rerun accepts as a component batch."""

    def __init__(self, array: pa.Array, descriptor: rr.ComponentDescriptor) -> None:
        self.array, self.descriptor = array, descriptor

    def as_arrow_array(self) -> pa.Array:
        return self.array

    def component_descriptor(self) -> rr.ComponentDescriptor:
        return self.descriptor


_TENSOR_TYPE = (
    rr.components.TensorDataBatch(rr.components.TensorData(array=np.zeros((1, 1), np.float32)))
    .as_arrow_array()
    .type
)
_TENSOR_DESCRIPTOR = rr.ComponentDescriptor(
    "Tensor:data", archetype="rerun.archetypes.Tensor", component_type="rerun.components.TensorData"
)


def tensor_column(
    tensors: np.ndarray, dim_names: tuple[str, ...] = ("row", "col", "xy")
) -> rr.ComponentColumn:
    """A column of float32 tensors, one per row of `tensors`, for `send_columns`.

    The SDK's `Tensor.columns` refuses batches ("Tensors do not support batches"), and one
    `log` call per frame costs ~0.35 ms; this builds the same Arrow layout (shape, names, an
    F32 buffer in the dense union) for the whole column at once."""
    t = np.ascontiguousarray(tensors, np.float32)
    n, size = len(t), int(np.prod(t.shape[1:]))
    union = _TENSOR_TYPE.field("buffer").type
    children = []
    for f in union:
        if f.name == "F32":
            offsets = pa.array(np.arange(n + 1, dtype=np.int32) * size)
            children.append(pa.ListArray.from_arrays(offsets, pa.array(t.reshape(-1)), type=f.type))
        else:
            children.append(pa.array([], type=f.type))
    code = union.type_codes[[f.name for f in union].index("F32")]
    types = pa.array(np.full(n, code, np.int8))
    offsets = pa.array(np.arange(n, dtype=np.int32))
    buffer = pa.Array.from_buffers(
        union, n, [None, types.buffers()[1], offsets.buffers()[1]], children=children
    )
    shape = pa.array([list(t.shape[1:])] * n, type=_TENSOR_TYPE.field("shape").type)
    names = pa.array([list(dim_names)] * n, type=_TENSOR_TYPE.field("names").type)
    array = pa.StructArray.from_arrays([shape, names, buffer], fields=list(_TENSOR_TYPE))
    return rr.ComponentColumn(_TENSOR_DESCRIPTOR, _ArrowBatch(array, _TENSOR_DESCRIPTOR))


def default_path(kind: str, name: str, folder: Path = Path("recordings")) -> Path:
    """`recordings/<kind>-<name>.rrd`, numbered so that an existing file is never overwritten."""
    path = folder / f"{kind}-{name}.rrd"
    k = 1
    while path.exists():
        path = folder / f"{kind}-{name}-{k}.rrd"
        k += 1
    return path
