"""The in-hand angle sensor of a feedback loop, simulated: it captures at its rate, its
readings arrive after its latency, with Gaussian noise. What it captures is given by the
backend: the true in-hand angle (an external camera) or the rotation the gel's markers show."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np

from backends.base import AngleReading, SensorSpec

EPS_S = 1e-9  # sample times are sums of floats: a capture due "now" must not slip a sample


class SimSensor:
    def __init__(self, spec: SensorSpec, rng: np.random.Generator) -> None:
        if spec.rate_hz <= 0 or spec.latency_s < 0 or spec.noise_rad < 0:
            raise ValueError(f"sensor: rate > 0, latency >= 0 and noise >= 0, got {spec}")
        self.spec = spec
        self.rng = rng
        self._next_capture: float | None = None  # the first step captures
        self._in_flight: deque[AngleReading] = deque()

    def step(self, now_s: float, capture: Callable[[], float]) -> list[AngleReading]:
        """At `now_s` (a control sample): capture if one is due, then return what arrived.
        A sensor faster than the control rate captures once per sample (its newest value)."""
        s = self.spec
        if self._next_capture is None or now_s + EPS_S >= self._next_capture:
            value = capture() + (self.rng.normal(0.0, s.noise_rad) if s.noise_rad else 0.0)
            self._in_flight.append(AngleReading(now_s, now_s + s.latency_s, value))
            due = now_s if self._next_capture is None else self._next_capture
            while due <= now_s + EPS_S:
                due += 1.0 / s.rate_hz
            self._next_capture = due
        arrived = []
        while self._in_flight and self._in_flight[0].arrived_s <= now_s + EPS_S:
            arrived.append(self._in_flight.popleft())
        return arrived


def unwrap_near(angle: float, previous: float) -> float:
    """`angle` plus the multiple of 2 pi that puts it nearest `previous` (continuous angles)."""
    return angle + 2 * np.pi * round((previous - angle) / (2 * np.pi))
