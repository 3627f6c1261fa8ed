"""A dataset's trials as a Rerun recording, from the stored fields alone (`swingctl view DIR`).

The recording follows the trial convention of swingctl/record/recording.py (the same entities, the
same timelines and blueprint as a collect's recording at `summary` or `frames` level):
`trial/stage` marks, `tactile/field` and `tactile/markers` for the tilt fields (summary) and
every shake frame (frames), and `trial/outcome`, `trial/width`, `trial/final_angle`. A dataset
keeps no robot or object series, so those views stay empty. Each field is placed where the
collect read it: tilt and shake read times come from the recipe's own stage trajectories (the
grasp, whose length only the backend knows, is given GRASP_S).

Shards are read one record batch at a time: a large dataset streams through in bounded memory.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import rerun as rr

from swingctl.common.errors import UserError
from swingctl.data import dataset
from swingctl.record.levels import Level
from swingctl.record.recording import TRIAL_SLOT_S, Recorder

# the levels a dataset can fill (it holds no scene or frame images)
DATASET_LEVELS: dict[str, Level] = {"summary": "summary", "frames": "frames"}

GRASP_S = 0.3  # where the tilt starts in a trial's slot (the grasp's length is the backend's)
BATCH_ROWS = 64  # trials per record batch read: bounds the memory a view holds


@dataclass(frozen=True)
class TrialLayout:
    """Offsets (s) from a trial's start: stage starts, tilt field and shake frame reads."""

    tilt_start: float
    tilt_reads: np.ndarray  # one per tilt angle: the end of its averaging window
    shake_start: float
    shake_reads: np.ndarray  # one per shake frame
    swing_start: float


def layout(manifest: dict[str, Any]) -> TrialLayout:
    """The read times of the recipe's tilt and shake trajectories."""
    from stages import shake, tilt
    from swingctl.config.recipe import from_dict

    recipe = from_dict(manifest["recipe"], "the dataset's recipe")
    width, force = recipe.grasp.width_mm / 1000.0, recipe.grasp.force_n
    t = tilt.trajectory(recipe.tilt, width, force)
    per_angle = tilt.frames_per_angle(recipe.tilt)
    tilt_reads = GRASP_S + (np.asarray(t.tactile_at)[per_angle - 1 :: per_angle] + 1) / t.rate_hz
    shake_start = GRASP_S + len(t.wrist_angle) / t.rate_hz
    s = shake.trajectory(recipe.shake, width, force)
    shake_reads = shake_start + (np.asarray(s.tactile_at) + 1) / s.rate_hz
    swing_start = shake_start + len(s.wrist_angle) / s.rate_hz
    return TrialLayout(GRASP_S, tilt_reads, shake_start, shake_reads, swing_start)


def batches(root: Path) -> Iterator[pa.RecordBatch]:
    """Every trial of the dataset, a bounded batch at a time, in shard order."""
    for path in dataset.shard_files(root):
        try:
            yield from pq.ParquetFile(path).iter_batches(batch_size=BATCH_ROWS)
        except (OSError, pa.ArrowException) as exc:
            raise UserError(f"{path}: corrupt shard ({exc})") from None


def log_trial(
    rec: Recorder, row: dict[str, Any], tilt: np.ndarray, shake: np.ndarray, at: TrialLayout
) -> None:
    """One stored trial, as `Recorder.log_trial` logs a live one at rec.level."""
    stream = rec.stream
    if stream is None:
        return
    tid = int(row["trial_id"])
    start = tid * TRIAL_SLOT_S
    stream.set_time("trial", sequence=tid)
    explored = row["outcome"] != "grasp_failed"
    ran_swing = row["outcome"] in ("ok", "dropped")
    marks = [("grasp", 0.0)]
    if explored:
        marks += [("tilt", at.tilt_start), ("shake", at.shake_start)]
    if ran_swing:
        marks.append(("swing", at.swing_start))
    for name, offset in marks:
        stream.set_time(rec.time_name, duration=start + offset)
        stream.log("trial/stage", rr.TextLog(name))
    if explored:
        rec.log_fields(start + at.tilt_reads[: len(tilt)], tilt, tid)
        if rec.level != "summary":
            rec.log_fields(start + at.shake_reads[: len(shake)], shake, tid)
    stream.set_time(rec.time_name, duration=start + (at.swing_start if explored else GRASP_S))
    width, final = float(row["width_mm"]), float(row["final_angle_deg"])
    text = f"trial {tid} {row['object_id']}: {row['outcome']}, width {width:.2f} mm"
    if np.isfinite(final):
        text += f", final {final:.1f} deg"
    level = "INFO" if row["outcome"] == "ok" else "WARN"
    stream.log("trial/outcome", rr.TextLog(text, level=level))
    stream.log("trial/width", rr.Scalars(width))
    if np.isfinite(final):
        stream.log("trial/final_angle", rr.Scalars(final))


def _style(rec: Recorder) -> None:
    """One point per trial: a scatter, not a line (as a collect's recording has it)."""
    for entity, name in (("trial/final_angle", "final angle"), ("trial/width", "width")):
        rec.log(
            entity, rr.SeriesPoints(names=name, markers="circle", marker_sizes=3.0), static=True
        )


def record(root: Path, path: Path, level: str = "frames") -> int:
    """Write the dataset at `root` as a recording at `path`; return the trials written."""
    rec_level = DATASET_LEVELS.get(level)
    if rec_level is None:
        raise UserError(f"--level {level}: a dataset holds what summary and frames show")
    manifest = dataset.read_manifest(root)
    if not dataset.shard_files(root):
        raise UserError(f"{root}: the dataset holds no trials yet")
    at = layout(manifest)
    name = str(manifest.get("recipe_name") or root.name)
    text = json.dumps(manifest.get("recipe", {}), indent=2, sort_keys=True)
    n = 0
    with Recorder(
        "dataset", path=path, recipe_name=name, recipe_text=text, level=rec_level
    ) as rec:  # fmt: skip
        _style(rec)
        for batch in batches(root):
            table = dataset.upgrade_table(pa.Table.from_batches([batch]))
            tilt = dataset.tensor_numpy(table.column("tilt"))
            shake = dataset.tensor_numpy(table.column("shake"))
            scalars = table.drop_columns(list(dataset.TENSOR_COLUMNS)).to_pylist()
            for k, row in enumerate(scalars):
                log_trial(rec, row, tilt[k], shake[k], at)
                n += 1
    return n
