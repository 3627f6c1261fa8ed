"""The XM430-W350 control table (Protocol 2.0): addresses, sizes and units.

Only the registers this project touches are named. Addresses below 64 are EEPROM and accept
writes only while Torque Enable is 0.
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
RETURN_DELAY_TIME = Register(9, 1)
OPERATING_MODE = Register(11, 1)
MAX_POSITION_LIMIT = Register(48, 4)
MIN_POSITION_LIMIT = Register(52, 4)
CURRENT_LIMIT = Register(38, 2)
TORQUE_ENABLE = Register(64, 1)
HARDWARE_ERROR_STATUS = Register(70, 1)
GOAL_CURRENT = Register(102, 2)
PROFILE_VELOCITY = Register(112, 4)
GOAL_POSITION = Register(116, 4)
PRESENT_CURRENT = Register(126, 2)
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

# Units of the XM430-W350 (e-Manual)
TICKS_PER_REV = 4096
RAD_PER_TICK = 2 * 3.141592653589793 / TICKS_PER_REV
CENTER_TICK = 2048
AMP_PER_CURRENT_UNIT = 0.00269
VOLT_PER_UNIT = 0.1
RPM_PER_VELOCITY_UNIT = 0.229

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
