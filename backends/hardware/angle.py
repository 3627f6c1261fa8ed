"""The object's in-hand angle on the real rig: ArUco tags seen along the grasp axis.

Method, and why. The in-hand angle is the object's rotation about the grasp axis relative
to the gripper. No servo sees it (the object pivots between the pads), and the GelSight's
rotational field drifts and saturates once the object slips, which is exactly when the
swing-up needs the angle. So a camera looks along the grasp axis (its optical axis parallel
to the pads' normal) at two small printed ArUco tags: one on the object's rack, one on the
gripper's fixed finger. A tag weighs a fraction of a gram (the disks weigh 3.7-14.5 g) and
needs no wires, cv2.aruco finds its corners to sub-pixel precision, and a tag's in-plane
rotation follows from its corners alone, so no camera intrinsics are needed (a camera
tilted by e from the grasp axis errs by ~ 1 - cos e, 0.4% at 5 deg). The angle is the
object tag's rotation minus the gripper tag's, which cancels the camera's mounting angle and
the wrist's own pitch; configured without a gripper tag, the wrist pitch from the servos
is subtracted instead (a configured gripper tag out of view gives no measurement). Zero
is taken with the object hanging at rest (`zero()`), as base.py defines it, and successive
angles are unwrapped so a swing past 180 deg stays continuous. The object is in hand while
its tag is seen within `max_offset_px` of the gripper tag (a falling object leaves it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from backends.base import BackendError

_DICTIONARIES = {
    "4x4_50": cv2.aruco.DICT_4X4_50,
    "5x5_100": cv2.aruco.DICT_5X5_100,
    "6x6_250": cv2.aruco.DICT_6X6_250,
}


@dataclass(frozen=True)
class TagPose:
    tag_id: int
    centre: np.ndarray  # (2,) px
    angle: float  # rad, in-plane rotation of the tag's top edge, image x toward image y


@dataclass(frozen=True)
class AngleMeasurement:
    angle_rad: float  # in-hand, continuous; NaN if the object's tag is not seen
    object_seen: bool
    offset_px: float  # object tag centre to gripper tag centre (NaN without both)


def tag_poses(image: np.ndarray, dictionary: str = "4x4_50") -> dict[int, TagPose]:
    """Every ArUco tag in `image`, by id."""
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX  # sub-pixel corners
    detector = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(_DICTIONARIES[dictionary]), params
    )
    corners, ids, _ = detector.detectMarkers(image)
    poses = {}
    if ids is None:
        return poses
    for quad, tag_id in zip(corners, ids.ravel(), strict=True):
        c = quad.reshape(4, 2).astype(np.float64)
        # average the two horizontal edges and the two vertical ones (rotated by 90 deg)
        top, bottom = c[1] - c[0], c[2] - c[3]
        left, right = c[3] - c[0], c[2] - c[1]
        v = top + bottom + np.array([left[1] + right[1], -(left[0] + right[0])])
        poses[int(tag_id)] = TagPose(int(tag_id), c.mean(axis=0), math.atan2(v[1], v[0]))
    return poses


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class ArucoAngleSensor:
    """In-hand angle from an object tag and (optionally) a gripper tag, frame by frame.

    `sign` = +1 when the camera sees a swing-up as the tag turning from image x toward
    image y (clockwise on screen); -1 if it is mounted on the other side of the rig.
    """

    def __init__(
        self,
        object_tag: int = 1,
        gripper_tag: int | None = 0,
        sign: int = 1,
        dictionary: str = "4x4_50",
        max_offset_px: float = 200.0,
    ) -> None:
        if dictionary not in _DICTIONARIES:
            raise BackendError(f"unknown ArUco dictionary {dictionary!r}")
        self.object_tag, self.gripper_tag = object_tag, gripper_tag
        self.sign, self.dictionary, self.max_offset_px = sign, dictionary, max_offset_px
        self.zero_rad = 0.0
        self._last: float | None = None

    def _relative(self, image: np.ndarray, gripper_pitch_rad: float) -> tuple[float, float]:
        poses = tag_poses(image, self.dictionary)
        obj = poses.get(self.object_tag)
        if obj is None:
            return math.nan, math.nan
        if self.gripper_tag is None:
            return self.sign * obj.angle - gripper_pitch_rad, math.nan
        ref = poses.get(self.gripper_tag)
        if ref is None:  # not a different reference in silence: no measurement
            return math.nan, math.nan
        offset = float(np.linalg.norm(obj.centre - ref.centre))
        return self.sign * (obj.angle - ref.angle), offset

    def zero(self, image: np.ndarray, gripper_pitch_rad: float = 0.0) -> None:
        """The object hangs at rest now: call this angle 0."""
        raw, _ = self._relative(image, gripper_pitch_rad)
        if math.isnan(raw):
            raise BackendError(f"angle camera: object tag {self.object_tag} not in view")
        self.zero_rad = raw
        self._last = 0.0

    def measure(self, image: np.ndarray, gripper_pitch_rad: float = 0.0) -> AngleMeasurement:
        raw, offset = self._relative(image, gripper_pitch_rad)
        if math.isnan(raw):
            return AngleMeasurement(math.nan, False, offset)
        angle = _wrap(raw - self.zero_rad)
        if self._last is not None:  # unwrap: the nearest turn to the last angle
            angle = self._last + _wrap(angle - self._last)
        self._last = angle
        return AngleMeasurement(angle, True, offset)

    def in_hand(self, m: AngleMeasurement) -> bool:
        if not m.object_seen:
            return False
        return math.isnan(m.offset_px) or m.offset_px <= self.max_offset_px


def draw_tags(
    tags: list[tuple[int, float, float, float]],
    size_hw: tuple[int, int] = (480, 640),
    tag_px: int = 80,
    dictionary: str = "4x4_50",
) -> np.ndarray:
    """A synthetic camera image of tags (id, centre x, centre y, angle rad): for tests."""
    h, w = size_hw
    img = np.full((h, w), 200, np.uint8)
    d = cv2.aruco.getPredefinedDictionary(_DICTIONARIES[dictionary])
    for tag_id, cx, cy, angle in tags:
        marker = cv2.aruco.generateImageMarker(d, tag_id, tag_px)
        border = tag_px // 4  # a white quiet zone, as printed
        patch = cv2.copyMakeBorder(
            marker, border, border, border, border, cv2.BORDER_CONSTANT, value=255
        )
        s = patch.shape[0]
        # rotate about the patch centre by `angle` (image x toward image y) and place it
        m = cv2.getRotationMatrix2D(((s - 1) / 2, (s - 1) / 2), -math.degrees(angle), 1.0)
        m[:, 2] += (cx - (s - 1) / 2, cy - (s - 1) / 2)
        warped = cv2.warpAffine(patch, m, (w, h), flags=cv2.INTER_LINEAR, borderValue=0)
        mask = cv2.warpAffine(np.full_like(patch, 255), m, (w, h), flags=cv2.INTER_LINEAR)
        img = np.where(mask > 127, warped, img)
    return img
