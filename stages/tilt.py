"""Tilt: hold the object firmly and read the marker field at 0, 20 and 45 degrees.

The fields show the object's weight (at 0°) and the gravity torque m·g·com·sin(angle)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import Field

from backends.base import Backend, Trajectory, TrajectoryResult
from stages import motion
from stages.settings import Settings


class TiltSettings(Settings):
    angles_deg: tuple[float, ...] = (0.0, 20.0, 45.0)
    move_s: float = Field(0.1, gt=0)
    settle_s: float = Field(0.12, gt=0, description="hold before the field is read")
    rate_hz: float = Field(200.0, gt=0)


@dataclass
class TiltResult:
    fields: np.ndarray  # (len(angles), H, W, 2) float32
    measured: TrajectoryResult


def trajectory(settings: TiltSettings, width_m: float, force_n: float) -> Trajectory:
    rate = settings.rate_hz
    angles, reads, at = [], [], 0.0
    for target in np.deg2rad(settings.angles_deg):
        angles.append(motion.segment(at, target, settings.move_s, rate))
        angles.append(motion.hold(target, settings.settle_s, rate))
        reads.append(sum(map(len, angles)) - 1)
        at = target
    angles.append(motion.segment(at, 0.0, settings.move_s, rate))
    angle = np.concatenate(angles)
    n = len(angle)
    return Trajectory(
        rate_hz=rate,
        wrist_z=np.zeros(n),
        wrist_angle=angle,
        gripper_width=np.full(n, width_m),
        gripper_force=np.full(n, force_n),
        tactile_at=np.asarray(reads),
    )


def run(backend: Backend, settings: TiltSettings, width_m: float, force_n: float) -> TiltResult:
    measured = backend.execute(trajectory(settings, width_m, force_n))
    return TiltResult(np.stack([r.field for r in measured.tactile]), measured)
