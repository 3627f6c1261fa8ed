"""How far the wrist falls behind a swing on the servo emulator when the host stalls.

    python benchmarks/follow_under_load.py [--swings 10] [--scale 2]
    (beside it, to load the host: for i in 1 2 3 4; do sh -c 'while :; do :; done' & done)

Runs the backend tests' swing (tests/hardware/test_backend.py; `--scale 2` is its old speed,
the wrist at 4.1 rad/s against a profile cap of 4.4) through HardwareBackend over real
Protocol 2.0 packets to the emulator, and prints per swing the longest gap between samples,
how late the latest sample ran, and the wrist's worst error against the goal of the same
sample, beside the following-error guard's 0.15 rad. A stall near the cap leaves the servo
behind for good: it cannot run faster than its goals to make the time up.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the tests' trajectories

from backends.hardware.backend import HardwareBackend  # noqa: E402
from backends.hardware.calibration import Calibration  # noqa: E402
from backends.hardware.emulator import ServoBusEmulator, rx150_servos  # noqa: E402
from tests.hardware.test_backend import FORCE, OBJ, OBSTACLE_M, WIDTH, config, swing  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--swings", type=int, default=10)
    ap.add_argument("--scale", type=float, default=1.0, help="the swing's amplitude, x")
    args = ap.parse_args()
    sys.setswitchinterval(0.0005)  # as the hardware tests do: the emulator thread gets in
    base = swing()
    traj = replace(
        base,
        wrist_z=base.wrist_z * args.scale,
        wrist_angle=base.wrist_angle * args.scale,
        tactile_at=np.zeros(0, np.int64),
    )
    for _ in range(args.swings):
        with ServoBusEmulator(rx150_servos()) as emu:
            emu.servos[6].obstacle_tick = Calibration().gripper.width_to_tick(OBSTACLE_M)
            rig = HardwareBackend(config(emu))
            with rig:
                rig.prepare(OBJ, seed=0)
                rig.grasp(WIDTH, FORCE)
                try:
                    r = rig.execute(traj)
                except RuntimeError as exc:
                    print(f"stopped: {str(exc)[:110]}", flush=True)
                    continue
            gap = np.diff(r.time_s).max() * 1e3
            late = (r.time_s - np.arange(len(r.time_s)) / traj.rate_hz).max() * 1e3
            worst = math.degrees(np.abs(r.wrist_angle - traj.wrist_angle).max())
            print(f"gap {gap:5.1f} ms, late {late:5.1f} ms, wrist off {worst:4.1f} deg (guard 8.6)")


if __name__ == "__main__":
    main()
