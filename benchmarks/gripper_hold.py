"""How well the stock XL430 gripper (PWM mode) holds a width it is given, on the emulator.

The swing loosens the grip to a chosen width and holds it; in PWM mode the host closes the
loop. Prints the held width's error 0.5 s after a 12 mm step (the last 20 samples at 50 Hz)
for the proportional drive the executor uses and for the bang-bang drive it replaced (full
force PWM outside a 15-tick deadband, nothing inside).

    .venv/bin/python benchmarks/gripper_hold.py
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from backends.hardware import executor  # noqa: E402
from tests.hardware.support import stock_gripper_held_error  # noqa: E402


def bang_bang(goal: int, present: int, force_units: int, guards: executor.Guards) -> int:
    lo, hi = guards.gripper_range or (-(1 << 30), 1 << 30)
    if goal < present - 15 and present > lo:
        return -abs(force_units)
    if goal > present + 15 and present < hi:
        return abs(force_units)
    return 0


def main() -> None:
    for name, drive in (
        ("proportional (the executor's)", executor.gripper_pwm_goal),
        ("bang-bang, 15-tick deadband", bang_bang),
    ):
        executor.gripper_pwm_goal = drive  # type: ignore[assignment]
        e = stock_gripper_held_error()
        print(f"{name}: held-width error mean {e.mean():.1f}, max {e.max():.1f} ticks")


if __name__ == "__main__":
    main()
