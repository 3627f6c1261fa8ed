"""How fast `swingctl hw park` folds an arm left raised in the time-based profile (Drive Mode
bit 2, which the Interbotix Python API leaves in EEPROM), on the emulator.

    .venv/bin/python benchmarks/park_fold.py [TREE]

TREE (default: this checkout) is the swingctl tree whose CLI parks, so an older commit's
worktree can be measured beside this one. Prints each arm joint's peak speed and the time
from the first torque on to the last torque off (the park's own profile: 0.5 rad/s).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(HERE))

from backends.hardware import control_table as ct  # noqa: E402
from backends.hardware.emulator import ServoBusEmulator, rx150_servos  # noqa: E402

RAISED = {2: 1400, 3: 2700, 4: 2300}  # upper arm forward, forearm level, wrist a little down


def main(tree: str) -> None:
    with ServoBusEmulator(rx150_servos()) as emu:
        for s in emu.servos.values():
            s.poke(ct.DRIVE_MODE, s.peek(ct.DRIVE_MODE) | ct.DRIVE_TIME_PROFILE)
        emu.hold_at(RAISED)
        cmd = [sys.executable, "-m", "swingctl", "hw", "park", "--port", emu.port]
        r = subprocess.run(
            [*cmd, "--latency-ms", "4", "--retries", "8"],
            env=os.environ | {"PYTHONPATH": tree},
            capture_output=True,
            text=True,
            cwd="/tmp",
        )
        on = [t for t, _, what, _ in emu.events if what == "torque on"]
        off = [t for t, _, what, _ in emu.events if what == "torque off"]
        print(f"{tree}: exit {r.returncode} {(r.stdout or r.stderr).strip()[:120]}")
        for i in RAISED:
            print(f"  ID {i}: peak {emu.servos[i].peak_speed_tick_s * ct.RAD_PER_TICK:.2f} rad/s")
        if on and off:
            print(f"  first torque on -> last torque off: {max(off) - min(on):.3f} s")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else str(HERE))
