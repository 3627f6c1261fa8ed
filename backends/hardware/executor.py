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
from backends.hardware.bus import BusError, DynamixelBus, ServoFaultError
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


@dataclass(frozen=True)
class Guards:
    """What stops a running trajectory, beyond the plan's own limits (checked before it ran).

    `arm_effort_limits`: servo ID -> the most |Present Current| (XM430, units of 2.69 mA) or
    |Present Load| (XL430, 0.1 %) a joint may draw for `following_samples` samples: a blocked
    arm draws current long before it lags far. `gripper_range`: the gripper's calibrated
    ticks, which no goal may leave (its servo ignores position limits in modes 5 and 16).
    `gripper_pwm`: the stock XL430 gripper in PWM mode: its goals are Goal PWM, worked out
    each sample from where it is: proportional to the width's error, capped by the force's
    PWM (`gripper_pwm_goal`). `temperature_limits`: servo ID -> deg C at which the run stops
    (and so parks), read every `temperature_every` samples.
    """

    max_following_error_ticks: int = 230
    following_samples: int = 3
    arm_effort_limits: dict[int, int] | None = None
    gripper_range: tuple[int, int] | None = None
    gripper_pwm: bool = False
    # Goal PWM units per tick of width error. An XL430 at full PWM (885) turns ~4000 ticks/s,
    # so 8 units/tick closes ~36 % of the error per 10 ms sample: a first-order lag of about
    # three samples, and no sample's step larger than the error (no overshoot, no chatter)
    pwm_per_tick: float = 8.0
    temperature_limits: dict[int, int] | None = None
    temperature_every: int = 50


class GripperRangeError(BusError):
    """A gripper goal outside its calibrated range reached the executor (not sent)."""


class OverheatError(BusError):
    """A servo's winding is near its Temperature Limit: stop and park before its firmware
    shuts it down (on the arm's shoulder, mid-air)."""


def gripper_pwm_goal(goal: int, present: int, force_units: int, guards: Guards) -> int:
    """Goal PWM for the stock gripper: proportional to how far it is from its goal, capped
    at the force's PWM, so it closes on the handle pressing with that force and holds a
    width it is given (the swing's loosened grip) instead of stopping anywhere in a
    deadband; never driven past the calibrated range."""
    lo, hi = guards.gripper_range or (-(1 << 30), 1 << 30)
    cap = abs(force_units)
    pwm = max(-cap, min(cap, round(guards.pwm_per_tick * (goal - present))))
    if (pwm < 0 and present <= lo) or (pwm > 0 and present >= hi):
        return 0
    return pwm


