"""Fixtures for the hardware tests: a pty servo emulator that the real dynamixel-sdk talks to."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from backends.hardware.emulator import ServoBusEmulator, rx150_servos  # noqa: E402
from tests.hardware.support import DATA  # noqa: E402


@pytest.fixture(autouse=True)
def _quick_thread_switches() -> Iterator[None]:
    # the SDK busy-polls the port; let the emulator thread in promptly to answer it
    old = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)
    yield
    sys.setswitchinterval(old)


@pytest.fixture
def emulator() -> Iterator[ServoBusEmulator]:
    with ServoBusEmulator(rx150_servos()) as emu:
        yield emu


@pytest.fixture
def gelsight_data() -> Path:
    if not (DATA / "mini_example.avi").is_file():
        pytest.skip(f"GelSight Mini data not found at {DATA}")
    return DATA
