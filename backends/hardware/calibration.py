"""The ReactorX-150's joints, their limits, and the per-robot calibration saved as JSON.

A joint angle q (rad) maps to a servo tick as `tick = offset + q / RAD_PER_TICK`. The zero is
Interbotix's convention, not a hand-held pose: tick 2048 is 0 rad on every joint, and with all
joints at 0 the arm stands in its "home" L (upper arm up, forearm and gripper level). The
direction is the servo's own Drive Mode (`reverse`: bit 0), as in Interbotix's rx150.yaml
(reverse on shoulder, elbow and wrist_angle), never a software sign: a replaced servo whose
Drive Mode differs is refused at connect instead of moving mirrored. `offset_tick` may differ
from 2048 by a few ticks (a horn mounted a spline off), within `MAX_OFFSET_TICKS`.
Joint limits are the RX150 spec; a calibration may narrow them, never widen them.

The gripper is mapped linearly between two measured points: `closed_tick` at
`closed_width_m` and `open_tick` at `open_width_m` (RX150: 30-74 mm between the pads). Its
force is mapped to current by `newton_per_amp`, the pad force per ampere in current-based
position mode. The XM430-W350 gives ~1.8 N·m/A at 12 V; the finger drive turns that into
pad force over an effective radius that friction makes uncertain, so the default of 20 N/A
is a conservative placeholder: measure it with a force gauge on the pads and save it. The
current is capped by `current_limit_a`, which is also written to the servo's Current Limit
register (EEPROM) so the firmware enforces it whatever the host sends.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from backends.hardware import control_table as ct

ARM_JOINTS = ("waist", "shoulder", "elbow", "wrist_angle", "wrist_rotate")
GRIPPER = "gripper"
JOINT_IDS = {
    "waist": 1,
    "shoulder": 2,
    "elbow": 3,
    "wrist_angle": 4,
    "wrist_rotate": 5,
    "gripper": 6,
}

# RX150 joint limits, degrees (Interbotix spec sheet)
SPEC_LIMITS_DEG = {
    "waist": (-180.0, 180.0),
    "shoulder": (-106.0, 100.0),
    "elbow": (-102.0, 95.0),
    "wrist_angle": (-100.0, 123.0),
    "wrist_rotate": (-180.0, 180.0),
}
SPEC_GRIPPER_WIDTH_M = (0.030, 0.074)
# the model of each servo ID: the paper's arm (every servo an XM430-W350) or the RX150 as
# Interbotix ships it (XL430-W250 on wrist_angle, wrist_rotate and gripper)
SERVO_MODELS = {
    "paper": {i: ct.XM430_W350 for i in range(1, 7)},
    "stock": {i: ct.XM430_W350 if i <= 3 else ct.XL430_W250 for i in range(1, 7)},
}

# Drive Mode bit 0 per joint, as Interbotix configures the RX150 (rx150.yaml)
REVERSED_JOINTS = ("shoulder", "elbow", "wrist_angle")
# how far a joint's zero may sit from tick 2048 (a horn a spline off is ~ 1.5 deg; more is a
# servo mounted wrongly or a bad calibration)
MAX_OFFSET_TICKS = 45


class CalibrationError(ValueError):
    """A calibration file that is missing, malformed, or wider than the spec allows."""


@dataclass(frozen=True)
class JointCalibration:
    offset_tick: int = ct.CENTER_TICK
    sign: int = 1  # kept for old files: must be +1 (the direction is `reverse`)
    min_rad: float = 0.0
    max_rad: float = 0.0
    reverse: bool = False  # Drive Mode bit 0 that this joint's servo must have

    def to_tick(self, q: float) -> int:
        return round(self.offset_tick + q / ct.RAD_PER_TICK)

    def to_rad(self, tick: int | float) -> float:
        return (tick - self.offset_tick) * ct.RAD_PER_TICK

    @property
    def drive_mode(self) -> int:
        return ct.DRIVE_REVERSE if self.reverse else 0


@dataclass(frozen=True)
class GripperCalibration:
    closed_tick: int = 1500
    open_tick: int = 2600
    closed_width_m: float = SPEC_GRIPPER_WIDTH_M[0]
    open_width_m: float = SPEC_GRIPPER_WIDTH_M[1]
    newton_per_amp: float = 20.0
    current_limit_a: float = 1.0  # the most the gripper may ever draw
    # the stock arm's XL430 gripper (PWM mode): pad force at full PWM, a placeholder to measure
    newton_at_full_pwm: float = 30.0

    def width_to_tick(self, width_m: float) -> int:
        frac = (width_m - self.closed_width_m) / (self.open_width_m - self.closed_width_m)
        return round(self.closed_tick + frac * (self.open_tick - self.closed_tick))

    def tick_to_width(self, tick: int | float) -> float:
        frac = (tick - self.closed_tick) / (self.open_tick - self.closed_tick)
        return self.closed_width_m + frac * (self.open_width_m - self.closed_width_m)

    def max_force(self, pwm_limit: float | None = None) -> float:
        """The most the pads may press: the current limit (XM430, mode 5) or, for the stock
        XL430 in PWM mode, the PWM limit."""
        if pwm_limit is None:
            return self.max_force_n
        return pwm_limit * self.newton_at_full_pwm

    def force_units(self, force_n: float, pwm_limit: float | None = None) -> int:
        """Goal Current units (XM430) or Goal PWM units (stock XL430) for a pad force."""
        if pwm_limit is None:
            return self.force_to_current_units(force_n)
        return round(force_n / self.newton_at_full_pwm / ct.PWM_PER_UNIT)

    def force_to_current_units(self, force_n: float) -> int:
        return round(force_n / self.newton_per_amp / ct.AMP_PER_CURRENT_UNIT)

    def current_units_to_force(self, units: int) -> float:
        return abs(units) * ct.AMP_PER_CURRENT_UNIT * self.newton_per_amp

    @property
    def max_force_n(self) -> float:
        return self.current_limit_a * self.newton_per_amp

    @property
    def current_limit_units(self) -> int:
        return int(self.current_limit_a / ct.AMP_PER_CURRENT_UNIT)


def _default_joints() -> dict[str, JointCalibration]:
    return {
        name: JointCalibration(
            min_rad=math.radians(lo), max_rad=math.radians(hi), reverse=name in REVERSED_JOINTS
        )
        for name, (lo, hi) in SPEC_LIMITS_DEG.items()
    }


@dataclass(frozen=True)
class Calibration:
    robot: str = "rx150"
    joints: dict[str, JointCalibration] = field(default_factory=_default_joints)
    gripper: GripperCalibration = field(default_factory=GripperCalibration)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        if set(self.joints) != set(ARM_JOINTS):
            raise CalibrationError(f"calibration joints must be {', '.join(ARM_JOINTS)}")
        for name, cal in self.joints.items():
            lo, hi = (math.radians(d) for d in SPEC_LIMITS_DEG[name])
            if cal.sign != 1:
                raise CalibrationError(
                    f"calibration: {name} sign {cal.sign}: the direction is the servo's Drive "
                    f"Mode now (`reverse`), the sign must be 1"
                )
            if abs(cal.offset_tick - ct.CENTER_TICK) > MAX_OFFSET_TICKS:
                raise CalibrationError(
                    f"calibration: {name} zero at tick {cal.offset_tick} is more than "
                    f"{MAX_OFFSET_TICKS} ticks from 2048 (the RX150's zero): re-mount the horn "
                    f"or run `swingctl hw calibrate` again"
                )
            if not lo - 1e-9 <= cal.min_rad < cal.max_rad <= hi + 1e-9:
                raise CalibrationError(
                    f"calibration: {name} limits [{math.degrees(cal.min_rad):.1f}, "
                    f"{math.degrees(cal.max_rad):.1f}] deg are outside the RX150 spec "
                    f"[{math.degrees(lo):.0f}, {math.degrees(hi):.0f}]"
                )
        g = self.gripper
        wlo, whi = SPEC_GRIPPER_WIDTH_M
        if not wlo - 1e-9 <= g.closed_width_m < g.open_width_m <= whi + 1e-9:
            raise CalibrationError("calibration: gripper widths outside the RX150's 30-74 mm")
        if g.closed_tick == g.open_tick or g.newton_per_amp <= 0 or g.current_limit_a <= 0:
            raise CalibrationError("calibration: gripper ticks, newton_per_amp or current limit")

    def joint(self, name: str) -> JointCalibration:
        return self.joints[name]

    def with_offsets(self, ticks: dict[str, int]) -> Calibration:
        """A copy whose joint zero is where each servo is now (arm held at the home L)."""
        joints = {
            n: replace(c, offset_tick=int(ticks.get(n, c.offset_tick)))
            for n, c in self.joints.items()
        }
        return replace(self, joints=joints)

    def save(self, path: str | Path) -> None:
        data = {
            "robot": self.robot,
            "joints": {n: asdict(c) for n, c in self.joints.items()},
            "gripper": asdict(self.gripper),
        }
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(json.dumps(data, indent=2) + "\n")
        tmp.replace(path)  # atomic: a crash never leaves half a calibration

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        path = Path(path)
        try:
            data = json.loads(path.read_text())
            joints = {
                n: JointCalibration(**({"reverse": n in REVERSED_JOINTS} | c))
                for n, c in data["joints"].items()
            }
            return cls(
                robot=str(data.get("robot", "rx150")),
                joints=joints,
                gripper=GripperCalibration(**data.get("gripper", {})),
            )
        except FileNotFoundError:
            raise CalibrationError(f"calibration file {path} does not exist") from None
        except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as exc:
            raise CalibrationError(f"calibration file {path} is malformed: {exc}") from None
