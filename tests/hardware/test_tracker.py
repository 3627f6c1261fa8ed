"""The GelSight marker tracker on the real GelSight Mini video and on rendered frames."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from backends.base import FIELD_COLS, FIELD_ROWS
from backends.hardware.tracker import (
    MarkerTracker,
    TrackerError,
    detect_markers,
    parse_grid,
    to_model_grid,
)
from backends.tactile_image import reference_grid, render_markers


def test_every_visible_marker_is_found_on_the_reference_frame(gelsight_data):
    frame = cv2.imread(str(gelsight_data / "frame000.png"))
    assert frame.shape == (240, 320, 3)
    assert len(detect_markers(frame).centres) == 80  # 8 x 10, the top row cut in half
    tracker = MarkerTracker(8, 10)
    tracker.set_reference(frame)
    assert tracker.valid.all()
    assert 31.0 < tracker.pitch < 32.5
    # rows and columns are ordered in the image: row i lies above row i+1, col j left of j+1
    ref = tracker.reference
    assert np.all(np.diff(ref[..., 1], axis=0) > 25) and np.all(np.diff(ref[..., 0], axis=1) > 25)
    with pytest.raises(
        TrackerError, match=r"8 x 10 marker grid, larger than the configured 7 x 10"
    ):
        MarkerTracker(7, 10).set_reference(frame)


def test_markers_are_followed_through_the_whole_video_without_swaps(gelsight_data):
    capture = cv2.VideoCapture(str(gelsight_data / "mini_example.avi"))
    tracker = MarkerTracker(8, 10)
    prev, frames, worst_jump, min_valid, shown98 = None, 0, 0.0, 80, None
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        positions = tracker.update(frame)
        frames += 1
        if prev is not None:
            worst_jump = max(worst_jump, float(np.linalg.norm(positions - prev, axis=-1).max()))
        prev = positions
        min_valid = min(min_valid, int(tracker.valid.sum()))
        # the grid never folds: neighbours stay about one pitch apart, in order
        dx = np.diff(positions, axis=1)
        dy = np.diff(positions, axis=0)
        assert (
            dx[..., 0].min() > 0.5 * tracker.pitch
            and np.abs(dx[..., 1]).max() < 0.5 * tracker.pitch
        )
        assert (
            dy[..., 1].min() > 0.5 * tracker.pitch
            and np.abs(dy[..., 0]).max() < 0.5 * tracker.pitch
        )
        if frames == 99:
            shown98 = tracker.displacement_px().copy(), tracker.valid.copy()
    capture.release()
    print(
        f"max jump {worst_jump:.2f} px = {worst_jump / tracker.pitch:.3f} pitch, "
        f"fewest markers matched {min_valid}/80"
    )
    assert frames == 219
    assert worst_jump < 0.5 * tracker.pitch
    assert min_valid >= 68  # the top row slides out of view while pressed; the rest is seen
    # frame 98 is pressed and sheared: markers moved several px, in a smooth field
    disp, valid = shown98
    assert np.abs(disp[valid]).max() > 6.0
    assert np.abs(np.diff(disp, axis=1)).max() < 0.3 * tracker.pitch


@pytest.mark.parametrize("rows, cols, pitch", [(12, 14, 21.0), (8, 10, 31.5)])
def test_rendered_displacements_are_recovered_within_0_2_px(rows, cols, pitch):
    rng = np.random.default_rng(7)
    ref = reference_grid(rows, cols, pitch)
    tracker = MarkerTracker(rows, cols, dot_diameter_px=9.0)
    tracker.set_reference(render_markers(ref, rng=rng))
    x, y = ref[..., 0], ref[..., 1]
    worst = 0.0
    for k in range(1, 16):
        s = k / 15  # press and shear a little more each frame, with a twist
        bump = np.exp(-((x - 160) ** 2 + (y - 120) ** 2) / (2 * 60**2))
        true = np.stack(
            [
                3.0 * s * bump + 1.5 * s - 0.01 * s * (y - 120),
                -2.0 * s * np.sin(x / 80) + 0.01 * s * (x - 160),
            ],
            axis=-1,
        )
        tracker.update(render_markers(ref + true, rng=rng))
        inside = np.all((ref + true > 6) & (ref + true < np.array([314, 234])), axis=-1)
        err = np.abs(tracker.displacement_px() - true)[inside]
        worst = max(worst, float(err.max()))
    print(f"{rows}x{cols}: worst displacement error {worst:.3f} px")
    assert worst < 0.2
    assert tracker.valid.all()


def test_model_grid_resampling_keeps_corners_and_linear_fields():
    r, c = np.mgrid[0:8, 0:10].astype(float)
    field = np.stack([0.1 * c, -0.2 * r + 0.05 * c], axis=-1)
    out = to_model_grid(field)
    assert out.shape == (FIELD_ROWS, FIELD_COLS, 2) and out.dtype == np.float32
    assert np.allclose(out[0, 0], field[0, 0]) and np.allclose(out[-1, -1], field[-1, -1])
    rr, cc = np.meshgrid(
        np.linspace(0, 7, FIELD_ROWS), np.linspace(0, 9, FIELD_COLS), indexing="ij"
    )
    assert np.allclose(out[..., 0], 0.1 * cc, atol=1e-6)
    assert np.allclose(out[..., 1], -0.2 * rr + 0.05 * cc, atol=1e-6)
    same = np.random.default_rng(0).normal(size=(FIELD_ROWS, FIELD_COLS, 2))
    assert np.allclose(to_model_grid(same), same, atol=1e-6)


def test_grid_setting_is_parsed_or_refused():
    assert parse_grid("8x10") == (8, 10) and parse_grid("12X14") == (12, 14)
    for bad in ("8", "8x", "axb", "1x10", "8x10x2"):
        with pytest.raises(TrackerError, match="grid"):
            parse_grid(bad)


def test_pressed_frame_png_shows_the_markers_still_in_view(gelsight_data):
    frame = cv2.imread(str(gelsight_data / "frame098.png"))
    det = detect_markers(frame)
    # the top row has slid (almost) out of view; the 7 x 10 below it are all found
    assert int((det.centres[:, 1] > 16).sum()) == 70
