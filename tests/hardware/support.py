"""Constants and the bus opener shared by the hardware tests."""

from pathlib import Path

import numpy as np

from backends.hardware.bus import DynamixelBus
from backends.hardware.calibration import JOINT_IDS, Calibration
from backends.hardware.emulator import ServoBusEmulator, rx150_servos

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data" / "gelsight-mini"
# The emulator is a Python thread on a shared host, not a servo that answers in microseconds:
# its replies wait for the scheduler. 4 ms keeps missing-servo tests fast and stays under the
# bus's warning for a slow latency timer (over 4 ms). CI's stalled VMs have left a transaction
# unanswered for 4 and for 9 tries at a fixed wait; with the bus's doubling wait, RETRIES
# rides out about 1.1 s, as a real bus retries a reply lost to noise.
LATENCY_MS = 4.0
RETRIES = 8


def open_bus(emu: ServoBusEmulator, **kw) -> DynamixelBus:
    """An open bus to the emulator, at the tests' latency and retries unless `kw` says."""
    kw.setdefault("retries", RETRIES)
    bus = DynamixelBus(emu.port, JOINT_IDS, latency_ms=LATENCY_MS, **kw)
    bus.open()
    return bus


def stock_gripper_held_error() -> np.ndarray:
    """The stock arm's PWM gripper told to open from 35 to 47 mm and hold there (50 Hz): how
    far (ticks) it is from 47 mm over the last 20 samples, 0.5 s after the step."""
    from backends.base import Trajectory
    from backends.hardware.backend import HardwareBackend
    from tests.hardware.test_backend import config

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
