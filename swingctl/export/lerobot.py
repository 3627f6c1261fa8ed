"""A swingctl dataset as a LeRobotDataset (format v3.0), written with pyarrow alone.

Layout of OUT (what `lerobot.datasets.lerobot_dataset.LeRobotDataset(repo_id, root=OUT)` reads)::

    meta/info.json          codebase_version "v3.0", fps, robot_type, typed features
    meta/stats.json         every numeric feature's stats, as LeRobot computes them (stats.py)
    meta/tasks.parquet      one task per stage sequence (a pandas frame indexed by the task)
    meta/episodes/chunk-000/file-NNN.parquet
                            one row per episode: where its frames are, its stats, and the
                            trial's columns (object nominal and actual, width, angle, outcome)
    data/chunk-000/file-NNN.parquet
                            the frames
    README.md               the dataset card: the mapping, then the source's card (card.py)

One episode per trial that was explored (a `grasp_failed` trial read no field: it has no frame
and is left out, and counted), its frames the tactile reads of its tilt then its shake, then
(schema 5) one frame per control sample of its swing, with the measured state and the in-hand
angle; the tactile feature of a swing frame is zeros, flagged by `observation.tactile_valid`,
and the state of a tactile frame zeros, flagged by `observation.state_valid`
(swingctl/export/frames.py). Episodes differ in length: a trial whose swing did not run, or a
shard older than schema 5, has no swing frame. No `videos/`: a swingctl dataset keeps no
camera frames.

Atomic and resumable: everything is written into `.OUT.export-partial/` beside OUT, which is
renamed to OUT when complete, so OUT is never half a dataset (and an existing OUT is replaced
only with `force`, after the new one is complete). The frames go in parts: a part is one data
file and its episodes file, each written atomically, the episodes file last, so a part whose
episodes file exists is complete. An interrupted export leaves the partial folder; `resume`
continues it from its complete parts if it was made from the same dataset (shards, sizes,
modification times) with the same options, and starts over otherwise; without `resume` a
leftover partial folder is discarded. Parts are a fixed number of episodes, so a resumed
export writes the same files as an uninterrupted one.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from backends.base import FIELD_COLS, FIELD_ROWS
from swingctl.common.errors import UserError
from swingctl.data import dataset, schema
from swingctl.export import frames, stats

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000  # LeRobot's DEFAULT_CHUNK_SIZE: files per chunk folder
DATA_FILES_SIZE_MB = 100  # LeRobot's DEFAULT_DATA_FILE_SIZE_IN_MB
VIDEO_FILES_SIZE_MB = 200
FILE_TARGET_BYTES = 64 * 1024**2  # a part's uncompressed frames: below LeRobot's 100 MB
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
STATE = ".swingctl-export.json"  # in the partial folder only: what it is an export of
EXPORTER_VERSION = 2  # bump when the files written change: a partial export of another is redone

ROBOT_TYPES = {  # the arm and its servos; the sim models them
    "hardware": "reactorx150_xm430-w350",
    "sim": "reactorx150_xm430-w350_mujoco-sim",
}
SERVOS = ["waist", "shoulder", "elbow", "wrist_angle", "wrist_rotate", "gripper"]

TACTILE = "observation.tactile"
TACTILE_VALID = "observation.tactile_valid"
OBS_STATE = "observation.state"
OBJECT_ANGLE = "observation.object_angle"
STATE_VALID = "observation.state_valid"
STATE_NAMES = ["wrist_z_m", "wrist_angle_rad", "gripper_width_m"]  # schema.JOINT_AXES
ACTION = "action"
STAGE = "stage"
DEFAULT_FEATURES: dict[str, dict[str, Any]] = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}
# the trial's columns carried into the episodes table (the object, the grasp, width, outcome)
EPISODE_COLUMNS = list(schema.SCALAR_COLUMNS)
STAGE_SEQUENCES = {  # outcome -> the stages the trial ran
    "ok": ("grasp", "tilt", "shake", "swing", "reset"),
    "dropped": ("grasp", "tilt", "shake", "swing", "reset"),
    "dropped_in_exploration": ("grasp", "tilt", "shake", "reset"),
}


def features() -> dict[str, dict[str, Any]]:
    """info.json's `features`: the tactile field, the measured state and in-hand angle (the
    swing's), which of them a frame holds, the command, the stage, LeRobot's defaults."""
    return {
        TACTILE: {
            "dtype": "float32",
            "shape": [FIELD_ROWS, FIELD_COLS, 2],
            "names": ["marker_row", "marker_col", "displacement_xy"],
        },
        TACTILE_VALID: {"dtype": "bool", "shape": [1], "names": None},
        OBS_STATE: {"dtype": "float32", "shape": [3], "names": list(STATE_NAMES)},
        OBJECT_ANGLE: {"dtype": "float32", "shape": [1], "names": ["object_angle_deg"]},
        STATE_VALID: {"dtype": "bool", "shape": [1], "names": None},
        ACTION: {"dtype": "float32", "shape": [4], "names": list(frames.COMMAND_NAMES)},
        STAGE: {"dtype": "string", "shape": [1], "names": None},
        **DEFAULT_FEATURES,
    }


def task_of(outcome: str) -> str:
    """The task string of a trial: its stage sequence."""
    seq = STAGE_SEQUENCES.get(outcome, ("grasp", "tilt", "shake", "reset"))
    return "swing-up trial: " + " -> ".join(seq)


def _frame_schema() -> pa.Schema:
    """The data files' schema, in the Arrow types `datasets` stores LeRobot's features as."""
    tactile = pa.list_(pa.list_(pa.list_(pa.float32())))  # datasets' Array3D storage
    hf = {
        TACTILE: {"shape": [FIELD_ROWS, FIELD_COLS, 2], "dtype": "float32", "_type": "Array3D"},
        TACTILE_VALID: {"dtype": "bool", "_type": "Value"},
        OBS_STATE: {
            "feature": {"dtype": "float32", "_type": "Value"},
            "length": 3,
            "_type": "List",
        },
        OBJECT_ANGLE: {"dtype": "float32", "_type": "Value"},
        STATE_VALID: {"dtype": "bool", "_type": "Value"},
        ACTION: {"feature": {"dtype": "float32", "_type": "Value"}, "length": 4, "_type": "List"},
        STAGE: {"dtype": "string", "_type": "Value"},
        **{k: {"dtype": v["dtype"], "_type": "Value"} for k, v in DEFAULT_FEATURES.items()},
    }
    fields = [
        pa.field(TACTILE, tactile),
        pa.field(TACTILE_VALID, pa.bool_()),
        pa.field(OBS_STATE, pa.list_(pa.float32(), 3)),
        pa.field(OBJECT_ANGLE, pa.float32()),
        pa.field(STATE_VALID, pa.bool_()),
        pa.field(ACTION, pa.list_(pa.float32(), 4)),
        pa.field(STAGE, pa.string()),
        pa.field("timestamp", pa.float32()),
        *(pa.field(k, pa.int64()) for k in ("frame_index", "episode_index", "index", "task_index")),
    ]
    return pa.schema(fields, metadata={"huggingface": json.dumps({"info": {"features": hf}})})


@dataclass
class Plan:
    """What the export writes: the episodes (trials in order), their tasks, the parts."""

    scalars: pa.Table  # the explored trials' scalar columns, sorted by trial id, one per episode
    tasks: list[str]
    task_index: np.ndarray  # per episode
    layout: frames.FrameLayout
    episodes_per_file: int
    swing_frames: np.ndarray  # per episode: its swing's control samples (0: none stored)
    skipped: dict[str, int] = field(default_factory=dict)  # outcome -> trials with no frame

    @property
    def episodes(self) -> int:
        return self.scalars.num_rows

    @property
    def exploration_frames(self) -> int:
        return len(self.layout.stage)

    @property
    def lengths(self) -> np.ndarray:
        return self.exploration_frames + self.swing_frames

    @property
    def starts(self) -> np.ndarray:
        """Each episode's first frame's `index` (and one past the last)."""
        return np.concatenate([[0], np.cumsum(self.lengths)]).astype(np.int64)

    @property
    def total_frames(self) -> int:
        return int(self.lengths.sum())

    @property
    def parts(self) -> int:
        return -(-self.episodes // self.episodes_per_file)


def plan(source: Path, episodes_per_file: int | None = None) -> Plan:
    manifest = dataset.read_manifest(source)
    files = schema.shard_files(source)
    if not files:
        raise UserError(f"{source}: the dataset holds no trials yet")
    present = set(pq.read_schema(files[0]).names)
    swing_t = "swing_time_s"  # schema 5; read empty from older shards
    table = dataset.read_table(
        source, columns=[*(c for c in EPISODE_COLUMNS if c in present), swing_t]
    )
    swing_n = pc.list_value_length(table.column(swing_t)).to_numpy(zero_copy_only=False)
    for name in EPISODE_COLUMNS:  # an older schema's shards: no specimen columns (NaN)
        if name not in table.column_names:
            table = table.append_column(name, pa.array(np.full(table.num_rows, np.nan)))
    table = table.select(EPISODE_COLUMNS)
    sch = pq.read_schema(files[0])
    tilt_n = schema.tensor_shape(sch.field("tilt").type)[0]
    shake_n = schema.tensor_shape(sch.field("shake").type)[0]
    at = frames.layout(manifest, tilt_n, shake_n)
    outcome = np.asarray(table.column("outcome").to_pylist(), dtype=object)
    explored = outcome != "grasp_failed"
    skipped = {"grasp_failed": int((~explored).sum())} if (~explored).any() else {}
    scalars = table.filter(pa.array(explored))
    swing_n = np.asarray(swing_n, np.int64)[explored]
    if scalars.num_rows == 0:
        raise UserError(f"{source}: no trial was explored (every grasp failed): nothing to export")
    tasks: list[str] = []
    index = []
    for o in scalars.column("outcome").to_pylist():
        t = task_of(o)
        if t not in tasks:
            tasks.append(t)
        index.append(tasks.index(t))
    frame_bytes = FIELD_ROWS * FIELD_COLS * 2 * 4 + 1 + 3 * 4 + 4 + 1 + 4 * 4 + 4 + 8 * 4 + 8
    longest = len(at.stage) + int(swing_n.max(initial=0))
    per_file = episodes_per_file or max(1, FILE_TARGET_BYTES // (frame_bytes * longest))
    return Plan(scalars, tasks, np.asarray(index, np.int64), at, per_file, swing_n, skipped)


def _fingerprint(source: Path, p: Plan) -> dict[str, Any]:
    """What a partial export must share with this one to be continued."""
    files = [
        [f.name, f.stat().st_size, f.stat().st_mtime_ns]
        for f in [source / schema.MANIFEST, *schema.shard_files(source)]
    ]
    return {
        "exporter": EXPORTER_VERSION,
        "codebase_version": CODEBASE_VERSION,
        "source": str(source.resolve()),
        "files": files,
        "episodes_per_file": p.episodes_per_file,
    }


def _check_paths(source: Path, out: Path, force: bool) -> None:
    src, dst = source.resolve(), out.resolve()
    if dst == src or src.is_relative_to(dst) or dst.is_relative_to(src):
        raise UserError(f"--out {out}: the export and the dataset {source} overlap")
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise UserError(f"--out {out}: exists and is not empty (--force replaces it)")


def _partial(out: Path) -> Path:
    return out.parent / f".{out.name}.export-partial"


def export(
    source: Path,
    out: Path,
    *,
    force: bool = False,
    resume: bool = False,
    episodes_per_file: int | None = None,
    on_start: Callable[[int], None] | None = None,
    on_episodes: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Export the dataset at `source` as a LeRobotDataset v3.0 at `out`; return a summary.
    `on_start(episodes)` once the plan is made, `on_episodes(n)` as each part is written
    (n episodes; parts a resume keeps are reported at once)."""
    source, out = Path(source), Path(out)
    started = time.perf_counter()
    manifest = dataset.read_manifest(source)
    _check_paths(source, out, force)
    p = plan(source, episodes_per_file)
    target = out.resolve()  # "." or "dir/" name their folder too
    tmp = _partial(target)
    finger = _fingerprint(source, p)
    kept = _prepare(tmp, finger, resume)
    if on_start:
        on_start(p.episodes)
    done = [k for k in range(p.parts) if k < kept]
    if on_episodes and done:
        on_episodes(min(p.episodes, len(done) * p.episodes_per_file))
    for part in range(len(done), p.parts):
        n = _write_part(source, tmp, p, part)
        if on_episodes:
            on_episodes(n)
    _write_meta(source, tmp, manifest, p)
    (tmp / STATE).unlink()
    _install(tmp, target)
    size = sum(f.stat().st_size for f in target.rglob("*") if f.is_file())
    src_size = sum(f.stat().st_size for f in source.rglob("*") if f.is_file())
    return {
        "dataset": str(source),
        "out": str(out),
        "format": "lerobot",
        "codebase_version": CODEBASE_VERSION,
        "robot_type": _robot_type(manifest),
        "fps": p.layout.fps,
        "episodes": p.episodes,
        "frames": p.total_frames,
        "exploration_frames_per_episode": p.exploration_frames,
        "swing_frames": int(p.swing_frames.sum()),
        "episodes_with_swing": int((p.swing_frames > 0).sum()),
        "tasks": len(p.tasks),
        "skipped_trials": p.skipped,
        "data_files": p.parts,
        "resumed_parts": len(done),
        "bytes": size,
        "source_bytes": src_size,
        "wall_s": round(time.perf_counter() - started, 3),
    }


