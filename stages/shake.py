"""Shake: loosen the grip and rotate the wrist quickly back and forth (±5°), reading the
marker field every frame; slip and vibration in the sequence carry the handle's friction."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import Field

from backends.base import Backend, Trajectory, TrajectoryResult
from stages import profiles
from stages.settings import Settings


class ShakeSettings(Settings):
    amplitude_deg: float = Field(5.0, gt=0, le=30)
    frames: int = Field(
        65, ge=2, le=400, description="tactile frames in the sequence (paper 60-70)"
    )
    frame_hz: float = Field(100.0, gt=0)
    period_s: float = Field(0.16, gt=0, description="one forward-backward cycle")
    loosen_width_mm: float = Field(9.2, gt=0, description="the loosened grip's goal width")
    loosen_s: float = Field(0.1, gt=0)
    rate_hz: float = Field(200.0, gt=0)


@dataclass
class ShakeResult:
    fields: np.ndarray  # (frames, H, W, 2) float32
    measured: TrajectoryResult


def trajectory(settings: ShakeSettings, grip_width_m: float, force_n: float) -> Trajectory:
    rate = settings.rate_hz
    loosen = profiles.segment(
        grip_width_m, settings.loosen_width_mm / 1000.0, settings.loosen_s, rate
    )
    per_frame = max(1, round(rate / settings.frame_hz))
    n_shake = settings.frames * per_frame
    t = np.arange(1, n_shake + 1) / rate
    # a triangle-like wave, rounded: quick switches between forward and backward rotation
    wave = np.clip(1.4 * np.sin(2 * np.pi * t / settings.period_s), -1.0, 1.0)
    shake = np.deg2rad(settings.amplitude_deg) * wave
    tighten = profiles.segment(
        settings.loosen_width_mm / 1000.0, grip_width_m, settings.loosen_s, rate
    )
    angle = np.concatenate([np.zeros(len(loosen)), shake, np.zeros(len(tighten))])
    width = np.concatenate([loosen, np.full(n_shake, settings.loosen_width_mm / 1000.0), tighten])
    n = len(angle)
    reads = len(loosen) + np.arange(per_frame - 1, n_shake, per_frame)
    return Trajectory(
        rate_hz=rate,
        wrist_z=np.zeros(n),
        wrist_angle=angle,
        gripper_width=width,
        gripper_force=np.full(n, force_n),
        tactile_at=reads,
    )


def run(
    backend: Backend, settings: ShakeSettings, grip_width_m: float, force_n: float
) -> ShakeResult:
    measured = backend.execute(trajectory(settings, grip_width_m, force_n))
    return ShakeResult(np.stack([r.field for r in measured.tactile]), measured)
