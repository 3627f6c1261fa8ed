"""The one recording convention of every swingctl command (README, "Recordings").

Entity paths
    tactile/field          tensor (12 x 14 x 2, marker pitches) at every tactile read
    tactile/markers        the same field as 2D arrows on the marker grid (pixels, arrows x8)
    tactile/frame          the tactile image (rendered in sim, captured on hardware), level full
    tactile/frame/markers  the tracked markers as arrows over that image (true length)
    robot/wrist/z, robot/wrist/angle, robot/gripper/width   measured along every stage
    object/angle           the in-hand angle (deg)
    scene/<body>/<geom>    the rig's bodies as 3D primitives, posed over time, level full
    trial/outcome, trial/final_angle, trial/width, trial/stage
    train/loss, val/loss, train/embedding, train/pca, deploy/...
    recipe                 the recipe, a static text document
Timelines
    trial     sequence: the trial id
    sim_time  seconds (hw_time on hardware): trial k starts at k x TRIAL_SLOT_S, so trials
              follow each other on one axis and never overlap
    epoch     sequence, for training curves
Ids
    application id  swingctl-<command>, recording id  <command>-<recipe>-seed<seed>-<random>
Levels (each includes the one before)
    summary   per trial: stage marks, the tilt fields (as the dataset keeps them), outcome, width,
              final angle
    frames    + every tactile field (tilt and shake) and the robot/object series of each stage
    full      + the 3D scene and the tactile frame images with their markers
"""

from __future__ import annotations

import re
import uuid
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr
from numpy.typing import ArrayLike

from backends.base import FIELD_COLS, FIELD_ROWS, Shape, TactileReading, TrajectoryResult
from swingctl.record.blueprint import blueprint_for
from swingctl.record.levels import LEVEL_HELP, LEVELS, Level  # noqa: F401 (re-exported)

APPLICATION_ID = "swingctl"  # prefix: each command records as swingctl-<command>
TRIAL_SLOT_S = 5.0  # longer than any trial
MARKER_PITCH_PX = 20.0  # drawing scale of the marker grid
ARROW_GAIN = 8.0  # arrows are drawn this many times longer than the displacement
FRAME_JPEG_QUALITY = 80  # a raw 240 x 280 frame is 200 kB; as JPEG about 20 kB
STAGE_ORDER = ("grasp", "tilt", "shake", "swing")
_ID_SAFE = re.compile(r"[^A-Za-z0-9_-]+")


def application_id(command: str) -> str:
    """`swingctl-<command>`: the viewer keeps one default layout per application id."""
    return f"{APPLICATION_ID}-{_ID_SAFE.sub('-', command)}"


def recording_id(command: str, recipe_name: str = "", seed: int | None = None) -> str:
    """Which command, recipe and seed made it; a random tail keeps two runs apart."""
    parts = [command, recipe_name, "" if seed is None else f"seed{seed}", uuid.uuid4().hex[:8]]
    return "-".join(_ID_SAFE.sub("-", p) for p in parts if p)


def marker_grid_px() -> np.ndarray:
    """The marker grid's rest positions in the drawing, (H*W, 2) pixels."""
    rows, cols = np.mgrid[0:FIELD_ROWS, 0:FIELD_COLS]
    return (np.stack([cols, rows], -1).reshape(-1, 2) + 0.5) * MARKER_PITCH_PX


