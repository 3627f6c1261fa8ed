"""Planar kinematics of the ReactorX-150 in its vertical plane (shoulder, elbow, wrist_angle).

Geometry (Interbotix rx150 description, metres): the shoulder axis is 104.57 mm above the
base; the upper arm reaches the elbow 50 mm forward and 150 mm up; the forearm reaches the
wrist 150 mm forward; `grasp_m` (default 158.575 mm, Interbotix' ee_gripper frame: the
gripper bar at ~65 mm plus the fingers) reaches from the wrist_angle axis to the grasp point
between the pads. All three joints turn about the same horizontal axis (+y, right-handed,
so a positive angle tilts the link down), which is parallel to the pads' normal: the
rotation about the grasp axis is the gripper's pitch.

A wrist pose is the grasp point (x, z) in the arm's plane and the gripper pitch
(rad above horizontal). The object pivots at the grasp point, so the trajectory's wrist_z
moves that point vertically at a fixed x and wrist_angle pitches the gripper about it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

SHOULDER_HEIGHT_M = 0.10457
UPPER_ARM = (0.05, 0.15)  # (forward, up) from the shoulder to the elbow at q = 0
FOREARM_M = 0.15
GRASP_M = 0.158575


class ReachError(ValueError):
    """A wrist pose that the arm cannot reach."""


@dataclass(frozen=True)
class ArmGeometry:
    shoulder_height_m: float = SHOULDER_HEIGHT_M
    upper_arm: tuple[float, float] = UPPER_ARM
    forearm_m: float = FOREARM_M
    grasp_m: float = GRASP_M

    @property
    def l1(self) -> float:
        return math.hypot(*self.upper_arm)

    @property
    def phi1(self) -> float:
        """Angle of the upper arm above horizontal at q_shoulder = 0 (71.6 deg)."""
        return math.atan2(self.upper_arm[1], self.upper_arm[0])

    def forward(
        self, q_shoulder: ArrayLike, q_elbow: ArrayLike, q_wrist: ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Grasp point x, z and pitch for joint angles (scalars or arrays)."""
        a1 = self.phi1 - np.asarray(q_shoulder)
        a2 = -(np.asarray(q_shoulder) + np.asarray(q_elbow))
        pitch = a2 - np.asarray(q_wrist)
        x = self.l1 * np.cos(a1) + self.forearm_m * np.cos(a2) + self.grasp_m * np.cos(pitch)
        z = (
            self.shoulder_height_m
            + self.l1 * np.sin(a1)
            + self.forearm_m * np.sin(a2)
            + self.grasp_m * np.sin(pitch)
        )
        return x, z, pitch

    def inverse(
        self, x: ArrayLike, z: ArrayLike, pitch: ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint angles (shoulder, elbow, wrist_angle) for grasp point and pitch; elbow up.

        Vectorised over arrays; raises ReachError if any pose is out of reach.
        """
        x, z, pitch = (np.asarray(v, dtype=float) for v in (x, z, pitch))
        wx = x - self.grasp_m * np.cos(pitch)
        wz = z - self.grasp_m * np.sin(pitch) - self.shoulder_height_m
        l1, l2 = self.l1, self.forearm_m
        cos_d = (wx**2 + wz**2 - l1**2 - l2**2) / (2 * l1 * l2)
        if np.any(np.abs(cos_d) > 1.0):
            k = int(np.argmax(np.abs(cos_d)))
            raise ReachError(
                f"wrist pose out of reach: grasp point ({np.ravel(x)[k] if x.ndim else x:.3f}, "
                f"{np.ravel(z)[k] if z.ndim else z:.3f}) m"
            )
        delta = np.arccos(cos_d)  # a1 - a2 > 0: the elbow bends down (elbow up)
        a1 = np.arctan2(wz, wx) - np.arctan2(-l2 * np.sin(delta), l1 + l2 * np.cos(delta))
        a2 = a1 - delta
        q1 = self.phi1 - a1
        q2 = -a2 - q1
        q3 = a2 - pitch
        return q1, q2, q3