def _prepare(tmp: Path, finger: dict[str, Any], resume: bool) -> int:
    """The partial folder, ready; return how many parts it already holds (resume only)."""
    if tmp.exists() and resume:
        try:
            same = json.loads((tmp / STATE).read_text()) == finger
        except (OSError, ValueError):
            same = False
        if same:
            k = 0
            while (tmp / _episodes_path(k)).is_file():
                k += 1
            for stray in tmp.rglob(".*.tmp"):  # a write that a SIGKILL cut short
                stray.unlink()
            return k  # a data file beyond part k is rewritten (atomically) with its part
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    schema.write_json(tmp / STATE, finger)
    return 0


def _chunk_file(part: int) -> dict[str, int]:
    return {"chunk_index": part // CHUNKS_SIZE, "file_index": part % CHUNKS_SIZE}


def _data_path(part: int) -> str:
    return DATA_PATH.format(**_chunk_file(part))


def _episodes_path(part: int) -> str:
    return EPISODES_PATH.format(**_chunk_file(part))


def _tensors(source: Path, trial_ids: np.ndarray) -> dict[str, list[np.ndarray]]:
    """The tilt and shake tensors and the swing's series of these trials, in this order (each
    shard read once; a shard older than schema 5 gives empty series)."""
    want = {int(t): i for i, t in enumerate(trial_ids)}
    names = ("tilt", "shake", *schema.SWING_COLUMNS)
    out: dict[str, list[Any]] = {k: [None] * len(want) for k in names}
    for path in schema.shard_files(source):
        ids = pq.read_table(path, columns=["trial_id"]).column(0).to_numpy()
        rows = [k for k, t in enumerate(ids) if int(t) in want]
        if not rows:
            continue
        have = set(pq.read_schema(path).names)
        cols = ["trial_id", "tilt", "shake", *(c for c in schema.SWING_COLUMNS if c in have)]
        try:
            table = schema.upgrade_table(pq.read_table(path, columns=cols))
        except (OSError, pa.ArrowException) as exc:
            raise UserError(f"{path}: corrupt shard ({exc})") from None
        table = table.take(rows)
        got: dict[str, Any] = {k: schema.tensor_numpy(table.column(k)) for k in ("tilt", "shake")}
        got |= {k: schema.series_numpy(table.column(k)) for k in schema.SWING_COLUMNS}
        for k, tid in enumerate(table.column("trial_id").to_pylist()):
            for name in names:
                out[name][want[tid]] = got[name][k]
    if any(x is None for x in out["tilt"]):
        raise UserError(f"{source}: a shard changed while it was exported")
    return out


def _episode_columns(
    p: Plan, tilt: np.ndarray, shake: np.ndarray, sw: dict[str, np.ndarray], episode: int
) -> dict[str, np.ndarray]:
    """One episode's numeric frame columns: its exploration's frames, then its swing's."""
    at, f = p.layout, p.exploration_frames
    s = len(sw["time_s"])
    grid = np.zeros((s, FIELD_ROWS, FIELD_COLS, 2), np.float32)
    start = int(p.starts[episode])
    return {
        TACTILE: np.concatenate([tilt, shake, grid]).astype(np.float32),
        TACTILE_VALID: np.arange(f + s) < f,
        OBS_STATE: np.concatenate([np.zeros((f, 3), np.float32), sw["state"]]),
        OBJECT_ANGLE: np.concatenate([np.zeros(f, np.float32), sw["angle_deg"]]),
        STATE_VALID: np.arange(f + s) >= f,
        ACTION: np.concatenate([at.command.astype(np.float32), sw["command"]]),
        "timestamp": np.concatenate([at.time_s.astype(np.float32), sw["time_s"]]),
        "frame_index": np.arange(f + s, dtype=np.int64),
        "episode_index": np.full(f + s, episode, np.int64),
        "index": np.arange(start, start + f + s, dtype=np.int64),
        "task_index": np.full(f + s, p.task_index[episode], np.int64),
    }


def _write_part(source: Path, tmp: Path, p: Plan, part: int) -> int:
    """One data file and its episodes file; return its episodes."""
    lo = part * p.episodes_per_file
    hi = min(p.episodes, lo + p.episodes_per_file)
    scal = p.scalars.slice(lo, hi - lo)
    got = _tensors(source, scal.column("trial_id").to_numpy())
    feats = features()
    n_ep = hi - lo
    episodes: list[dict[str, np.ndarray]] = []
    for e in range(n_ep):
        sw = frames.swing_frames(p.layout, *(got[k][e] for k in schema.SWING_COLUMNS))
        if len(sw["time_s"]) != p.swing_frames[lo + e]:
            raise UserError(f"{source}: a shard changed while it was exported")
        episodes.append(_episode_columns(p, got["tilt"][e], got["shake"][e], sw, lo + e))
    cols = {k: np.concatenate([ep[k] for ep in episodes]) for k in episodes[0]}
    stage = [
        name
        for e in range(n_ep)
        for name in (*p.layout.stage, *("swing",) * int(p.swing_frames[lo + e]))
    ]
    sch = _frame_schema()
    arrays = {
        TACTILE: _nested_list(cols[TACTILE]),
        OBS_STATE: schema.tensor_array(cols[OBS_STATE]),
        ACTION: schema.tensor_array(cols[ACTION]),
        STAGE: pa.array(stage, pa.string()),
        **{k: pa.array(cols[k]) for k in (TACTILE_VALID, OBJECT_ANGLE, STATE_VALID)},
        **{k: pa.array(cols[k]) for k in DEFAULT_FEATURES},
    }
    table = pa.Table.from_arrays([arrays[fl.name] for fl in sch], schema=sch)
    _write_parquet(tmp / _data_path(part), table)
    rows: dict[str, list[Any]] = {}
    chunk = _chunk_file(part)
    scalar_rows = scal.to_pylist()
    for e in range(n_ep):
        ep_stats = stats.episode_stats(episodes[e], feats)
        row: dict[str, Any] = {
            "episode_index": lo + e,
            "tasks": [p.tasks[int(p.task_index[lo + e])]],
            "length": int(p.lengths[lo + e]),
            "data/chunk_index": chunk["chunk_index"],
            "data/file_index": chunk["file_index"],
            "dataset_from_index": int(p.starts[lo + e]),
            "dataset_to_index": int(p.starts[lo + e + 1]),
            "meta/episodes/chunk_index": chunk["chunk_index"],
            "meta/episodes/file_index": chunk["file_index"],
            **scalar_rows[e],
        }
        for key, st in ep_stats.items():
            for name, value in st.items():
                row[f"stats/{key}/{name}"] = np.asarray(value).tolist()
        for k, v in row.items():
            rows.setdefault(k, []).append(v)
    _write_parquet(tmp / _episodes_path(part), pa.Table.from_pydict(rows))
    return n_ep


def _nested_list(values: np.ndarray) -> pa.Array:
    """(N, a, b, c) float32 as N rows of list<list<list<float32>>> (datasets' ArrayND storage)."""
    arr: pa.Array = pa.array(np.ascontiguousarray(values, np.float32).reshape(-1))
    for size in reversed(values.shape[1:]):
        n = len(arr) // size
        arr = pa.ListArray.from_arrays(pa.array(np.arange(n + 1, dtype=np.int32) * size), arr)
    return arr


def _write_parquet(path: Path, table: pa.Table) -> None:
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="snappy")  # as LeRobot writes its files
    schema.atomic_write_bytes(path, sink.getvalue().to_pybytes())