def frame_grid_px(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Rest positions (H*W, 2) and pitch (x, y) of the marker grid spread over a frame.

    The sim renders its frames this way (backends/sim/backend.py), so the arrows land on the
    dots; on hardware it places the tracked grid over the camera image."""
    pitch = np.array([width / FIELD_COLS, height / FIELD_ROWS])
    rows, cols = np.mgrid[0:FIELD_ROWS, 0:FIELD_COLS]
    return (np.stack([cols, rows], -1).reshape(-1, 2) + 0.5) * pitch, pitch


def primitive(shape: Shape) -> rr.AsComponents:
    """A rig solid as the Rerun primitive of its kind, in its body's frame."""
    pos, size = np.array(shape.pos), shape.size
    w, x, y, z = shape.quat_wxyz
    quat = [x, y, z, w]  # MuJoCo wxyz -> Rerun xyzw
    color = (np.array(shape.rgba) * 255).astype(np.uint8)
    if shape.kind == "box":
        return rr.Boxes3D(
            half_sizes=[size], centers=[pos], quaternions=[quat], colors=[color],
            fill_mode="solid",
        )  # fmt: skip
    if shape.kind == "capsule":  # a capsule runs along +z from its translation
        axis = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
        return rr.Capsules3D(
            lengths=[2 * size[1]], radii=[size[0]], translations=[pos - axis * size[1]],
            quaternions=[quat], colors=[color],
        )  # fmt: skip
    if shape.kind == "cylinder":
        return rr.Cylinders3D(
            lengths=[2 * size[1]], radii=[size[0]], centers=[pos], quaternions=[quat],
            colors=[color], fill_mode="solid",
        )  # fmt: skip
    raise ValueError(f"no Rerun primitive for a {shape.kind}")


def scene_entity(shape: Shape) -> str:
    """scene/<body>/<geom>; the world's solids are the recycle box's."""
    return f"scene/{shape.body or 'box'}/{shape.name}"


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
        self.command = command
        self.level = level
        self.time_name = time_name
        self.stream: rr.RecordingStream | None = None
        self._scene_logged = self._summary_styled = False
        self._static_origins: dict[str, np.ndarray] = {}
        if path is None and connect is None:
            return
        stream = rr.RecordingStream(
            application_id(command), recording_id=recording_id(command, recipe_name, seed)
        )
        sinks: list = []
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(path)))
        if connect is not None:
            sinks.append(rr.GrpcSink(connect))
        stream.set_sinks(*sinks)
        stream.send_blueprint(blueprint_for(command, level, time_name, TRIAL_SLOT_S))
        parts = [command, recipe_name, "" if seed is None else f"seed={seed}"]
        stream.send_recording_name(" ".join(p for p in parts if p))
        stream.send_property(
            "swingctl",
            rr.AnyValues(
                command=command,
                recipe=recipe_name,
                seed=-1 if seed is None else seed,
                level=level,
                time=time_name,
            ),
        )
        if recipe_text:
            stream.log("recipe", rr.TextDocument(recipe_text, media_type="text/plain"), static=True)
        self._streaming = connect is not None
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
        elif seconds is not None:
            self.stream.set_time(timeline, duration=float(seconds))
        else:
            raise TypeError("set_time needs a sequence or seconds")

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
            # a viewer that went away must not hang the command at exit
            self.stream.flush(timeout_sec=30.0 if self._streaming else 1e38)
            self.stream.disconnect()
            self.stream = None

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- the trial convention ----------------------------------------------------------
    def _indexes(self, times: np.ndarray, trial_id: int) -> list:
        return [
            rr.TimeColumn(self.time_name, duration=times),
            rr.TimeColumn("trial", sequence=np.full(len(times), trial_id)),
        ]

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
        idx = self._indexes(times, trial_id)
        self.stream.send_columns("tactile/field", indexes=idx, columns=[tensor_column(fields)])
        vectors = np.asarray(fields, np.float32).reshape(-1, 2) * MARKER_PITCH_PX * ARROW_GAIN
        self._send_arrows(self.stream, "tactile/markers", idx, marker_grid_px(), vectors, n)

    def _send_arrows(
        self,
        stream: rr.RecordingStream,
        entity: str,
        idx: list,
        grid: np.ndarray,
        vectors: np.ndarray,
        n: int,
    ) -> None:
        """n rows of arrows from the fixed `grid`: the origins go in once, static (the viewer
        joins them with every row's vectors), which halves what the arrows cost."""
        if self._static_origins.get(entity) is None or not np.array_equal(
            self._static_origins[entity], grid
        ):
            stream.log(entity, rr.Arrows2D.from_fields(origins=grid), static=True)
            self._static_origins[entity] = grid
        arrows = rr.Arrows2D.columns(vectors=vectors)
        stream.send_columns(entity, indexes=idx, columns=arrows.partition([len(grid)] * n))

    def log_frames(self, times: np.ndarray, reads: Sequence[TactileReading], trial_id: int) -> None:
        """The tactile images of `reads` (JPEG) and, over each, its markers as arrows from
        the rest grid to where the marker is (true length, so the tips sit on the dots)."""
        import cv2

        keep: list[int] = []
        frames: list[np.ndarray] = []
        for i, r in enumerate(reads):
            if r.frame is not None:
                keep.append(i)
                frames.append(r.frame)
        if self.stream is None or not keep:
            return
        quality = [cv2.IMWRITE_JPEG_QUALITY, FRAME_JPEG_QUALITY]
        # frames are BGR (OpenCV capture, tactile_image.render_markers), which JPEG expects
        blobs = [cv2.imencode(".jpg", f, quality)[1].tobytes() for f in frames]
        idx = self._indexes(np.asarray(times)[keep], trial_id)
        images = rr.EncodedImage.columns(blob=blobs, media_type=["image/jpeg"] * len(blobs))
        self.stream.send_columns("tactile/frame", indexes=idx, columns=images)
        h, w = frames[0].shape[:2]
        grid, pitch = frame_grid_px(h, w)
        fields = np.stack([reads[i].field for i in keep]).reshape(-1, 2)
        self._send_arrows(
            self.stream, "tactile/frame/markers", idx, grid, fields * pitch, len(keep)
        )

    def log_trajectory(self, measured: TrajectoryResult, trial_id: int, start_s: float) -> None:
        """A stage's measured signals, on the trial's stretch of the time axis."""
        if self.stream is None:
            return
        idx = self._indexes(start_s + measured.time_s, trial_id)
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

    def log_poses(self, measured: TrajectoryResult, trial_id: int, start_s: float) -> None:
        """The rig's body poses along a stage, as transforms of scene/<body> (world frame)."""
        if self.stream is None or not measured.poses:
            return
        idx = self._indexes(start_s + measured.time_s, trial_id)
        for body, pose in measured.poses.items():
            columns = rr.Transform3D.columns(
                translation=pose[:, :3], quaternion=pose[:, [4, 5, 6, 3]]
            )
            self.stream.send_columns(f"scene/{body}", indexes=idx, columns=columns)

    def _log_scene(self, stream: rr.RecordingStream, scene: tuple[Shape, ...]) -> None:
        """The rig's solids: static once; the object's (this specimen's handle, rack and
        disk) at the start of each trial."""
        for shape in scene:
            own = shape.body == "object"
            if own or not self._scene_logged:
                stream.log(scene_entity(shape), primitive(shape), static=not own)
        if not self._scene_logged:
            stream.log("scene", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            self._scene_logged = True

    def log_trial(self, row: Mapping, stages: Mapping[str, TrajectoryResult]) -> None:
        """Everything of one trial, as much as the level asks for (module docstring)."""
        if self.stream is None:
            return
        tid = int(row["trial_id"])
        start = tid * TRIAL_SLOT_S
        if not self._summary_styled:  # one point per trial: a scatter, not a line
            for entity, name in (("trial/final_angle", "final angle"), ("trial/width", "width")):
                self.stream.log(
                    entity, rr.SeriesPoints(names=name, markers="circle", marker_sizes=3.0),
                    static=True,
                )  # fmt: skip
            self._summary_styled = True
        self.stream.set_time("trial", sequence=tid)
        self.stream.set_time(self.time_name, duration=start)
        full = self.level == "full"
        scene = next((s.scene for s in stages.values() if s.scene), None)
        if full and scene:
            self._log_scene(self.stream, scene)
        for name in STAGE_ORDER:
            measured = stages.get(name)
            if measured is None:
                continue
            self.stream.set_time(self.time_name, duration=start)
            self.stream.log("trial/stage", rr.TextLog(name))
            if self.level != "summary":
                self.log_trajectory(measured, tid, start)
            if full:
                self.log_poses(measured, tid, start)
            reads = measured.tactile if self.level != "summary" else []
            if reads:
                times = np.array([start + r.time_s for r in reads])
                self.log_fields(times, np.stack([r.field for r in reads]), tid)
                if full:
                    self.log_frames(times, reads, tid)
            elif name == "tilt" and measured.tactile:  # summary: the dataset's tilt fields
                tilt = np.asarray(row["tilt"], np.float32).reshape(-1, FIELD_ROWS, FIELD_COLS, 2)
                last = np.array([r.time_s for r in measured.tactile])
                ends = last[len(last) // len(tilt) - 1 :: len(last) // len(tilt)]
                self.log_fields(start + ends, tilt, tid)
            start += float(measured.time_s[-1]) if len(measured.time_s) else 0.0
        self.stream.set_time(self.time_name, duration=start)
        width, final = float(row["width_mm"]), float(row["final_angle_deg"])
        text = f"trial {tid} {row['object_id']}: {row['outcome']}, width {width:.2f} mm"
        if np.isfinite(final):
            text += f", final {final:.1f} deg"
        level = "INFO" if row["outcome"] == "ok" else "WARN"
        self.stream.log("trial/outcome", rr.TextLog(text, level=level))
        self.stream.log("trial/width", rr.Scalars(width))
        if np.isfinite(final):
            self.stream.log("trial/final_angle", rr.Scalars(final))


# --- learning and deploy --------------------------------------------------------------------
PALETTE = np.array(
    [
        [31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
        [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207],
    ],
    np.uint8,
)  # fmt: skip


def object_colors(
    object_ids: Sequence[str] | np.ndarray,
) -> tuple[list[str], np.ndarray, np.ndarray]:
    """(the distinct objects sorted, each row's class id, each row's colour)."""
    names = sorted({str(o) for o in object_ids})
    ids = np.array([names.index(str(o)) for o in object_ids], np.uint16)
    return names, ids, PALETTE[ids % len(PALETTE)]


def log_embeddings(
    rec: Recorder | Path,
    embeddings: np.ndarray,
    object_ids: Sequence[str] | np.ndarray,
    pca_points: np.ndarray,
    *,
    prefix: str = "train",
) -> None:
    """The embedding of every trial (`<prefix>/embedding`, trial x feature tensor) and the
    Fig. 6 PCA points (`<prefix>/pca`, 2D points coloured and labelled by object).

    `rec` may be a path: then an `eval` recording is written there and closed."""
    if isinstance(rec, Path):
        with Recorder("eval", path=rec) as r:
            return log_embeddings(r, embeddings, object_ids, pca_points, prefix=prefix)
    if not rec.enabled:
        return
    emb = np.asarray(embeddings, np.float32)
    names, ids, colors = object_colors(object_ids)
    rec.log(f"{prefix}/embedding", rr.Tensor(emb, dim_names=["trial", "feature"]), static=True)
    rec.log(
        f"{prefix}/pca",
        rr.AnnotationContext(
            [(k, name, tuple(PALETTE[k % len(PALETTE)])) for k, name in enumerate(names)]
        ),
        static=True,
    )
    pts = np.asarray(pca_points, np.float64)[:, :2]
    # PCA scores are O(1): scale them so the points do not sit on top of each other
    scale = 100.0 / max(float(np.abs(pts).max()), 1e-9)
    rec.log(
        f"{prefix}/pca",
        rr.Points2D(
            pts * scale * np.array([1.0, -1.0]),  # image y grows downward; PC2 up
            colors=colors,
            class_ids=ids,
            labels=[str(o) for o in object_ids],
            show_labels=False,
            radii=-3.0,  # negative radii are UI points: the same size at every zoom
        ),
        static=True,
    )


PLOT_W, PLOT_H = 160.0, 100.0


def log_xy_plot(
    rec: Recorder,
    entity: str,
    *,
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    lines: Mapping[str, tuple[np.ndarray, np.ndarray]] = {},
    points: Mapping[str, tuple[float, float]] = {},
    x_unit: str = "",
    y_unit: str = "",
) -> None:
    """A small x-y chart for a 2D view. 2D views keep a 1:1 aspect, which squashes e.g. a
    4 mm width range against a 200 deg angle range into a line; this maps both ranges onto
    a PLOT_W x PLOT_H frame, labels the axis ends, and labels each point with its values."""
    if not rec.enabled:
        return
    (x0, x1), (y0, y1) = x_range, y_range

    def to_px(x: ArrayLike, y: ArrayLike) -> np.ndarray:
        xs, ys = np.asarray(x, float), np.asarray(y, float)
        px = (xs - x0) / max(x1 - x0, 1e-12) * PLOT_W
        py = PLOT_H - (ys - y0) / max(y1 - y0, 1e-12) * PLOT_H  # image y grows downward
        return np.stack([px, py], axis=-1)

    frame: list[list[float]] = [[0, 0], [PLOT_W, 0], [PLOT_W, PLOT_H], [0, PLOT_H], [0, 0]]
    rec.log(f"{entity}/frame", rr.LineStrips2D([frame], colors=[[120, 120, 120]]))
    ticks: list[list[float]] = [[0, PLOT_H], [PLOT_W, PLOT_H], [0, 0]]
    tick_labels = [f"{x0:g} {x_unit}, {y0:g} {y_unit}", f"{x1:g} {x_unit}", f"{y1:g} {y_unit}"]
    rec.log(f"{entity}/axes", rr.Points2D(ticks, labels=tick_labels, radii=-1.0))
    for k, (name, (x, y)) in enumerate(lines.items()):
        color = PALETTE[k % len(PALETTE)]
        rec.log(f"{entity}/{name}", rr.LineStrips2D([to_px(x, y)], colors=[color], labels=[name]))
    for k, (name, (px, py)) in enumerate(points.items()):
        color = PALETTE[(k + len(lines)) % len(PALETTE)]
        label = f"{name}: {px:.2f} {x_unit}, {py:.1f} {y_unit}"
        rec.log(
            f"{entity}/{name}",
            rr.Points2D([to_px(px, py)], colors=[color], labels=[label], radii=-5.0),
        )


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


def fresh_path(path: Path) -> Path:
    """`path`, or a numbered sibling if it exists: a recording is never overwritten."""
    k, p = 1, path
    while p.exists():
        p = path.with_name(f"{path.stem}-{k}{path.suffix}")
        k += 1
    return p


def default_path(kind: str, name: str, folder: Path = Path("recordings")) -> Path:
    """`recordings/<kind>-<name>.rrd`, numbered so that an existing file is never overwritten."""
    return fresh_path(folder / f"{kind}-{name}.rrd")
