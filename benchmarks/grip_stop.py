"""How far the object turns after the gripper is told to re-tighten: the closed loop's stop
model (stages.feedback), measured on the recipe's training objects only.

    python benchmarks/grip_stop.py recipes/paper.toml [--trials 4]

Each trial swings a training object at a random width of the recipe's range and commands the
re-tightening at a random sample of the free rotation (the open loop's own closing comes
later). From the true in-hand angle: the velocity omega at the command and the travel until
the object stops (its velocity first turns back). A least-squares fit of
    travel = omega * stop_delay + omega |omega| / (2 stop_decel)
over the swings that were still rising gives the two `[swing.feedback]` defaults.
"""

from __future__ import annotations

import argparse

import numpy as np

from backends.base import AngleReading, Feedback, SensorSpec
from stages import swing
from stages.feedback import close_tail
from stages.trial import run as run_trial
from swingctl import recipe as recipes
from swingctl.backend_factory import make_backend


class CloseAt(Feedback):
    """Re-tighten at one sample, whatever the sensor says."""

    sensor = SensorSpec("camera", 200.0, 0.0, 0.0)

    def __init__(self, sample: int, tail: np.ndarray) -> None:
        self.sample, self.tail = sample, tail

    def observe(self, sample: int, now_s: float, readings: list[AngleReading]) -> np.ndarray | None:
        return self.tail if sample == self.sample else None


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("recipe")
    ap.add_argument("--trials", type=int, default=4, help="per training object")
    ap.add_argument("--verbose", action="store_true", help="one line per swing")
    args = ap.parse_args()
    r = recipes.load(args.recipe)
    unseen = set(r.splits.unseen_test_objects)
    objects = [o for o in r.object_specs() if o.object_id not in unseen]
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
                    swing.trajectory(s, width, grip, r.grasp.force_n), CloseAt(at, tail)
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
                rows.append((omega, a[stop] - a[at]))
                if args.verbose:
                    print(f"{obj.object_id} w {width:.2f} at {at} angle {np.rad2deg(a[at]):.0f} "
                          f"omega {np.rad2deg(omega):.0f} travel {np.rad2deg(a[stop] - a[at]):.1f} "
                          f"stop at {stop}")
    omega, travel = np.array(rows).T
    design = np.c_[omega, omega * np.abs(omega)]
    (delay, b), *_ = np.linalg.lstsq(design, travel, rcond=None)
    if delay < 0:  # a delay cannot be negative: the deceleration alone, refit
        print(f"unconstrained fit: delay {delay * 1000:.1f} ms; refit with delay 0")
        delay, b = 0.0, float(design[:, 1] @ travel / (design[:, 1] @ design[:, 1]))
    fit = design @ np.array([delay, b])
    resid = np.rad2deg(travel - fit)
    print(f"{len(rows)} swings still rising at the command, {len(objects)} training objects")
    lo, hi = np.rad2deg(omega).min(), np.rad2deg(omega).max()
    print(f"omega at the command: {lo:.0f}-{hi:.0f} deg/s")
    print(f"travel: {np.rad2deg(travel).mean():.1f} deg mean")
    print(f"stop_delay_ms = {delay * 1000:.1f}")
    print(f"stop_decel_dps2 = {np.rad2deg(1 / (2 * b)):.0f}" if b > 0 else "no deceleration fit")
    print(f"residual: {np.abs(resid).mean():.1f} deg mean, {np.abs(resid).max():.1f} max")


if __name__ == "__main__":
    main()
