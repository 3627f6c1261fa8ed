"""From a wrist Trajectory to servo goals, checked against every limit before anything moves.

`plan` maps each sample's (wrist_z, wrist_angle) to the grasp point (x_home, z_home +
wrist_z) and the gripper pitch (pitch_home + swing_sign * wrist_angle), solves the planar
IK for shoulder, elbow and wrist_angle (waist and wrist_rotate hold their home values),
maps gripper width to ticks and force to Goal Current, and refuses the whole trajectory
(`LimitError`, nothing sent) if any sample leaves the calibrated joint limits, the
gripper's width range, its current limit, or the arm's reach, or if a step would need a
joint faster than `max_joint_speed_rad_s`.

`swing_sign` = +1 makes a positive trajectory angle pitch the gripper up, which swings a
hanging object forward, away from the arm (the other way it would hit the forearm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from backends.base import BackendError, Trajectory
from backends.hardware.calibration import ARM_JOINTS, JOINT_IDS, Calibration
from backends.hardware.config import HomePose
from backends.hardware.kinematics import ArmGeometry, ReachError

__all__ = [
    "HomePose",
    "JointPlan",
    "LimitError",
    "check_gripper",
    "check_joint_limits",
    "check_speed_and_accel",
    "gripper_range_ticks",
    "plan",
]


class LimitError(BackendError):
    """A command outside the joint, gripper or speed limits; refused before it is sent."""


@dataclass(frozen=True)
class JointPlan:
    rate_hz: float
    joints_rad: dict[str, np.ndarray]  # arm joint -> (N,)
    goal_ticks: dict[int, np.ndarray]  # servo ID -> (N,) Goal Position, gripper included
    gripper_current: np.ndarray  # (N,) Goal Current units
    tactile_at: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    @property
    def n_samples(self) -> int:
        return len(self.gripper_current)


def joint_angles(
    wrist_z: np.ndarray,
    wrist_angle: np.ndarray,
    home: HomePose,
    geometry: ArmGeometry,
    swing_sign: int = 1,
) -> dict[str, np.ndarray]:
    """Arm joint angles (rad) for wrist heights (m, from home) and angles (rad)."""
    n = len(wrist_z)
    x = np.full(n, home.x_m)
    z = home.z_m + np.asarray(wrist_z, dtype=float)
    pitch = home.pitch_rad + swing_sign * np.asarray(wrist_angle, dtype=float)
    try:
        q1, q2, q3 = geometry.inverse(x, z, pitch)
    except ReachError as exc:
        raise LimitError(f"{exc}; nothing was sent") from None
    return {
        "waist": np.full(n, home.waist_rad),
        "shoulder": np.asarray(q1),
        "elbow": np.asarray(q2),
        "wrist_angle": np.asarray(q3),
        "wrist_rotate": np.full(n, home.wrist_rotate_rad),
    }


def check_joint_limits(joints: dict[str, np.ndarray], cal: Calibration) -> None:
    for name in ARM_JOINTS:
        q = joints[name]
        c = cal.joint(name)
        bad = np.flatnonzero((q < c.min_rad - 1e-9) | (q > c.max_rad + 1e-9))
        if len(bad):
            k = int(bad[0])
            raise LimitError(
                f"{name} (ID {JOINT_IDS[name]}) would reach {math.degrees(q[k]):.1f} deg at "
                f"sample {k}, outside its limits [{math.degrees(c.min_rad):.1f}, "
                f"{math.degrees(c.max_rad):.1f}] deg; nothing was sent"
            )


def check_gripper(
    width_m: np.ndarray,
    force_n: np.ndarray,
    cal: Calibration,
    pwm_limit: float | None = None,
) -> None:
    """Every gripper goal inside the calibrated range, every force inside the limit.

    This is the gripper's only position limit: in current-based position mode (5) and in
    PWM mode (16) the servo ignores Min/Max Position Limit (e-Manual), so nothing in the
    firmware stops a goal past the fingers' travel. `pwm_limit`: the stock XL430 gripper.
    """
    g = cal.gripper
    max_force = g.max_force(pwm_limit)
    width_m, force_n = np.asarray(width_m, float), np.asarray(force_n, float)
    bad = np.flatnonzero((width_m < g.closed_width_m - 1e-9) | (width_m > g.open_width_m + 1e-9))
    if len(bad):
        raise LimitError(
            f"gripper width {width_m[bad[0]] * 1e3:.1f} mm at sample {bad[0]} is outside "
            f"{g.closed_width_m * 1e3:.0f}-{g.open_width_m * 1e3:.0f} mm; nothing was sent"
        )
    bad = np.flatnonzero((force_n < 0) | (force_n > max_force + 1e-9))
    if len(bad):
        cap = (
            f"current limit {g.current_limit_a:.2f} A"
            if pwm_limit is None
            else f"PWM limit {pwm_limit:.0%}"
        )
        raise LimitError(
            f"gripper force {force_n[bad[0]]:.1f} N at sample {bad[0]} is outside 0-"
            f"{max_force:.1f} N ({cap}); nothing was sent"
        )


def gripper_range_ticks(cal: Calibration) -> tuple[int, int]:
    g = cal.gripper
    lo, hi = sorted((g.closed_tick, g.open_tick))
    return lo, hi


def check_speed_and_accel(
    joints: dict[str, np.ndarray], rate_hz: float, max_speed: float, max_accel: float
) -> None:
    """Refuse a joint turned faster than `max_speed` or accelerated harder than `max_accel`
    between samples (a step from rest counts: the first sample starts at rest)."""
    for name, q in joints.items():
        if len(q) < 2:
            continue
        speed = np.abs(np.diff(q)) * rate_hz
        if speed.max() > max_speed:
            k = int(np.argmax(speed))
            raise LimitError(
                f"{name} would turn at {speed[k]:.1f} rad/s at sample {k}, over the "
                f"{max_speed:.1f} rad/s allowed; nothing was sent"
            )
        v = np.concatenate([[0.0], np.diff(q) * rate_hz, [0.0]])
        accel = np.abs(np.diff(v)) * rate_hz
        if accel.max() > max_accel:
            k = int(np.argmax(accel))
            raise LimitError(
                f"{name} would accelerate at {accel[k]:.0f} rad/s^2 at sample {k}, over the "
                f"{max_accel:.0f} rad/s^2 allowed; nothing was sent"
            )


def plan(
    traj: Trajectory,
    cal: Calibration,
    home: HomePose,
    geometry: ArmGeometry | None = None,
    swing_sign: int = 1,
    max_joint_speed_rad_s: float = 4.0,
    max_joint_accel_rad_s2: float = 450.0,
    gripper_pwm_limit: float | None = None,
) -> JointPlan:
    """Servo goals for a whole trajectory, or LimitError before anything moves."""
    if traj.rate_hz <= 0 or not math.isfinite(traj.rate_hz):
        raise LimitError(f"trajectory rate {traj.rate_hz} Hz must be positive")
    arrays = (traj.wrist_z, traj.wrist_angle, traj.gripper_width, traj.gripper_force)
    if any(not np.all(np.isfinite(a)) for a in arrays):
        raise LimitError("trajectory has NaN or infinite samples; nothing was sent")
    geometry = geometry or ArmGeometry()
    joints = joint_angles(traj.wrist_z, traj.wrist_angle, home, geometry, swing_sign)
    check_joint_limits(joints, cal)
    check_gripper(traj.gripper_width, traj.gripper_force, cal, gripper_pwm_limit)
    check_speed_and_accel(joints, traj.rate_hz, max_joint_speed_rad_s, max_joint_accel_rad_s2)
    goals = {
        JOINT_IDS[name]: np.array([cal.joint(name).to_tick(v) for v in q], dtype=np.int64)
        for name, q in joints.items()
    }
    g = cal.gripper
    goals[JOINT_IDS["gripper"]] = np.array(
        [g.width_to_tick(w) for w in traj.gripper_width], dtype=np.int64
    )
    # Goal Current units (XM430, mode 5) or Goal PWM units (the stock XL430, mode 16)
    current = np.array([g.force_units(f, gripper_pwm_limit) for f in traj.gripper_force], np.int64)
    return JointPlan(traj.rate_hz, joints, goals, current, np.asarray(traj.tactile_at))
