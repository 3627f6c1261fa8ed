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

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from backends.base import Trajectory  # noqa: E402
from backends.hardware import executor  # noqa: E402
from backends.hardware.backend import HardwareBackend  # noqa: E402
from backends.hardware.calibration import Calibration  # noqa: E402
from backends.hardware.emulator import ServoBusEmulator, rx150_servos  # noqa: E402
from tests.hardware.test_backend import config  # noqa: E402


def bang_bang(goal: int, present: int, force_units: int, guards: executor.Guards) -> int:
    lo, hi = guards.gripper_range or (-(1 << 30), 1 << 30)
    if goal < present - 15 and present > lo:
        return -abs(force_units)
    if goal > present + 15 and present < hi:
        return abs(force_units)
    return 0


def held_error_ticks() -> np.ndarray:
    with ServoBusEmulator(rx150_servos(servos="stock")) as emu:
        rig = HardwareBackend(config(emu, servos="stock"))
        rig.connect()
        try:
            n = 75
            width = np.where(np.arange(n) < 25, 0.035, 0.047)
            result = rig.execute(Trajectory(50.0, np.zeros(n), np.zeros(n), width, np.full(n, 8.0)))
        finally:
            rig.close()
    g = Calibration().gripper
    ticks_per_m = (g.open_tick - g.closed_tick) / (g.open_width_m - g.closed_width_m)
    return np.abs(result.gripper_width[-20:] - 0.047) * ticks_per_m


def main() -> None:
    for name, drive in (
        ("proportional (the executor's)", executor.gripper_pwm_goal),
        ("bang-bang, 15-tick deadband", bang_bang),
    ):
        executor.gripper_pwm_goal = drive  # type: ignore[assignment]
        e = held_error_ticks()
        print(f"{name}: held-width error mean {e.mean():.1f}, max {e.max():.1f} ticks")


if __name__ == "__main__":
    main()
