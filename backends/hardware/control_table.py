"""The XM430-W350 and XL430-W250 control tables (Protocol 2.0): addresses, sizes and units.

Only the registers this project touches are named. Addresses below 64 are EEPROM and accept
writes only while Torque Enable is 0. The two models share every address named here except
the current registers: an XL430-W250 has no Current Limit (38) and no Goal Current (102), and
its address 126 is Present Load (0.1 %), not Present Current; it has no current-based
position mode (5), only 1, 3, 4 and 16 (PWM). Facts from the ROBOTIS e-Manual.
"""

from __future__ import annotations

from typing import NamedTuple


class Register(NamedTuple):
    address: int
    size: int  # bytes, little endian


MODEL_NUMBER = Register(0, 2)
FIRMWARE_VERSION = Register(6, 1)
ID = Register(7, 1)
BAUD_RATE = Register(8, 1)
RETURN_DELAY_TIME = Register(9, 1)  # 2 us units; factory 250 (500 us), Interbotix/LeRobot 0
DRIVE_MODE = Register(10, 1)  # bit 0 reverse, bit 2 time-based profile, bit 3 torque on by goal
OPERATING_MODE = Register(11, 1)
HOMING_OFFSET = Register(20, 4)  # ticks added to every position read; Interbotix's zero: 0
TEMPERATURE_LIMIT = Register(31, 1)  # deg C; factory 80: over it, an overheating error
PWM_LIMIT = Register(36, 2)
VELOCITY_LIMIT = Register(44, 4)  # 0.229 rpm units
MAX_POSITION_LIMIT = Register(48, 4)
MIN_POSITION_LIMIT = Register(52, 4)
CURRENT_LIMIT = Register(38, 2)
SHUTDOWN = Register(63, 1)  # the Hardware Error Status bits that drop torque; factory 0x34
TORQUE_ENABLE = Register(64, 1)
HARDWARE_ERROR_STATUS = Register(70, 1)
POSITION_I_GAIN = Register(82, 2)  # factory 0: a P(D)-controlled joint sags under load
BUS_WATCHDOG = Register(98, 1)  # 20 ms units, 0 off; a watchdog error refuses goals until 0
GOAL_PWM = Register(100, 2)  # 0.113 % units
GOAL_CURRENT = Register(102, 2)  # XM430 only
# velocity-based profile: 214.577 rev/min^2 units; time-based: the acceleration time, ms
PROFILE_ACCELERATION = Register(108, 4)
# velocity-based profile: 0.229 rpm units; time-based: the whole move's time, ms; 0 = at once
PROFILE_VELOCITY = Register(112, 4)
GOAL_POSITION = Register(116, 4)
PRESENT_PWM = Register(124, 2)
PRESENT_CURRENT = Register(126, 2)  # XM430; on an XL430 this address is Present Load
PRESENT_LOAD = PRESENT_CURRENT  # XL430-W250: 0.1 % of the maximum torque
PRESENT_VELOCITY = Register(128, 4)
PRESENT_POSITION = Register(132, 4)
PRESENT_INPUT_VOLTAGE = Register(144, 2)
PRESENT_TEMPERATURE = Register(146, 1)

EEPROM_END = 64  # addresses below this are EEPROM
TABLE_SIZE = 147  # through Present Temperature

# Operating Mode values
MODE_CURRENT = 0
MODE_VELOCITY = 1
MODE_POSITION = 3
MODE_EXTENDED_POSITION = 4
MODE_CURRENT_BASED_POSITION = 5
MODE_PWM = 16
OPERATING_MODES = (
    MODE_CURRENT,
    MODE_VELOCITY,
    MODE_POSITION,
    MODE_EXTENDED_POSITION,
    MODE_CURRENT_BASED_POSITION,
    MODE_PWM,
)

XM430_W350 = 1020
XL430_W250 = 1060
MODEL_NAMES = {
    1020: "XM430-W350",
    1030: "XM430-W210",
    1060: "XL430-W250",
    1120: "XM540-W270",
    1130: "XM540-W150",
    1190: "XL330-M077",
    1200: "XL330-M288",
    311: "MX-64(2.0)",
    321: "MX-106(2.0)",
}

# Baud Rate register value -> bits per second
BAUD_RATES = {
    0: 9600,
    1: 57600,
    2: 115200,
    3: 1_000_000,
    4: 2_000_000,
    5: 3_000_000,
    6: 4_000_000,
    7: 4_500_000,
}