def _episode_stats(tmp: Path) -> list[dict[str, stats.Stats]]:
    """Every episode's stats, read back from the episodes files (a resume kept some)."""
    out: list[dict[str, stats.Stats]] = []
    for path in sorted((tmp / "meta" / "episodes").glob("*/*.parquet")):
        table = pq.read_table(path)
        names = [c for c in table.column_names if c.startswith("stats/")]
        cols = {c: table.column(c).to_pylist() for c in names}
        for i in range(table.num_rows):
            ep: dict[str, stats.Stats] = {}
            for c in names:
                _, key, stat = c.split("/", 2)
                ep.setdefault(key, {})[stat] = np.asarray(cols[c][i])
            out.append(ep)
    return out


def _robot_type(manifest: dict[str, Any]) -> str:
    backend = str(manifest.get("backend", "sim"))
    return ROBOT_TYPES.get(backend, f"reactorx150_xm430-w350_{backend}")


def _write_meta(source: Path, tmp: Path, manifest: dict[str, Any], p: Plan) -> None:
    agg = stats.aggregate(_episode_stats(tmp))
    schema.write_json(tmp / "meta" / "stats.json", stats.to_json(agg))
    _write_tasks(tmp / "meta" / "tasks.parquet", p.tasks)
    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": _robot_type(manifest),
        "total_episodes": p.episodes,
        "total_frames": p.total_frames,
        "total_tasks": len(p.tasks),
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILES_SIZE_MB,
        "video_files_size_in_mb": VIDEO_FILES_SIZE_MB,
        "fps": p.layout.fps,
        "splits": {"train": f"0:{p.episodes}"},
        "data_path": DATA_PATH,
        "video_path": None,
        "features": features(),
        "swingctl": {
            "source_recipe": manifest.get("recipe_name"),
            "source_recipe_hash": manifest.get("recipe_hash"),
            "source_schema_version": manifest.get("schema_version"),
            "backend": manifest.get("backend"),
            "arm": "ReactorX-150",
            "servos": {name: "XM430-W350-T" for name in SERVOS},
            "tactile": "GelSight marker field, 12 x 14 markers, (dx, dy) in marker pitches",
            "control_rate_hz": p.layout.control_hz,
            "swing_rate_hz": p.layout.swing_hz,
            "frames": "tilt fields (one per tilt angle), shake frames, then (schema 5) one per "
            "control sample of the swing; times from the tilt; fps is the shake's frame rate",
            "action": "tilt and shake: the recipe's commanded trajectory at each frame (not "
            "measured); swing: the command the dataset stores, the force the grasp's",
            "state": "swing frames only: the measured wrist z, wrist angle, gripper width and "
            "the in-hand angle (deg); zeros where observation.state_valid is false",
            "tactile_valid": "observation.tactile is zeros where this is false (swing frames)",
            "episodes_with_swing": int((p.swing_frames > 0).sum()),
            "skipped_trials": p.skipped,
        },
    }
    schema.write_json(tmp / "meta" / "info.json", info)
    from swingctl.export import card

    schema.atomic_write_bytes(tmp / "README.md", card.render(source, manifest, info).encode())


