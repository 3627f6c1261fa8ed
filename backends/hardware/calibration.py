"""The ReactorX-150's joints, their limits, and the per-robot calibration saved as JSON.

A joint angle q (rad) maps to a servo tick as `tick = offset + sign * q / RAD_PER_TICK`.
The default calibration is Interbotix's convention: tick 2048 is 0 rad on every joint, with
all joints at 0 the arm stands in its "home" L (upper arm up, forearm and gripper level).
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


class CalibrationError(ValueError):
    """A calibration file that is missing, malformed, or wider than the spec allows."""


@dataclass(frozen=True)
class JointCalibration:
    offset_tick: int = ct.CENTER_TICK
    sign: int = 1
    min_rad: float = 0.0
    max_rad: float = 0.0

    def to_tick(self, q: float) -> int:
        return round(self.offset_tick + self.sign * q / ct.RAD_PER_TICK)

    def to_rad(self, tick: int | float) -> float:
        return self.sign * (tick - self.offset_tick) * ct.RAD_PER_TICK


@dataclass(frozen=True)
class GripperCalibration:
    closed_tick: int = 1500
    open_tick: int = 2600
    closed_width_m: float = SPEC_GRIPPER_WIDTH_M[0]
    open_width_m: float = SPEC_GRIPPER_WIDTH_M[1]
    newton_per_amp: float = 20.0
    current_limit_a: float = 1.0  # the most the gripper may ever draw

    def width_to_tick(self, width_m: float) -> int:
        frac = (width_m - self.closed_width_m) / (self.open_width_m - self.closed_width_m)
        return round(self.closed_tick + frac * (self.open_tick - self.closed_tick))

    def tick_to_width(self, tick: int | float) -> float:
        frac = (tick - self.closed_tick) / (self.open_tick - self.closed_tick)
        return self.closed_width_m + frac * (self.open_width_m - self.closed_width_m)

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
        name: JointCalibration(min_rad=math.radians(lo), max_rad=math.radians(hi))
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
            if cal.sign not in (-1, 1):
                raise CalibrationError(f"calibration: {name} sign must be +1 or -1")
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
            joints = {n: JointCalibration(**c) for n, c in data["joints"].items()}
            return cls(
                robot=str(data.get("robot", "rx150")),
                joints=joints,
                gripper=GripperCalibration(**data.get("gripper", {})),
            )
        except FileNotFoundError:
            raise CalibrationError(f"calibration file {path} does not exist") from None
        except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as exc:
            raise CalibrationError(f"calibration file {path} is malformed: {exc}") from None
