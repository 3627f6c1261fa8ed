"""Swing-up by impulse-momentum (paper III-C): build momentum (wrist up and rotating), then the
impulse (wrist down and rotating back) while the gripper opens to the chosen width; the object
pivots in-hand until the gripper re-tightens at a fixed time. The width is the control
parameter; the final in-hand angle is the label. With a target and the recipe's
`[swing.feedback]`, the closed loop of `stages.feedback` may re-tighten earlier."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import Field, model_validator

from backends.base import Backend, Trajectory, TrajectoryResult
from stages import profiles
from stages.feedback import FeedbackLog, FeedbackSettings, SwingFeedback, can_act, close_tail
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
    # the closed loop's sensor and rule (stages.feedback); None: no sensor, open loop only
    feedback: FeedbackSettings | None = None

    @model_validator(mode="after")
    def _range(self) -> SwingSettings:
        lo, hi = self.width_range_mm
        if not 0 < lo < hi:
            raise ValueError(f"width_range_mm must be 0 < low < high, got {lo}, {hi}")
        if self.feedback is not None and self.feedback.rate_hz > self.rate_hz:
            raise ValueError(
                f"feedback.rate_hz {self.feedback.rate_hz:g} is above the swing's control rate"
                f" {self.rate_hz:g} Hz: the loop acts once per control sample"
            )
        return self

    @property
    def free_rotation(self) -> tuple[int, int]:
        """Samples [impulse start, the open loop's re-tightening): where feedback may act."""
        n_momentum = round(self.momentum_s * self.rate_hz)
        return n_momentum, n_momentum + max(
            1, round((self.close_after_s - self.close_s) * self.rate_hz)
        )

    @property
    def feedback_window(self) -> tuple[int, int]:
        """Samples where the loop may re-tighten: from the end of the wrist's reversal (the
        regime its stop model is measured in) to the open loop's re-tightening."""
        start, end = self.free_rotation
        return start + round(self.impulse_s * self.rate_hz), end

    def feedback_acts(self, feedback: FeedbackSettings) -> bool:
        """Whether `feedback`'s readings can arrive inside its window at all."""
        return can_act(feedback, (self.feedback_window[1] - self.free_rotation[0]) / self.rate_hz)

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
    feedback: FeedbackLog | None = None  # the closed loop's log, where one ran
    command: Trajectory | None = None  # the trajectory the robot was told (the open loop's)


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
    n_momentum, n_closing = s.free_rotation
    n_open = n_closing - n_momentum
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


def wrist_accel(traj: Trajectory) -> np.ndarray:
    """The wrist's planned angular acceleration per sample (rad/s^2)."""
    return np.gradient(np.gradient(traj.wrist_angle)) * traj.rate_hz**2


def controller(
    settings: SwingSettings,
    target_deg: float,
    traj: Trajectory,
    width_mm: float,
    grip_width_m: float,
) -> SwingFeedback | None:
    """The closed loop for one swing to `target_deg`; None where its sensor is too slow to act
    inside the free rotation (the swing is then the open-loop one)."""
    fb = settings.feedback
    if fb is None:
        raise ValueError("no feedback sensor configured (the recipe's [swing.feedback])")
    if not settings.feedback_acts(fb):
        return None
    tail = close_tail(width_mm / 1000.0, grip_width_m, settings.close_s, settings.rate_hz)
    accel = wrist_accel(traj)
    return SwingFeedback(fb, target_deg, settings.feedback_window, tail, accel, settings.rate_hz)


def run(
    backend: Backend,
    settings: SwingSettings,
    width_mm: float,
    grip_width_m: float,
    force_n: float,
    closed_loop_target_deg: float | None = None,
) -> SwingResult:
    """The swing at `width_mm`; with `closed_loop_target_deg`, the recipe's feedback loop
    re-tightens for that target (stages.feedback)."""
    settings.check_width(width_mm)
    traj = trajectory(settings, width_mm, grip_width_m, force_n)
    loop = None
    if closed_loop_target_deg is not None:
        loop = controller(settings, closed_loop_target_deg, traj, width_mm, grip_width_m)
    measured = backend.execute(traj, loop)
    final = float(np.rad2deg(measured.object_angle[-1]))
    outcome = "ok" if measured.in_hand else "dropped"
    log = loop.log if loop is not None else None
    if closed_loop_target_deg is not None and log is None:
        log = FeedbackLog(reason="sensor too slow: open loop")
    return SwingResult(width_mm, final, outcome, measured, log, traj)