# Operating modes each model has (e-Manual): the XL430 has no current-based modes
MODEL_MODES = {
    XM430_W350: frozenset(OPERATING_MODES),
    XL430_W250: frozenset({MODE_VELOCITY, MODE_POSITION, MODE_EXTENDED_POSITION, MODE_PWM}),
}
# registers that exist only where a model has a current sensor
CURRENT_REGISTERS = (CURRENT_LIMIT, GOAL_CURRENT)


def has_current(model_number: int) -> bool:
    """Current Limit, Goal Current and Present Current exist (XM430), or not (XL430)."""
    return model_number != XL430_W250


# Drive Mode bits
DRIVE_REVERSE = 0x01  # CW is positive: the position reads mirrored
DRIVE_TIME_PROFILE = 0x04  # profiles in ms, not in velocity/acceleration units
DRIVE_TORQUE_ON_BY_GOAL = 0x08  # a goal written with torque off turns torque on (firmware 46+)

# Shutdown's factory bits: overheating, electrical shock, overload (e-Manual). Input voltage
# (bit 0) is left out on purpose: a supply dip under a fast swing would drop the arm
FACTORY_SHUTDOWN = 0x34
FACTORY_TEMPERATURE_LIMIT_C = 80
MAX_PROFILE_MS = 32767  # the time-based profile's longest move

# Status packet error byte: bit 7 is the alert (a Hardware Error Status is set)
ERROR_ALERT = 0x80

# Units of the XM430-W350 (e-Manual)
TICKS_PER_REV = 4096
RAD_PER_TICK = 2 * 3.141592653589793 / TICKS_PER_REV
CENTER_TICK = 2048
AMP_PER_CURRENT_UNIT = 0.00269
VOLT_PER_UNIT = 0.1
RPM_PER_VELOCITY_UNIT = 0.229
RPM2_PER_ACCEL_UNIT = 214.577  # Profile Acceleration, rev/min^2
PWM_PER_UNIT = 0.00113  # Goal PWM / PWM Limit, fraction of full voltage
MAX_PWM_UNITS = 885
LOAD_PER_UNIT = 0.001  # XL430 Present Load, fraction of the maximum torque
RETURN_DELAY_US_PER_UNIT = 2.0
FACTORY_RETURN_DELAY_US = 250 * RETURN_DELAY_US_PER_UNIT  # until a servo's own is read
XM430_NO_LOAD_RAD_S = 46 * 2 * 3.141592653589793 / 60  # 46 rpm at 12 V


def velocity_units(rad_s: float) -> int:
    """rad/s -> Profile Velocity / Velocity Limit units (0.229 rpm), at least 1."""
    return max(1, round(rad_s * 60 / (2 * 3.141592653589793) / RPM_PER_VELOCITY_UNIT))


def accel_units(rad_s2: float) -> int:
    """rad/s^2 -> Profile Acceleration units (214.577 rev/min^2), at least 1."""
    return max(1, round(rad_s2 * 3600 / (2 * 3.141592653589793) / RPM2_PER_ACCEL_UNIT))


def units_to_rad_s(units: int) -> float:
    return units * RPM_PER_VELOCITY_UNIT * 2 * 3.141592653589793 / 60


# Hardware Error Status bits
HARDWARE_ERROR_BITS = {
    0: "input voltage error",
    2: "overheating error",
    3: "motor encoder error",
    4: "electrical shock error",
    5: "overload error",
}


def describe_hardware_error(status: int) -> str:
    """Name the set bits of Hardware Error Status, e.g. 'overload error, overheating error'."""
    names = [name for bit, name in HARDWARE_ERROR_BITS.items() if status & (1 << bit)]
    return (
        ", ".join(names) if names else ("none" if status == 0 else f"unknown bits 0x{status:02x}")
    )


def model_name(model_number: int) -> str:
    return MODEL_NAMES.get(model_number, f"model {model_number}")


def to_signed(value: int, size: int) -> int:
    """Two's complement of a register read as unsigned (Present Current/Position are signed)."""
    bits = 8 * size
    return value - (1 << bits) if value >= 1 << (bits - 1) else value


def to_unsigned(value: int, size: int) -> int:
    return value & ((1 << (8 * size)) - 1)


def register_name(reg: Register) -> str:
    """'Drive Mode' for DRIVE_MODE, as the e-Manual names it."""
    for name, value in globals().items():
        if value == reg and isinstance(value, Register) and name != "PRESENT_LOAD":
            return name.replace("_", " ").title().replace("Pwm", "PWM")
    return f"address {reg.address}"