def _write_tasks(path: Path, tasks: list[str]) -> None:
    """meta/tasks.parquet as LeRobot writes it (`pandas.DataFrame({"task_index": ...},
    index=tasks).to_parquet`): pandas reads the task strings back as the index."""
    pandas_meta = {
        "index_columns": ["__index_level_0__"],
        "column_indexes": [],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
             "numpy_type": "int64", "metadata": None},
            {"name": None, "field_name": "__index_level_0__", "pandas_type": "unicode",
             "numpy_type": "object", "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }  # fmt: skip
    table = pa.table(
        {"task_index": pa.array(range(len(tasks)), pa.int64()), "__index_level_0__": tasks},
    ).replace_schema_metadata({"pandas": json.dumps(pandas_meta)})
    _write_parquet(path, table)


def _install(tmp: Path, out: Path) -> None:
    """The complete export at `out`: a rename; an existing `out` (forced) is moved aside
    first and removed once the new one is in place."""
    old = None
    if out.is_dir() and any(out.iterdir()):
        old = out.parent / f".{out.name}.export-old"
        if old.exists():
            shutil.rmtree(old)
        os.replace(out, old)
    elif out.is_dir():
        out.rmdir()
    os.replace(tmp, out)
    if old is not None:
        shutil.rmtree(old)
