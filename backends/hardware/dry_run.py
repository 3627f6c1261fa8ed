"""A trial planned on the real rig without moving it: IK and every limit check, per stage.

`plan_stages` takes the trial's trajectories (built by the stages from the recipe) and the
backend's own moves (to the pick-up pose, the grasp, the reset), plans each one exactly as
`HardwareBackend` would (`motion.plan`: IK, joint limits, reach, gripper width and current,
joint speed) and returns what each stage asks of the robot: its duration and samples, its
peak joint speed and gripper current, and the limit it comes closest to (as the fraction of
the way from the home pose to that limit that it uses). A stage that exceeds a limit raises
`LimitError` naming the stage, before the robot is touched: no bus is opened here.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from backends.base import Trajectory
from backends.hardware import control_table as ct
from backends.hardware.calibration import ARM_JOINTS, Calibration
from backends.hardware.config import HardwareConfig
from backends.hardware.kinematics import ArmGeometry
from backends.hardware.motion import LimitError, check_gripper, joint_angles, plan


@dataclass(frozen=True)
class StagePlan:
    stage: str
    duration_s: float
    samples: int
    rate_hz: float
    peak_joint: str
    peak_joint_speed_rad_s: float
    peak_current_a: float  # the gripper's goal current (0 for the stock arm's PWM gripper)
    closest_limit: str  # what the stage comes closest to, in words
    limit_use: float  # of that limit, 0 (home) to 1 (at it)

    def as_dict(self) -> dict[str, object]:
        d = asdict(self)
        for k in ("duration_s", "peak_joint_speed_rad_s", "peak_current_a", "limit_use"):
            d[k] = round(float(d[k]), 4)
        return d


@dataclass(frozen=True)
class GripperMove:
    """A move of the backend's own (grasp, release): the gripper to a width at a force."""

    width_m: float
    force_n: float


def pwm_limit(config: HardwareConfig) -> float | None:
    """The stock arm's gripper is an XL430 in PWM mode: its force is capped by PWM Limit."""
    return config.gripper_pwm_limit if config.servos == "stock" else None


def _home(config: HardwareConfig, cal: Calibration, geometry: ArmGeometry) -> dict[str, float]:
    joints = joint_angles(np.zeros(1), np.zeros(1), config.home, geometry, config.swing_sign)
    return {n: float(q[0]) for n, q in joints.items()}


def _closest(
    joints: dict[str, np.ndarray],
    rate_hz: float,
    current_units: np.ndarray,
    home: dict[str, float],
    config: HardwareConfig,
    cal: Calibration,
) -> tuple[str, float]:
    """The limit used most: joint position (from home toward it), joint speed, current."""
    found: list[tuple[float, str]] = []
    for name in ARM_JOINTS:
        q, q0, c = joints[name], home[name], cal.joint(name)
        hi, lo = float(q.max()), float(q.min())
        if hi > q0 + 1e-9 and c.max_rad > q0:
            use = (hi - q0) / (c.max_rad - q0)
            found.append(
                (use, f"{name} {math.degrees(hi):.1f} of {math.degrees(c.max_rad):.1f} deg")
            )
        if lo < q0 - 1e-9 and c.min_rad < q0:
            use = (q0 - lo) / (q0 - c.min_rad)
            found.append(
                (use, f"{name} {math.degrees(lo):.1f} of {math.degrees(c.min_rad):.1f} deg")
            )
        if len(q) > 1:
            speed = float(np.abs(np.diff(q)).max() * rate_hz)
            found.append(
                (
                    speed / config.max_joint_speed_rad_s,
                    f"{name} speed {speed:.2f} of {config.max_joint_speed_rad_s:.2f} rad/s",
                )
            )
    found.append(_gripper_use(int(np.abs(current_units).max()), config, cal)[1:])
    use, what = max(found)
    return what, use


def _gripper_use(units: int, config: HardwareConfig, cal: Calibration) -> tuple[float, float, str]:
    """(amps, share of the limit, in words) of a gripper effort: Goal Current units, or the
    stock XL430's Goal PWM units (no current sensor: amps 0, the share of the PWM limit)."""
    limit = pwm_limit(config)
    if limit is None:
        amps = units * ct.AMP_PER_CURRENT_UNIT
        g = cal.gripper
        return (
            amps,
            amps / g.current_limit_a,
            f"gripper current {amps:.2f} of {g.current_limit_a:.2f} A",
        )
    pwm = units * ct.PWM_PER_UNIT
    return 0.0, pwm / limit, f"gripper PWM {pwm:.0%} of {limit:.0%}"


def _peak(joints: dict[str, np.ndarray], rate_hz: float) -> tuple[str, float]:
    speeds = {
        n: float(np.abs(np.diff(q)).max() * rate_hz) if len(q) > 1 else 0.0
        for n, q in joints.items()
    }
    name = max(speeds, key=lambda n: speeds[n])
    return name, speeds[name]


def plan_trajectory(
    stage: str,
    traj: Trajectory,
    config: HardwareConfig,
    cal: Calibration,
    geometry: ArmGeometry | None = None,
) -> StagePlan:
    geometry = geometry or ArmGeometry()
    try:
        p = plan(
            traj,
            cal,
            config.home,
            geometry,
            config.swing_sign,
            config.max_joint_speed_rad_s,
            config.max_joint_accel_rad_s2,
            pwm_limit(config),
        )
    except LimitError as exc:
        raise LimitError(f"{stage}: {exc}") from None
    joint, speed = _peak(p.joints_rad, traj.rate_hz)
    what, use = _closest(
        p.joints_rad, traj.rate_hz, p.gripper_current, _home(config, cal, geometry), config, cal
    )
    return StagePlan(
        stage,
        traj.n_samples / traj.rate_hz,
        traj.n_samples,
        traj.rate_hz,
        joint,
        speed,
        _gripper_use(int(np.abs(p.gripper_current).max()), config, cal)[0],
        what,
        use,
    )


def plan_gripper(
    stage: str, move: GripperMove, start_width_m: float, config: HardwareConfig, cal: Calibration
) -> StagePlan:
    """A grasp or release: the gripper ramps at the move speed, then holds `settle_s`."""
    try:
        check_gripper(np.array([move.width_m]), np.array([move.force_n]), cal, pwm_limit(config))
    except LimitError as exc:
        raise LimitError(f"{stage}: {exc}") from None
    g = cal.gripper
    span = abs(g.width_to_tick(move.width_m) - g.width_to_tick(start_width_m)) * ct.RAD_PER_TICK
    rate = config.control_rate_hz
    n = max(2, math.ceil(span / config.move_speed_rad_s * rate) + 1)
    n += round(config.settle_s * rate)
    amps, use, what = _gripper_use(g.force_units(move.force_n, pwm_limit(config)), config, cal)
    return StagePlan(stage, n / rate, n, rate, "gripper", config.move_speed_rad_s, amps, what, use)


def plan_stages(
    stages: list[tuple[str, Trajectory | GripperMove]],
    config: HardwareConfig,
    cal: Calibration,
) -> list[StagePlan]:
    """Every stage in order (gripper moves start where the last stage left the gripper);
    LimitError names the first stage that would exceed a limit."""
    geometry = ArmGeometry()
    _home(config, cal, geometry)  # the pick-up pose itself must be reachable
    width = cal.gripper.open_width_m
    out = []
    for name, item in stages:
        if isinstance(item, GripperMove):
            out.append(plan_gripper(name, item, width, config, cal))
            width = item.width_m
        else:
            out.append(plan_trajectory(name, item, config, cal, geometry))
            width = float(item.gripper_width[-1])
    return out
