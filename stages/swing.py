"""Swing-up by impulse-momentum (paper III-C): build momentum (wrist up and rotating), then the
impulse (wrist down and rotating back) while the gripper opens to the chosen width; the object
pivots in-hand until the gripper re-tightens at a fixed time. The width is the control
parameter; the final in-hand angle is the label."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import Field, model_validator

from backends.base import Backend, Trajectory, TrajectoryResult
from stages import profiles
from stages.settings import Settings


class SwingSettings(Settings):
    width_range_mm: tuple[float, float] = (5.0, 9.7)
    rate_hz: float = Field(200.0, gt=0)
    momentum_s: float = Field(0.2, gt=0, description="wrist accelerates up and forward")
    momentum_dps: float = Field(1200.0, description="wrist rotation speed at the impulse, deg/s")
    lift_mps: float = Field(0.4, description="wrist rise speed at the impulse, m/s")
    impulse_s: float = Field(0.05, gt=0, description="wrist reverses: down and back")
    reverse_dps: float = Field(-1200.0, description="wrist rotation speed after the reversal")
    drop_mps: float = Field(-0.8, description="wrist fall speed after the reversal, m/s")
    stop_s: float = Field(0.1, gt=0, description="wrist comes to rest")
    close_after_s: float = Field(0.2, gt=0, description="impulse start to re-tightening")
    close_s: float = Field(0.02, gt=0)
    settle_s: float = Field(0.15, gt=0, description="after re-tightening, before the angle is read")

    @model_validator(mode="after")
    def _range(self) -> SwingSettings:
        lo, hi = self.width_range_mm
        if not 0 < lo < hi:
            raise ValueError(f"width_range_mm must be 0 < low < high, got {lo}, {hi}")
        return self

    def check_width(self, width_mm: float) -> None:
        lo, hi = self.width_range_mm
        if not lo <= width_mm <= hi:
            raise ValueError(
                f"width {width_mm:g} mm is outside the recipe's range {lo:g}-{hi:g} mm"
            )


@dataclass
class SwingResult:
    width_mm: float
    final_angle_deg: float
    outcome: str  # "ok", or why not: "dropped"
    measured: TrajectoryResult


def _profile(peak: float, reverse: float, s: SwingSettings) -> np.ndarray:
    """Velocity of one wrist channel: build up to `peak`, reverse to `reverse`, stop."""
    rate = s.rate_hz
    return np.concatenate(
        [
            profiles.blend(0.0, peak, s.momentum_s, rate),
            profiles.blend(peak, reverse, s.impulse_s, rate),
            profiles.blend(reverse, 0.0, s.stop_s, rate),
        ]
    )


def trajectory(
    settings: SwingSettings, width_mm: float, grip_width_m: float, force_n: float
) -> Trajectory:
    s, rate = settings, settings.rate_hz
    z = profiles.integrate(_profile(s.lift_mps, s.drop_mps, s), rate)
    angle = profiles.integrate(
        _profile(np.deg2rad(s.momentum_dps), np.deg2rad(s.reverse_dps), s), rate
    )
    n_momentum = round(s.momentum_s * rate)
    n_open = max(1, round((s.close_after_s - s.close_s) * rate))
    open_w = width_mm / 1000.0
    width = np.concatenate(
        [
            np.full(n_momentum, grip_width_m),
            np.full(n_open, open_w),
            profiles.segment(open_w, grip_width_m, s.close_s, rate),
        ]
    )
    n = max(len(z), len(width)) + round(s.settle_s * rate)

    def pad(x: np.ndarray) -> np.ndarray:
        return np.concatenate([x, np.full(n - len(x), x[-1])])

    return Trajectory(
        rate_hz=rate,
        wrist_z=pad(z),
        wrist_angle=pad(angle),
        gripper_width=pad(width),
        gripper_force=np.full(n, force_n),
    )


def run(
    backend: Backend, settings: SwingSettings, width_mm: float, grip_width_m: float, force_n: float
) -> SwingResult:
    settings.check_width(width_mm)
    measured = backend.execute(trajectory(settings, width_mm, grip_width_m, force_n))
    final = float(np.rad2deg(measured.object_angle[-1]))
    outcome = "ok" if measured.in_hand else "dropped"
    return SwingResult(width_mm, final, outcome, measured)