def run_plan(
    bus: DynamixelBus,
    plan: JointPlan,
    gripper_id: int,
    on_sample: Callable[[int], None] | None = None,
    guards: Guards | None = None,
    sent: dict[int, int] | None = None,
    error_check_every: int = 10,
) -> Execution:
    """Execute every sample of `plan`; BusError on a communication or hardware failure.

    `sent` is updated with each goal as it goes out: whatever ends the run, the caller knows
    the last goal each servo was given (the next move continues from it, not from where a
    sagging joint happens to be).
    """
    guards = guards or Guards()
    ids = list(plan.goal_ticks)
    n = plan.n_samples
    times = np.zeros(n)
    ticks = {i: np.zeros(n, np.int64) for i in ids}
    currents = {i: np.zeros(n, np.int64) for i in ids}
    arm_ids = [i for i in ids if i != gripper_id]
    position_ids = arm_ids if guards.gripper_pwm else ids
    last_effort: int | None = None
    behind = 0
    pushing: dict[int, int] = {}
    limits = guards.arm_effort_limits or {}
    temperatures = {i: t for i, t in (guards.temperature_limits or {}).items() if i in ids}
    grip = plan.goal_ticks.get(gripper_id)
    if grip is not None and guards.gripper_range is not None and len(grip):
        lo, hi = guards.gripper_range
        if grip.min() < lo or grip.max() > hi:  # the plan was checked; a late edit may not be
            k = int(np.flatnonzero((grip < lo) | (grip > hi))[0])
            raise GripperRangeError(
                f"gripper goal tick {int(grip[k])} at sample {k} is outside its calibrated "
                f"{lo}-{hi}; not sent"
            )
    gripper_present = None
    ref = 0
    period = 1.0 / plan.rate_hz
    t0 = time.perf_counter()
    for k in range(n):
        now = wait_until(t0 + k * period)
        times[k] = now - t0
        effort = int(plan.gripper_current[k])
        if grip is not None and guards.gripper_range is not None:
            lo, hi = guards.gripper_range
            if not lo <= int(grip[k]) <= hi:  # the closed loop rewrites the gripper's goals
                raise GripperRangeError(
                    f"gripper goal tick {int(grip[k])} at sample {k} is outside its "
                    f"calibrated {lo}-{hi}; not sent"
                )
        if guards.gripper_pwm and grip is not None:
            present = int(grip[k]) if gripper_present is None else gripper_present
            effort = gripper_pwm_goal(int(grip[k]), present, effort, guards)
        if effort != last_effort:
            reg = ct.GOAL_PWM if guards.gripper_pwm else ct.GOAL_CURRENT
            bus.sync_write(reg, {gripper_id: effort})
            last_effort = effort
        goals = {i: int(plan.goal_ticks[i][k]) for i in position_ids}
        bus.sync_write(ct.GOAL_POSITION, goals)
        if sent is not None:
            sent.update(goals)
            if guards.gripper_pwm and grip is not None:
                sent[gripper_id] = int(grip[k])
        rows = bus.sync_read([ct.PRESENT_CURRENT, ct.PRESENT_POSITION], ids)
        for i in ids:
            ticks[i][k] = rows[i][ct.PRESENT_POSITION]
            currents[i][k] = rows[i][ct.PRESENT_CURRENT]
        if gripper_id in rows:
            gripper_present = int(rows[gripper_id][ct.PRESENT_POSITION])
        if bus.alerts:  # a status packet's alert bit: some servo reports a hardware error
            raise ServoFaultError(_stalled_message(bus, 0, k))
        # following error: how far each joint is from the goals it was sent since the last
        # one that went out at least a period ago. After a host stall the late samples fire
        # back to back, and a joint may be anywhere on that stretch (a late read finds it
        # ahead, a burst of goals leaves it behind); off the stretch, it is not following
        while ref + 1 < k and times[ref + 1] <= times[k] - period:
            ref += 1
        error, worst = 0, arm_ids[0]
        for i in arm_ids:
            recent = plan.goal_ticks[i][ref : k + 1]
            p = int(ticks[i][k])
            off = max(int(recent.min()) - p, p - int(recent.max()))
            if off > error:
                error, worst = off, i
        behind = behind + 1 if error > guards.max_following_error_ticks else 0
        if behind >= guards.following_samples:
            message = _stalled_message(bus, error, k, worst)
            raise (ServoFaultError if "hardware error" in message else BusError)(message)
        # a joint that pushes against something draws current before it lags
        for i, limit in limits.items():
            pushing[i] = pushing.get(i, 0) + 1 if abs(int(currents[i][k])) > limit else 0
            if pushing[i] >= guards.following_samples:
                raise CollisionError(
                    f"servo ID {i} ({bus.ids.get(i, '?')}) draws {abs(int(currents[i][k]))} "
                    f"units, over its limit {limit}, for {pushing[i]} samples at sample {k}: "
                    "the arm is pushing against something"
                )
        # a servo in a hardware error drops its torque; a 1-byte sync read now and then finds
        # it even where the trajectory would not move that joint far enough to notice
        due = error_check_every and k % error_check_every == error_check_every - 1
        if due and bus.hardware_errors(ids):
            raise ServoFaultError(_stalled_message(bus, error, k))
        if temperatures and k % guards.temperature_every == 0:  # at the start, then every few
            _check_temperatures(bus, temperatures, k)
        if on_sample is not None:
            on_sample(k)
    return Execution(times, ticks, currents, TimingStats.from_times(times, plan.rate_hz))


def _check_temperatures(bus: DynamixelBus, limits: dict[int, int], k: int) -> None:
    rows = bus.sync_read([ct.PRESENT_TEMPERATURE], list(limits))
    hot = {i: r[ct.PRESENT_TEMPERATURE] for i, r in rows.items() if r[ct.PRESENT_TEMPERATURE]
           >= limits[i]}  # fmt: skip
    if hot:
        said = ", ".join(
            f"servo ID {i} ({bus.ids.get(i, '?')}) at {c} deg C" for i, c in hot.items()
        )
        raise OverheatError(
            f"{said} at sample {k}, within a margin of its Temperature Limit: stopped before "
            "the firmware's overheating shutdown; let it cool"
        )


class CollisionError(BusError):
    """An arm joint drew more than its current (or load) limit: blocked by something."""


def _stalled_message(bus: DynamixelBus, error: int, k: int, joint: int | None = None) -> str:
    bus.alerts.clear()
    errors = bus.hardware_errors()
    if errors:
        return "; ".join(
            f"servo ID {i} ({bus.ids.get(i, '?')}) on {bus.port_name} reports a hardware error: "
            f"{ct.describe_hardware_error(s)}"
            for i, s in errors.items()
        )
    who = "" if joint is None else f"servo ID {joint} ({bus.ids.get(joint, '?')}) "
    return f"the arm stopped following its trajectory at sample {k} ({who}{error} ticks behind)"
