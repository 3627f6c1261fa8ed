"""Closed-loop swing-up (the paper's future work, Sec. V): the width is chosen open loop as
before, then, during the free rotation, an in-hand angle sensor (a rate, a latency, noise)
feeds a Kalman filter over angle and angular velocity, and the gripper re-tightens as soon as
the object's predicted stopping angle reaches the target.

Estimator: a constant-velocity Kalman filter (white-acceleration process noise, Bar-Shalom,
*Estimation with Applications to Tracking*, ch. 6). A reading is true at its capture instant,
so the filter runs in capture time and the estimate is carried forward by the latency to
"now" (the standard predict-ahead for delayed measurements, since the readings arrive in order).

Rule: the in-hand angle is the object's angle less the wrist's, so once the grip holds, the
in-hand velocity falls at the grip's deceleration plus the wrist's own planned acceleration
(the wrist is still coming to rest): re-tightening at sample k stops the object where
    omega' = -(stop_decel + wrist_accel(t))     (after stop_delay; before it, -wrist_accel)
brings omega to 0 (`stop_travel`, stepped on the trajectory's samples; stop_decel and
stop_delay measured on the training objects by `benchmarks/grip_stop.py`). Fire when that
stop reaches the target while the object rises, or at the apex (the estimated velocity turns
back after the rise): the open loop would re-tighten later, on an object falling back.
It acts only on a predicted stop known to `max_stop_std_deg` (the filter's covariance carried
over the latency, linearised through the stop model). So the loop can only re-tighten
*earlier* than the open loop does, inside the free rotation, on an estimate it trusts; a
sensor too slow for that never fires, which leaves the trial exactly the open-loop one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import Field

from backends.base import AngleReading, Feedback, SensorSpec
from stages import profiles
from stages.settings import Settings

# an apex is a turn back after a rise of this much in the window, not a wobble of the estimate
APEX_RISE_DEG = 20.0
MAX_STOP_SAMPLES = 400  # a stop model that never stops predicts no further than this
MAX_LATENCY_MS = 1000.0  # a sensor later than this is no feedback for a swing of ~0.5 s


class FeedbackSettings(Settings):
    """The recipe's `[swing.feedback]`: the sensor, the filter, the stop model."""

    sensor: Literal["camera", "tactile"] = Field(
        "camera", description="camera: sees object and gripper; tactile: the gel's markers"
    )
    rate_hz: float = Field(200.0, gt=0, le=1000, description="readings per second")
    latency_ms: float = Field(0.0, ge=0, le=MAX_LATENCY_MS, description="capture to controller")
    noise_deg: float = Field(0.5, ge=0, le=30, description="reading noise, 1 sd")
    # the wrist's planned acceleration is the filter's known input; what is left is gravity
    # (g/L sin(theta): up to 8000 deg/s^2 on the 70 mm objects) and the loose grip's friction.
    # 2000 trades the velocity's noise against its lag best on the training objects (swing-up
    # error 17.7 deg against 18.9 at 5000 and 21.2 without the wrist as input, 0.5 deg noise)
    accel_std_dps2: float = Field(
        2000.0, gt=0, description="filter's process noise: the unplanned in-hand acceleration"
    )
    # benchmarks/grip_stop.py on the paper recipe's 27 training objects (53 swings, MuJoCo
    # 4.1.0): delay 0 (the pads already touch: the grip bites as soon as the command falls),
    # deceleration 11000 deg/s^2 beside the wrist's own; residual 4.1 deg mean
    stop_delay_ms: float = Field(
        0.0, ge=0, description="command to the grip taking hold (benchmarks/grip_stop.py)"
    )
    stop_decel_dps2: float = Field(
        11000.0, gt=0, description="the grip's deceleration of the object once it holds"
    )
    # the loop acts only on a predicted stop this sure; an estimate grown stale over the
    # latency is left alone, and the open loop's re-tightening stands (never worse by design).
    # On the training objects at 0.5 deg noise: 5 deg gives 16.9 deg swing-up error at 0 ms
    # (open loop 17.2), 10 deg 17.3, 20 deg 17.8; at 50 ms 5 and 10 deg leave every swing to
    # the open loop, 20 deg makes it worse (21.4)
    max_stop_std_deg: float = Field(
        5.0, gt=0, description="act only on a predicted stop this sure (1 sd)"
    )
    overshoot_deg: float = Field(
        0.0, ge=0, le=90, description="choose the width for target + this: spare momentum"
    )

    def spec(self) -> SensorSpec:
        return SensorSpec(
            self.sensor, self.rate_hz, self.latency_ms / 1000.0, np.deg2rad(self.noise_deg)
        )


