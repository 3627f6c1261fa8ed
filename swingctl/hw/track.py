"""`swingctl hw track`: the GelSight marker tracker run over a video, the markers'
displacement from the first frame saved as a (frames, R, C, 2) field."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from rich.progress import Progress

from backends.hardware.gelsight import CameraError, open_capture
from backends.hardware.tracker import MarkerTracker, TrackerError, parse_grid, to_model_grid
from swingctl.common.errors import UserError


def _track(
    capture: Any, tracker: MarkerTracker, *, pixels: bool, model_grid: bool, progress: Progress
) -> tuple[list[np.ndarray], list[int], list[float]]:
    """Every frame's field, how many markers were found in it, and the largest jump of a
    marker from the frame before (px)."""
    total = int(capture.get(7)) or None  # CAP_PROP_FRAME_COUNT
    fields, valid_counts, jumps = [], [], []
    prev = None
    with progress:
        task = progress.add_task("track", total=total)
        while True:
            ok, frame = capture.read()
            if not ok:
                break
            positions = tracker.update(frame)
            if prev is not None:
                jumps.append(float(np.linalg.norm(positions - prev, axis=-1).max()))
            prev = positions
            disp = tracker.displacement_px()
            if not pixels:
                disp = disp / tracker.pitch
            fields.append(to_model_grid(disp) if model_grid else disp.astype(np.float32))
            assert tracker.valid is not None
            valid_counts.append(int(tracker.valid.sum()))
            progress.advance(task)
    return fields, valid_counts, jumps


def track_video(
    video: Path,
    out: Path,
    *,
    grid: str,
    dot_diameter: float,
    model_grid: bool,
    pixels: bool,
    progress: Progress,
) -> dict[str, Any]:
    """Track the markers through `video`, save the field to `out` (.npy); its summary."""
    try:
        rows, cols = parse_grid(grid)
    except TrackerError as exc:
        raise UserError(str(exc)) from None
    if out.suffix != ".npy":
        raise UserError(f"--out {out} must end in .npy")
    try:
        capture, _ = open_capture(str(video))
    except CameraError as exc:
        raise UserError(str(exc)) from None
    tracker = MarkerTracker(rows, cols, dot_diameter_px=dot_diameter)
    try:
        fields, valid_counts, jumps = _track(
            capture, tracker, pixels=pixels, model_grid=model_grid, progress=progress
        )
    except TrackerError as exc:
        raise UserError(f"{video}: {exc}") from None
    finally:
        capture.release()
    if not fields:
        raise UserError(f"video {video} has no readable frames")
    field = np.stack(fields)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.save(out, field)
    return {
        "video": str(video),
        "out": str(out),
        "frames": len(fields),
        "grid": [rows, cols],
        "shape": list(field.shape),
        "pitch_px": round(tracker.pitch, 2),
        "markers_found_min": min(valid_counts),
        "markers": rows * cols,
        "max_jump_px": round(max(jumps, default=0.0), 2),
        "max_displacement": round(float(np.abs(field).max()), 3),
        "units": "px" if pixels else "pitch",
    }
