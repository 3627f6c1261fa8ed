"""How far the object turns after the gripper is told to re-tighten: the closed loop's stop
model (stages.feedback), measured on the recipe's training objects only.

    python benchmarks/grip_stop.py recipes/paper.toml [--trials 4]

Each trial swings a training object at a random width of the recipe's range and commands the
re-tightening at a random sample of the loop's window (after the wrist's reversal; the open
loop's own closing comes later). From the true in-hand angle: the velocity omega at the
command and the travel until the object stops (its velocity first turns back). The grip's
deceleration and delay of `stages.feedback.stop_travel` (which adds the wrist's planned
acceleration) that fit those travels best (least mean absolute error, on a grid) over the
swings still rising are the two `[swing.feedback]` defaults.
"""

from __future__ import annotations

import argparse

import numpy as np

from stages import swing
from stages.feedback import RetightenAt, close_tail, stop_travel
from stages.trial import run as run_trial
from swingctl.config import recipe as recipes
from swingctl.rig.factory import make_backend


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("recipe")
    ap.add_argument("--trials", type=int, default=4, help="per training object")
    ap.add_argument("--verbose", action="store_true", help="one line per swing")
    args = ap.parse_args()
    r = recipes.load(args.recipe)
    objects = r.training_specs()
    s = r.swing
    start, end = s.feedback_window  # after the wrist's reversal: where the loop acts
    rng = np.random.default_rng(0)
    rows = []
    grip = r.grasp.width_mm / 1000.0
    with make_backend(r, "sim") as backend:
        for obj in objects:
            for k in range(args.trials):
                width = float(rng.uniform(*s.width_range_mm))
                at = int(rng.integers(start, end))
                tail = close_tail(width / 1000.0, grip, s.close_s, s.rate_hz)
                # the exploration as a trial runs it, then this swing, then the reset
                run_trial(backend, r, obj, 10_000 + k, width, only={"tilt", "shake"})
                sw = backend.execute(
                    swing.trajectory(s, width, grip, r.grasp.force_n), RetightenAt(at, tail)
                )
                backend.reset()
                if not sw.in_hand:
                    continue
                a = sw.object_angle
                w = np.gradient(a, sw.time_s)
                omega = w[at]
                after = np.flatnonzero(w[at + 1 :] <= 0)
                if omega <= np.deg2rad(100) or not len(after):
                    continue
                stop = at + 1 + after[0]
                accel = swing.wrist_accel(swing.trajectory(s, width, grip, r.grasp.force_n))
                rows.append((omega, a[stop] - a[at], accel[at + 1 :]))
                if args.verbose:
                    print(
                        f"{obj.object_id} w {width:.2f} at {at} angle {np.rad2deg(a[at]):.0f} "
                        f"omega {np.rad2deg(omega):.0f} travel {np.rad2deg(a[stop] - a[at]):.1f} "
                        f"stop at {stop}"
                    )
    omega = np.array([row[0] for row in rows])
    travel = np.array([row[1] for row in rows])

    def residual(decel_dps2: float, delay_ms: float) -> np.ndarray:
        d, t = np.deg2rad(decel_dps2), delay_ms / 1000.0
        fit = [stop_travel(w, acc, s.rate_hz, d, t) for w, _, acc in rows]
        return np.rad2deg(travel - np.array(fit))

    grid = [(d, t) for d in range(5000, 60001, 1000) for t in (0.0, 5.0, 10.0, 15.0, 20.0)]
    decel, delay = min(grid, key=lambda g: float(np.abs(residual(*g)).mean()))
    resid = residual(decel, delay)
    print(f"{len(rows)} swings still rising at the command, {len(objects)} training objects")
    lo, hi = np.rad2deg(omega).min(), np.rad2deg(omega).max()
    print(f"omega at the command: {lo:.0f}-{hi:.0f} deg/s")
    print(f"travel: {np.rad2deg(travel).mean():.1f} deg mean")
    print(f"stop_delay_ms = {delay:g}")
    print(f"stop_decel_dps2 = {decel:g}")
    print(f"residual: {np.abs(resid).mean():.1f} deg mean, {np.abs(resid).max():.1f} max")


if __name__ == "__main__":
    main()