def stop_travel(
    velocity: float, wrist_accel: np.ndarray, rate_hz: float, decel: float, delay_s: float
) -> float:
    """How far (rad) the in-hand angle still turns from `velocity` (rad/s) once the grip is
    told to hold now; `wrist_accel` the wrist's planned acceleration (rad/s^2) from the next
    sample on (0 past its end)."""
    dt = 1.0 / rate_hz
    travel, w = 0.0, velocity
    for k in range(MAX_STOP_SAMPLES):
        if w <= 0:
            break
        a = (wrist_accel[k] if k < len(wrist_accel) else 0.0) + (
            decel if k * dt >= delay_s else 0.0
        )
        if a > 0 and w <= a * dt:  # it stops within this sample
            return travel + w * w / (2 * a)
        travel += (w - a * dt / 2) * dt
        w -= a * dt
    return travel


class AngleKalman:
    """Angle and angular velocity (rad, rad/s) from delayed, noisy angle readings, with the
    motion's known acceleration (the wrist's, planned) as the filter's control input, so that
    the process noise covers only what is unknown (the loose grip's friction, gravity)."""

    def __init__(
        self,
        noise_rad: float,
        accel_std: float,
        known_accel: Callable[[float], float] = lambda t: 0.0,
        velocity_std: float = 20.0,
    ) -> None:
        self.r = max(noise_rad, 1e-4) ** 2  # an ideal sensor still gets a well-posed update
        self.q = accel_std**2
        self.known_accel = known_accel  # rad/s^2 at a time: the motion's planned part
        self.velocity_std = velocity_std
        self.x: np.ndarray | None = None  # [angle, velocity] at time self.t
        self.p = np.zeros((2, 2))
        self.t = 0.0

    def update(self, reading: AngleReading) -> None:
        z, t = reading.angle_rad, reading.true_at_s
        if self.x is None:
            self.x = np.array([z, 0.0])
            self.p = np.diag([self.r, self.velocity_std**2])
            self.t = t
            return
        x, p = self._propagate(t)
        gain = p[:, 0] / (p[0, 0] + self.r)
        self.x = x + gain * (z - x[0])
        self.p = p - np.outer(gain, p[0])
        self.t = t

    def predict(self, now_s: float) -> tuple[float, float, np.ndarray]:
        """(angle, velocity, their covariance) carried forward to `now_s`: over a latency the
        unknown acceleration widens what the last reading left."""
        if self.x is None:
            return float("nan"), float("nan"), np.full((2, 2), np.inf)
        x, p = self._propagate(now_s)
        return float(x[0]), float(x[1]), p

    def _propagate(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The state and its covariance carried from the last reading to `t`: the known
        acceleration moves the state, white unknown acceleration widens the covariance."""
        assert self.x is not None
        dt = max(t - self.t, 0.0)
        f = np.array([[1.0, dt], [0.0, 1.0]])
        x = f @ self.x + self.known_accel(t) * np.array([dt * dt / 2, dt])
        p = f @ self.p @ f.T + self.q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
        return x, p


@dataclass
class FeedbackLog:
    """What the loop saw and did, per control sample from the first reading on."""

    time_s: list[float] = field(default_factory=list)
    angle_rad: list[float] = field(default_factory=list)  # estimated, now
    velocity_rad_s: list[float] = field(default_factory=list)
    stop_rad: list[float] = field(default_factory=list)  # predicted stopping angle
    stop_std_rad: list[float] = field(default_factory=list)  # and its uncertainty, 1 sd
    readings: list[AngleReading] = field(default_factory=list)
    fired_s: float | None = None  # when it re-tightened (None: it left it to the open loop)
    fired_sample: int | None = None
    reason: str = "open loop"  # target | apex | open loop | why the loop did not run

    def record(self, now_s: float, angle: float, velocity: float, stop: float, std: float) -> None:
        self.time_s.append(now_s)
        self.angle_rad.append(angle)
        self.velocity_rad_s.append(velocity)
        self.stop_rad.append(stop)
        self.stop_std_rad.append(std)


class SwingFeedback(Feedback):
    """The loop of one swing, inside its window: from the end of the wrist's reversal (where
    the stop model was measured) to the open loop's own re-tightening. It re-tightens once:
    when the predicted stop reaches the target while the object rises, or at the apex."""

    def __init__(
        self,
        settings: FeedbackSettings,
        target_deg: float,
        window: tuple[int, int],
        close: np.ndarray,
        wrist_accel: np.ndarray,
        rate_hz: float,
    ) -> None:
        self.sensor = settings.spec()
        self.settings = settings
        self.target = np.deg2rad(target_deg)
        self.window = window
        self.close = close  # the width tail of a re-tightening: to the grip, then hold
        self.wrist_accel = wrist_accel  # per sample, rad/s^2: the plan's
        self.rate_hz = rate_hz
        self.filter = AngleKalman(
            self.sensor.noise_rad, np.deg2rad(settings.accel_std_dps2), self._in_hand_accel
        )
        self.log = FeedbackLog()
        self._lowest = np.inf  # the lowest estimate in the window: the rise starts there

    def _in_hand_accel(self, t: float) -> float:
        """The in-hand acceleration the wrist's plan causes at time t: minus the wrist's."""
        k = min(max(int(round(t * self.rate_hz)) - 1, 0), len(self.wrist_accel) - 1)
        return -float(self.wrist_accel[k])

    def predicted_stop(self, sample: int, angle: float, velocity: float) -> float:
        """Where the object stops if the grip is told to re-tighten at `sample`."""
        s = self.settings
        travel = stop_travel(
            velocity,
            self.wrist_accel[sample + 1 :],
            self.rate_hz,
            np.deg2rad(s.stop_decel_dps2),
            s.stop_delay_ms / 1000.0,
        )
        return angle + travel

    def observe(self, sample: int, now_s: float, readings: list[AngleReading]) -> np.ndarray | None:
        for r in readings:
            self.filter.update(r)
        log = self.log
        log.readings.extend(readings)
        if self.filter.x is None:
            return None
        angle, velocity, p = self.filter.predict(now_s)
        stop = self.predicted_stop(sample, angle, velocity)
        # the stop's uncertainty, linearised: d stop / d velocity by a central difference
        dw = max(float(np.sqrt(p[1, 1])), 1e-3)
        up, down = (self.predicted_stop(sample, angle, velocity + d) for d in (dw, -dw))
        slope = (up - down) / (2 * dw)
        std = float(np.sqrt(max(p[0, 0] + slope * slope * p[1, 1] + 2 * slope * p[0, 1], 0.0)))
        log.record(now_s, angle, velocity, stop, std)  # all along the swing, for the recording
        start, end = self.window
        if log.fired_s is not None or not start <= sample < end:
            return None
        self._lowest = min(self._lowest, angle)
        if std > np.deg2rad(self.settings.max_stop_std_deg):
            return None  # not sure enough to act: the open loop's re-tightening stands
        if velocity > 0 and stop >= self.target:
            reason = "target"
        elif velocity <= -np.sqrt(p[1, 1]) and angle - self._lowest >= np.deg2rad(APEX_RISE_DEG):
            reason = "apex"  # falling back, surely (by one sd of the velocity)
        else:
            return None
        log.fired_s, log.fired_sample, log.reason = now_s, sample, reason
        return self.close


class RetightenAt(Feedback):
    """Re-tighten at one sample, whatever the sensor reads: how the stop model is measured
    (benchmarks/grip_stop.py) and the best single re-tightening found (closed_loop_bound.py)."""

    sensor = SensorSpec("camera", 200.0, 0.0, 0.0)

    def __init__(self, sample: int, tail: np.ndarray) -> None:
        self.sample, self.tail = sample, tail

    def observe(self, sample: int, now_s: float, readings: list[AngleReading]) -> np.ndarray | None:
        return self.tail if sample == self.sample else None


def can_act(settings: FeedbackSettings, window_s: float) -> bool:
    """Whether a reading captured when the free rotation starts can arrive inside it."""
    return settings.latency_ms / 1000.0 + 1.0 / settings.rate_hz < window_s


def close_tail(open_m: float, grip_m: float, close_s: float, rate_hz: float) -> np.ndarray:
    """The width commands of a re-tightening: the open loop's closing segment, then hold."""
    return np.concatenate([profiles.segment(open_m, grip_m, close_s, rate_hz), [grip_m]])
