"""Draw a synthetic GelSight frame: dark marker dots on a lit gel, at given positions.

Used to test the marker tracker against known displacements, and by the sim to show what
its gel would look like. The dots are drawn anti-aliased with sub-pixel centres (cv2's
fixed-point `shift`), so a dot's intensity centroid lies where it was asked to be.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

_SHIFT = 4  # 1/16 px sub-pixel precision for the dot centres


def reference_grid(
    rows: int, cols: int, pitch_px: float, size_hw: tuple[int, int] = (240, 320)
) -> np.ndarray:
    """Marker positions (rows, cols, 2 as x, y) of a square grid centred in the image."""
    h, w = size_hw
    xs = (np.arange(cols) - (cols - 1) / 2) * pitch_px + (w - 1) / 2
    ys = (np.arange(rows) - (rows - 1) / 2) * pitch_px + (h - 1) / 2
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx, gy], axis=-1)


@functools.lru_cache(maxsize=8)
def _lit_gel(h: int, w: int) -> np.ndarray:
    """The LEDs light the gel unevenly: a gentle gradient, as in real frames (cached: it is
    the same for every frame of a size, and recomputing it was most of a frame's cost)."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    base = np.stack([150 + 40 * xx / w, 150 + 30 * yy / h, 110 + 30 * (1 - xx / w)], axis=-1)
    base = base.astype(np.float32)
    base.setflags(write=False)
    return base


def render_markers(
    positions_px: np.ndarray,
    size_hw: tuple[int, int] = (240, 320),
    dot_radius_px: float = 4.5,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Draw markers at `positions_px` (R, C, 2 as x, y pixels) on a gel; uint8 H x W x 3 (BGR).

    The gel is a smooth bluish gradient like the GelSight Mini's illumination; with `rng`,
    a little sensor noise (sigma 2 grey levels) is added. NaN positions are not drawn.
    """
    h, w = size_hw
    base = _lit_gel(h, w)
    mask = np.zeros((h, w), np.uint8)
    scale = 1 << _SHIFT
    # draw the mask at 255 anti-aliased, then blend: a dot darkens the gel by its coverage
    for x, y in np.asarray(positions_px, dtype=float).reshape(-1, 2):
        if not (np.isfinite(x) and np.isfinite(y)):
            continue
        centre = (round(x * scale), round(y * scale))
        cv2.circle(mask, centre, round(dot_radius_px * scale), 255, -1, cv2.LINE_AA, _SHIFT)
    coverage = mask.astype(np.float32)[..., None] / 255.0
    dot = np.array([25, 25, 20], np.float32)
    img = base * (1 - coverage) + dot * coverage
    if rng is not None:
        img += rng.normal(0.0, 2.0, img.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8)
