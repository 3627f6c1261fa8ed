"""Tilt: hold the object firmly and read the marker field at 0, 20 and 45 degrees.

The fields show the object's weight (at 0°) and the gravity torque m·g·com·sin(angle).
Two choices keep that torque readable. The moves are slow: a 45° turn in 0.1 s needs
~0.4 N·m to accelerate the object, several times what the grip can hold, so it slips and the
field shows where the slip stopped, not the gravity torque. And each angle's field is the mean
of the frames over the end of the hold, which averages out the wrist's tracking jitter.

Slip follows the peak angular acceleration, so every move gets the same one as a 45° turn in
`move_s`: a minimum-jerk move of d degrees peaks at 5.77·d/T², so it takes
move_s·sqrt(d/45°), and no time at all where the wrist is already at the angle (the upright
read right after the grasp)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import Field

from backends.base import Backend, Trajectory, TrajectoryResult
from stages import profiles
from stages.settings import Settings


class TiltSettings(Settings):
    angles_deg: tuple[float, ...] = (0.0, 20.0, 45.0)
    move_s: float = Field(
        0.35, gt=0, description="duration of a 45° move (others: same peak accel)"
    )
    settle_s: float = Field(0.15, gt=0, description="hold before the field is read")
    average_s: float = Field(0.05, ge=0, description="average the field over this end of the hold")
    rate_hz: float = Field(200.0, gt=0)


@dataclass
class TiltResult:
    fields: np.ndarray  # (len(angles), H, W, 2) float32
    measured: TrajectoryResult


def trajectory(settings: TiltSettings, width_m: float, force_n: float) -> Trajectory:
    rate = settings.rate_hz
    frames = frames_per_angle(settings)
    angles: list[np.ndarray] = []
    reads: list[int] = []
    at = 0.0
    for target in np.deg2rad(settings.angles_deg):
        angles.append(_move(settings, at, target))
        angles.append(profiles.hold(target, settings.settle_s + settings.average_s, rate))
        end = sum(map(len, angles))
        reads.extend(range(end - frames, end))
        at = target
    angles.append(_move(settings, at, 0.0))
    angle = np.concatenate(angles)
    n = len(angle)
    return Trajectory(
        rate_hz=rate,
        wrist_z=np.zeros(n),
        wrist_angle=angle,
        gripper_width=np.full(n, width_m),
        gripper_force=np.full(n, force_n),
        tactile_at=np.asarray(reads),
        quasi_static=True,
    )


def _move(settings: TiltSettings, start: float, end: float) -> np.ndarray:
    """From `start` to `end` (rad) at the peak acceleration of a 45° turn in `move_s`."""
    if start == end:
        return np.empty(0)
    seconds = settings.move_s * np.sqrt(abs(end - start) / np.deg2rad(45.0))
    return profiles.segment(start, end, seconds, settings.rate_hz)


def frames_per_angle(settings: TiltSettings) -> int:
    return max(1, round(settings.average_s * settings.rate_hz))


def run(backend: Backend, settings: TiltSettings, width_m: float, force_n: float) -> TiltResult:
    measured = backend.execute(trajectory(settings, width_m, force_n))
    frames = np.stack([r.field for r in measured.tactile])
    per_angle = frames.reshape(len(settings.angles_deg), -1, *frames.shape[1:])
    return TiltResult(per_angle.mean(axis=1, dtype=np.float64).astype(np.float32), measured)
