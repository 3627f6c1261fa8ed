"""Run a JointPlan on the bus at its fixed rate, and measure the timing achieved.

Each sample: wait for its deadline (sleep, then a short spin: `time.sleep` alone overshoots
by up to a millisecond), sync-write every Goal Position (and Goal Current when it changes),
sync-read present current and position, check the following error (and, every few
samples, Hardware Error Status). The time of each goal
write is recorded: the paper found timing noise the main error source of the real rig, so
the achieved period and the deviation from the schedule are reported with every trajectory.

A joint that stops following (a servo that dropped torque on a hardware error, a blocked
arm) aborts the trajectory: the servos' Hardware Error Status is read and reported.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from backends.hardware import control_table as ct
from backends.hardware.bus import BusError, DynamixelBus
from backends.hardware.motion import JointPlan

SPIN_S = 0.0015  # spin the last stretch before a deadline instead of sleeping


@dataclass(frozen=True)
class TimingStats:
    """How well the loop kept its schedule (seconds)."""

    rate_hz: float
    samples: int
    period_mean_s: float
    period_std_s: float
    period_max_s: float
    lateness_mean_s: float  # achieved time minus scheduled time
    lateness_max_s: float
    late_samples: int  # later than half a period

    @classmethod
    def from_times(cls, time_s: np.ndarray, rate_hz: float) -> TimingStats:
        n = len(time_s)
        period = np.diff(time_s) if n > 1 else np.full(1, 1.0 / rate_hz)
        late = time_s - np.arange(n) / rate_hz
        return cls(
            rate_hz=rate_hz,
            samples=n,
            period_mean_s=float(period.mean()),
            period_std_s=float(period.std()),
            period_max_s=float(period.max()),
            lateness_mean_s=float(late.mean()) if n else 0.0,
            lateness_max_s=float(late.max()) if n else 0.0,
            late_samples=int((late > 0.5 / rate_hz).sum()),
        )

    def summary(self) -> str:
        return (
            f"{self.samples} samples at {self.rate_hz:g} Hz: period "
            f"{self.period_mean_s * 1e3:.2f} ± {self.period_std_s * 1e3:.2f} ms "
            f"(max {self.period_max_s * 1e3:.2f}), "
            f"lateness max {self.lateness_max_s * 1e3:.2f} ms, "
            f"{self.late_samples} late by over half a period"
        )


@dataclass
class Execution:
    time_s: np.ndarray  # (N,) s from the first goal write
    present_ticks: dict[int, np.ndarray]  # servo ID -> (N,)
    present_current: dict[int, np.ndarray]  # servo ID -> (N,) units
    timing: TimingStats


def wait_until(deadline: float) -> float:
    """Sleep, then spin, until `time.perf_counter()` reaches `deadline`; return the time."""
    while True:
        now = time.perf_counter()
        left = deadline - now
        if left <= 0:
            return now
        if left > SPIN_S:
            time.sleep(left - SPIN_S)


def run_plan(
    bus: DynamixelBus,
    plan: JointPlan,
    gripper_id: int,
    on_sample: Callable[[int], None] | None = None,
    max_following_error_ticks: int = 330,
    following_samples: int = 5,
    error_check_every: int = 10,
) -> Execution:
    """Execute every sample of `plan`; BusError on a communication or hardware failure."""
    ids = list(plan.goal_ticks)
    n = plan.n_samples
    times = np.zeros(n)
    ticks = {i: np.zeros(n, np.int64) for i in ids}
    currents = {i: np.zeros(n, np.int64) for i in ids}
    arm_ids = [i for i in ids if i != gripper_id]
    last_current: int | None = None
    behind = 0
    period = 1.0 / plan.rate_hz
    t0 = time.perf_counter()
    for k in range(n):
        now = wait_until(t0 + k * period)
        times[k] = now - t0
        current = int(plan.gripper_current[k])
        if current != last_current:
            bus.sync_write(ct.GOAL_CURRENT, {gripper_id: current})
            last_current = current
        bus.sync_write(ct.GOAL_POSITION, {i: int(plan.goal_ticks[i][k]) for i in ids})
        rows = bus.sync_read([ct.PRESENT_CURRENT, ct.PRESENT_POSITION], ids)
        for i in ids:
            ticks[i][k] = rows[i][ct.PRESENT_POSITION]
            currents[i][k] = rows[i][ct.PRESENT_CURRENT]
        # following error against the previous goal (the new one was sent microseconds ago)
        ref = max(k - 1, 0)
        error = max(abs(int(ticks[i][k]) - int(plan.goal_ticks[i][ref])) for i in arm_ids)
        behind = behind + 1 if error > max_following_error_ticks else 0
        if behind >= following_samples:
            raise BusError(_stalled_message(bus, arm_ids, error, k))
        # a servo in a hardware error drops its torque; a 1-byte sync read now and then finds
        # it even where the trajectory would not move that joint far enough to notice
        due = error_check_every and k % error_check_every == error_check_every - 1
        if due and bus.hardware_errors(ids):
            raise BusError(_stalled_message(bus, arm_ids, error, k))
        if on_sample is not None:
            on_sample(k)
    return Execution(times, ticks, currents, TimingStats.from_times(times, plan.rate_hz))


def _stalled_message(bus: DynamixelBus, ids: list[int], error: int, k: int) -> str:
    errors = bus.hardware_errors()
    if errors:
        return "; ".join(
            f"servo ID {i} ({bus.ids.get(i, '?')}) on {bus.port_name} reports a hardware error: "
            f"{ct.describe_hardware_error(s)}"
            for i, s in errors.items()
        )
    return f"the arm stopped following its trajectory at sample {k} ({error} ticks behind)"
