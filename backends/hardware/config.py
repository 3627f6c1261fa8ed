"""The real rig's settings: the one definition, read from a recipe's `[hardware]` table.

`HardwareConfig` is what `HardwareBackend` runs with and, as it stands, the schema of the
recipe's `[hardware]` table (swingctl validates the table into it: an unknown key or a
wrong type is a field-level error). Every field a lab sets is here, with its unit; the
commented example is `recipes/hardware.toml`, the guide `docs/hardware.md`.

This module imports only pydantic, so reading a recipe never loads OpenCV or the SDK.
"""

from __future__ import annotations

from dataclasses import field
from typing import Literal

from pydantic import ConfigDict, Field
from pydantic.dataclasses import dataclass

_STRICT = ConfigDict(extra="forbid")


@dataclass(frozen=True, config=_STRICT)
class HomePose:
    """Where the wrist trajectory's zero is: grasp point and pitch in the arm's plane."""

    # chosen for range: here the wrist can pitch the gripper from -30 to +60 deg over
    # +-5 cm of wrist_z before wrist_angle meets its -100 deg limit
    x_m: float = 0.36
    z_m: float = 0.18
    pitch_rad: float = 0.0
    waist_rad: float = 0.0
    wrist_rotate_rad: float = 0.0


@dataclass(frozen=True, config=_STRICT)
class HardwareConfig:
    """The ReactorX-150, its GelSight and its angle camera (recipe table `[hardware]`)."""

    port: str = "/dev/ttyUSB0"  # the U2D2's serial device
    baudrate: int = Field(default=1_000_000, gt=0)  # bps; the RX150 ships at 1 Mbps
    latency_ms: float | None = Field(
        default=None, gt=0
    )  # None: read the adapter's, else the SDK's 16
    retries: int = Field(default=3, ge=0)  # a failed bus transaction is retried this often
    calibration: str | None = None  # path of the robot's calibration JSON; None: defaults
    # which servos the arm has: "paper" (six XM430-W350, as the paper) or "stock" (as
    # Interbotix ships the RX150: XL430-W250 on wrist_angle, wrist_rotate and gripper)
    servos: Literal["paper", "stock"] = "paper"
    # GelSight: a stable device path (/dev/v4l/by-id/...), an index, a video file (replayed
    # frame by frame) or "paced:FILE" (a file replayed as a live camera, at its frame rate)
    camera: str | int | None = None
    camera_size: tuple[int, int] = (320, 240)  # width x height asked of a live camera, px
    camera_fps: float = Field(default=25.0, gt=0)  # asked of a live camera
    camera_fourcc: str = Field(default="MJPG", min_length=4, max_length=4)
    camera_exposure: float | None = None  # the V4L2 exposure value; None: the camera's auto
    camera_crop: float = Field(default=0.0, ge=0, lt=0.5)  # border cut off each side, fraction
    grid: tuple[int, int] = (8, 10)  # the sensor's marker rows x cols
    dot_diameter_px: float = Field(default=11.0, gt=0)
    angle_camera: str | int | None = None  # the camera that sees the ArUco tags
    object_tag: int = Field(default=1, ge=0)  # ArUco id on the object's rack
    gripper_tag: int | None = Field(default=0, ge=0)  # ArUco id on the fixed finger; None: none
    angle_sign: Literal[1, -1] = 1  # -1: the camera sees a swing-up counter-clockwise
    home: HomePose = field(default_factory=HomePose)
    swing_sign: Literal[1, -1] = 1  # +1: a positive wrist angle pitches the gripper up
    control_rate_hz: float = Field(default=100.0, gt=0)  # the backend's own moves (home, grasp)
    move_speed_rad_s: float = Field(default=0.8, gt=0)  # the speed of those moves
    # no trajectory may turn a joint faster (XM430-W350: 4.8 rad/s no-load, less under load);
    # also written as each servo's Velocity Limit and the Profile Velocity of streamed moves
    max_joint_speed_rad_s: float = Field(default=4.0, gt=0)
    # nor accelerate it harder (the shake's wrist reverses at ~370 rad/s^2); also the
    # Profile Acceleration of streamed moves
    max_joint_accel_rad_s2: float = Field(default=450.0, gt=0)
    # the safe stop and `hw park`: the servos' own profile takes the arm to the sleep pose
    park_speed_rad_s: float = Field(default=0.5, gt=0)
    park_accel_rad_s2: float = Field(default=3.0, gt=0)
    park_timeout_s: float = Field(default=15.0, gt=0)
    # arm joints (XM430): Current Limit register, and a collision when a joint draws more
    arm_current_limit_a: float = Field(default=1.5, gt=0)
    arm_load_limit: float = Field(default=0.9, gt=0, le=1.0)  # XL430 joints: Present Load
    # stock arm: the XL430 gripper in PWM mode; its PWM Limit (fraction of full voltage). The
    # backend refuses more than Interbotix's gripper_pressure_upper_limit (350 of 885): what
    # it grips with for seconds without an overload error (a recipe is not refused for it,
    # so that datasets whose stored recipes said 0.5 still open)
    gripper_pwm_limit: float = Field(default=0.39, gt=0, le=1.0)
    settle_s: float = Field(default=0.3, ge=0)  # after a grasp, before the object hangs at rest
    prepare_timeout_s: float = Field(default=30.0, gt=0)  # waiting for the recycle box
    # a joint this far behind its goal for `following_samples` samples is blocked: stop
    max_following_error_rad: float = Field(default=0.15, gt=0)
    following_samples: int = Field(default=3, ge=1)
    arrival_tolerance_rad: float = Field(default=0.03, gt=0)  # a move's end; gravity sags
    grasp_margin_m: float = Field(
        default=0.002, ge=0
    )  # closed this near to fully closed: nothing held
    sleep_on_close: bool = True  # fold the arm to its sleep pose before torque off
