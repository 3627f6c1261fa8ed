"""GelSight marker tracking: dots found on each frame, matched to the grid frame to frame.

`detect_markers` finds the dark dots: the gel's uneven lighting is removed by a grey-level
closing (which erases the dots and keeps the background), the darkness left is thresholded
into blobs, and each blob's centre is the darkness-weighted centroid over the blob and a
ring around it (the anti-aliased edge carries sub-pixel information).

`MarkerTracker` takes the undeformed reference frame, fits a square lattice to its dots
(pitch from nearest neighbours, orientation from their directions) and gives every dot its
(row, col) in a `rows x cols` grid (a setting: the paper's sensor has 12 x 14, the GelSight
Mini about 8 x 10). On each later frame every marker is matched to the nearest detection
of its predicted position, only if the match is mutual and nearer than `gate` pitches, so a
marker can never jump to a neighbour's dot (an identity swap needs a jump of one pitch).
Markers without a match (out of view, merged, occluded) are carried by the mean motion of
their matched neighbours and flagged in `valid`.

The displacement field is positions minus reference, in units of the sensor's pitch, and
`to_model_grid` resamples it bilinearly (corner markers onto corner markers) to the
model's FIELD_ROWS x FIELD_COLS when the sensor's grid differs.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from backends.base import FIELD_COLS, FIELD_ROWS


class TrackerError(ValueError):
    """A frame where the marker grid cannot be found or does not fit the configured grid."""


@dataclass(frozen=True)
class Detections:
    centres: np.ndarray  # (K, 2) x, y px
    areas: np.ndarray  # (K,) px
    clipped: np.ndarray  # (K,) bool: the blob touches the image border


def _gray(frame: np.ndarray) -> np.ndarray:
    if frame.ndim == 3:
        frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    return frame.astype(np.float32)


def darkness_map(frame: np.ndarray, dot_diameter_px: float = 11.0) -> np.ndarray:
    """How much darker than the local gel each pixel is (float32, >= 0)."""
    gray = _gray(frame)
    k = int(2 * round(dot_diameter_px * 0.9) + 1)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    background = cv2.morphologyEx(gray, cv2.MORPH_CLOSE, kernel, borderType=cv2.BORDER_REFLECT)
    return np.maximum(background - gray, 0.0)


def detect_markers(
    frame: np.ndarray,
    dot_diameter_px: float = 11.0,
    min_contrast: float = 12.0,
    min_area_frac: float = 0.1,
) -> Detections:
    """Dark dots on the gel: centres (darkness-weighted), areas, and border contact."""
    dark = darkness_map(frame, dot_diameter_px)
    h, w = dark.shape
    level = max(min_contrast, 0.3 * float(np.percentile(dark, 99.5)))
    binary = (dark > level).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(binary, connectivity=8)
    expected_area = np.pi * (dot_diameter_px / 2) ** 2
    # the noise floor: darkness below it carries no position information
    floor = 0.5 * float(np.median(dark[dark > 0])) if np.any(dark > 0) else 0.0
    centres, areas, clipped = [], [], []
    pad = 2
    for k in range(1, n):
        x, y, bw, bh, area = stats[k]
        if area < min_area_frac * expected_area or area > 4 * expected_area:
            continue
        x0, y0 = max(0, x - pad), max(0, y - pad)
        x1, y1 = min(w, x + bw + pad), min(h, y + bh + pad)
        blob = (labels[y0:y1, x0:x1] == k).astype(np.uint8)
        ring = cv2.dilate(blob, np.ones((2 * pad + 1, 2 * pad + 1), np.uint8))
        # exclude other blobs' pixels from the ring
        ring[(labels[y0:y1, x0:x1] != k) & (labels[y0:y1, x0:x1] != 0)] = 0
        patch = dark[y0:y1, x0:x1]
        # weigh only the dot itself: below a fifth of its depth is mostly sensor noise
        cut = max(floor, 0.2 * float(patch[blob > 0].max()))
        weight = np.maximum(patch - cut, 0.0) * ring
        total = float(weight.sum())
        if total <= 0:
            continue
        yy, xx = np.mgrid[y0:y1, x0:x1]
        centres.append(((weight * xx).sum() / total, (weight * yy).sum() / total))
        areas.append(float(area))
        clipped.append(x == 0 or y == 0 or x + bw >= w or y + bh >= h)
    return Detections(
        np.asarray(centres, dtype=np.float64).reshape(-1, 2),
        np.asarray(areas, dtype=np.float64),
        np.asarray(clipped, dtype=bool),
    )


def _lattice(points: np.ndarray) -> tuple[float, float]:
    """Pitch and orientation (rad, in [-pi/4, pi/4)) of a square lattice of points."""
    d = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)
    np.fill_diagonal(d, np.inf)
    nearest = np.sort(d, axis=1)[:, :4]
    pitch = float(np.median(nearest[:, 0]))
    pairs: list[np.ndarray] = []
    for i in range(len(points)):
        for j in np.argsort(d[i])[:4]:
            if d[i, j] < 1.3 * pitch:
                pairs.append(points[j] - points[i])
    vecs = np.asarray(pairs)
    ang = np.arctan2(vecs[:, 1], vecs[:, 0])
    # fourfold symmetry: average the angle times four on the circle
    theta = float(np.angle(np.mean(np.exp(4j * ang)))) / 4
    lengths = np.linalg.norm(vecs, axis=1)
    return float(np.median(lengths)), theta


def fit_grid(
    det: Detections, rows: int, cols: int, image_hw: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray, float]:
    """Assign the reference frame's dots to a rows x cols grid.

    Returns positions (rows, cols, 2), valid (rows, cols) and the pitch (px). Grid cells
    with no dot (partly out of view) get the lattice's prediction and valid = False.
    """
    pts = det.centres
    if len(pts) < 4:
        raise TrackerError(f"only {len(pts)} markers found on the reference frame")
    pitch, theta = _lattice(pts[~det.clipped] if (~det.clipped).sum() >= 4 else pts)
    c, s = np.cos(theta), np.sin(theta)
    rot = np.array([[c, s], [-s, c]])  # image -> lattice axes
    centre = pts[np.argmin(np.linalg.norm(pts - pts.mean(0), axis=1))]
    local = (pts - centre) @ rot.T / pitch
    idx = np.rint(local).astype(int)  # (K, 2) as (col, row)
    # refine the lattice by least squares on the unclipped dots: p = o + j*a + i*b
    good = ~det.clipped
    design = np.column_stack([np.ones(len(pts)), idx[:, 0], idx[:, 1]])
    coef, *_ = np.linalg.lstsq(design[good], pts[good], rcond=None)
    resid = np.linalg.norm(design @ coef - pts, axis=1)
    keep = resid < 0.35 * pitch
    idx, pts_k, res_k = idx[keep], pts[keep], resid[keep]
    jmin, jmax = idx[:, 0].min(), idx[:, 0].max()
    imin, imax = idx[:, 1].min(), idx[:, 1].max()
    found_rows, found_cols = imax - imin + 1, jmax - jmin + 1
    if found_rows > rows or found_cols > cols:
        raise TrackerError(
            f"the reference frame shows a {found_rows} x {found_cols} marker grid, "
            f"larger than the configured {rows} x {cols}"
        )
    h, w = image_hw

    mid_j, mid_i = (jmin + jmax) / 2, (imin + imax) / 2

    def room(j: float, i: float, axis: int) -> float:
        """How far inside the image the lattice point (col j, row i) lies along `axis`."""
        p = coef[0] + j * coef[1] + i * coef[2]
        size = w if axis == 0 else h
        return float(min(p[axis], size - 1 - p[axis]))

    # add missing cols/rows on the side whose next line lies more inside the image
    while jmax - jmin + 1 < cols:
        if room(jmax + 1, mid_i, 0) >= room(jmin - 1, mid_i, 0):
            jmax += 1
        else:
            jmin -= 1
    while imax - imin + 1 < rows:
        if room(mid_j, imax + 1, 1) >= room(mid_j, imin - 1, 1):
            imax += 1
        else:
            imin -= 1
    ii, jj = np.mgrid[imin : imin + rows, jmin : jmin + cols]
    positions = coef[0] + jj[..., None] * coef[1] + ii[..., None] * coef[2]
    valid = np.zeros((rows, cols), bool)
    best = np.full((rows, cols), np.inf)
    for (j, i), p, r in zip(idx, pts_k, res_k, strict=True):
        ci, cj = i - imin, j - jmin
        if r < best[ci, cj]:  # two dots in one cell: keep the one nearer the lattice
            best[ci, cj] = r
            positions[ci, cj] = p
            valid[ci, cj] = True
    return positions, valid, pitch


def to_model_grid(field: np.ndarray, rows: int = FIELD_ROWS, cols: int = FIELD_COLS) -> np.ndarray:
    """Resample a (R, C, 2) field to (rows, cols, 2), bilinear with corners on corners."""
    r0, c0 = field.shape[:2]
    if (r0, c0) == (rows, cols):
        return field.astype(np.float32)
    ys = np.linspace(0, r0 - 1, rows)
    xs = np.linspace(0, c0 - 1, cols)
    y0 = np.clip(np.floor(ys).astype(int), 0, max(r0 - 2, 0))
    x0 = np.clip(np.floor(xs).astype(int), 0, max(c0 - 2, 0))
    fy = (ys - y0)[:, None, None]
    fx = (xs - x0)[None, :, None]
    y1, x1 = np.minimum(y0 + 1, r0 - 1), np.minimum(x0 + 1, c0 - 1)
    f = field.astype(np.float64)
    top = f[y0][:, x0] * (1 - fx) + f[y0][:, x1] * fx
    bottom = f[y1][:, x0] * (1 - fx) + f[y1][:, x1] * fx
    return (top * (1 - fy) + bottom * fy).astype(np.float32)


class MarkerTracker:
    """Follow a rows x cols marker grid from a reference frame through a sequence."""

    def __init__(
        self,
        rows: int,
        cols: int,
        dot_diameter_px: float = 11.0,
        gate: float = 0.45,
        min_contrast: float = 12.0,
    ) -> None:
        if rows < 2 or cols < 2:
            raise TrackerError(f"a marker grid needs at least 2 x 2 markers, not {rows} x {cols}")
        self.rows, self.cols = rows, cols
        self.dot_diameter_px = dot_diameter_px
        self.gate = gate  # in pitches: well under the 1 pitch an identity swap needs
        self.min_contrast = min_contrast
        self.reference: np.ndarray | None = None
        self.positions: np.ndarray | None = None
        self.valid: np.ndarray | None = None
        self.pitch = 0.0
        self.frames = 0

    def _detect(self, frame: np.ndarray) -> Detections:
        return detect_markers(frame, self.dot_diameter_px, self.min_contrast)

    def set_reference(self, frame: np.ndarray) -> None:
        """The undeformed frame: every later displacement is measured against it."""
        det = self._detect(frame)
        self.reference, self.valid, self.pitch = fit_grid(
            det, self.rows, self.cols, frame.shape[:2]
        )
        self.positions = self.reference.copy()
        self.frames = 1

    def update(self, frame: np.ndarray) -> np.ndarray:
        """Track one frame; returns positions (rows, cols, 2) px."""
        if self.positions is None or self.reference is None:
            self.set_reference(frame)
            assert self.positions is not None
            return self.positions.copy()
        det = self._detect(frame)
        prev = self.positions.reshape(-1, 2)
        matched = self._match(prev, det.centres, np.ones(len(prev), bool))
        new = prev.copy()
        ok = matched >= 0
        new[ok] = det.centres[matched[ok]]
        # second pass: the unmatched move with their matched neighbours, then try again
        if (~ok).any() and ok.any():
            new[~ok] = prev[~ok] + self._neighbour_motion(new - prev, ok)[~ok]
            free = np.ones(len(det.centres), bool)
            free[matched[ok]] = False
            again = self._match(new, det.centres, ~ok, free)
            hit = again >= 0
            new[hit] = det.centres[again[hit]]
            ok = ok | hit
        self.positions = new.reshape(self.rows, self.cols, 2)
        self.valid = ok.reshape(self.rows, self.cols)
        self.frames += 1
        return self.positions.copy()

    def _match(
        self,
        predicted: np.ndarray,
        centres: np.ndarray,
        want: np.ndarray,
        free: np.ndarray | None = None,
    ) -> np.ndarray:
        """Index of each marker's detection (-1: none): mutual nearest and within the gate."""
        out = np.full(len(predicted), -1)
        if len(centres) == 0:
            return out
        d = np.linalg.norm(predicted[:, None, :] - centres[None, :, :], axis=-1)
        if free is not None:
            d[:, ~free] = np.inf
        d[~want] = np.inf
        nearest_det = np.argmin(d, axis=1)
        nearest_marker = np.argmin(d, axis=0)
        for m in np.flatnonzero(want):
            k = nearest_det[m]
            if d[m, k] < self.gate * self.pitch and nearest_marker[k] == m:
                out[m] = k
        return out

    def _neighbour_motion(self, motion: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """Mean motion of the matched markers within 1.5 pitches (of the reference)."""
        assert self.reference is not None
        ref = self.reference.reshape(-1, 2)
        d = np.linalg.norm(ref[:, None, :] - ref[None, :, :], axis=-1)
        near = (d < 1.5 * self.pitch) & ok[None, :]
        counts = near.sum(axis=1)
        mean = (near[..., None] * motion[None, :, :]).sum(axis=1) / np.maximum(counts, 1)[:, None]
        fallback = motion[ok].mean(axis=0) if ok.any() else np.zeros(2)
        mean[counts == 0] = fallback
        return mean

    def displacement_px(self) -> np.ndarray:
        assert self.positions is not None and self.reference is not None
        return self.positions - self.reference

    def field(self) -> np.ndarray:
        """Displacement in sensor pitches on the model's grid (FIELD_ROWS, FIELD_COLS, 2)."""
        return to_model_grid(self.displacement_px() / self.pitch)


def parse_grid(text: str) -> tuple[int, int]:
    """'8x10' -> (8, 10)."""
    parts = text.lower().replace("*", "x").split("x")
    try:
        rows, cols = (int(p) for p in parts)
    except ValueError:
        raise TrackerError(f"grid must be ROWSxCOLS, e.g. 8x10, not {text!r}") from None
    if rows < 2 or cols < 2 or rows > 64 or cols > 64:
        raise TrackerError(f"grid {text!r}: rows and cols must be between 2 and 64")
    return rows, cols
