"""Building blocks of open-loop trajectories: smooth segments sampled at a fixed rate."""

from __future__ import annotations

import numpy as np


def smooth_step(n: int) -> np.ndarray:
    """n samples of a minimum-jerk 0 -> 1 transition (ends included at 1)."""
    s = np.arange(1, n + 1) / n
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def segment(start: float, end: float, seconds: float, rate_hz: float) -> np.ndarray:
    n = max(1, round(seconds * rate_hz))
    return start + (end - start) * smooth_step(n)


def hold(value: float, seconds: float, rate_hz: float) -> np.ndarray:
    return np.full(max(0, round(seconds * rate_hz)), float(value))


def blend(v0: float, v1: float, seconds: float, rate_hz: float) -> np.ndarray:
    """Velocity samples that move smoothly (half-cosine) from v0 to v1."""
    n = max(1, round(seconds * rate_hz))
    s = np.arange(1, n + 1) / n
    return v0 + (v1 - v0) * (1 - np.cos(np.pi * s)) / 2


def integrate(velocity: np.ndarray, rate_hz: float, start: float = 0.0) -> np.ndarray:
    """Positions from velocity samples (rectangle rule: sample i holds for 1/rate)."""
    return start + np.cumsum(velocity) / rate_hz
