"""Constants and the bus opener shared by the hardware tests."""

from pathlib import Path

from backends.hardware.bus import DynamixelBus
from backends.hardware.calibration import JOINT_IDS
from backends.hardware.emulator import ServoBusEmulator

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
