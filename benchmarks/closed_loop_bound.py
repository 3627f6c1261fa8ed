"""The best a single re-tightening could do: an upper bound on what any closed loop of
`stages.feedback`'s kind (one re-tightening, no second chance) can gain over the open loop.

    python benchmarks/closed_loop_bound.py recipes/paper.toml RUNS/combined-unseen [--overshoot 0]

For each of every third training object (the unseen test objects are left out: the loop is
designed on the training objects) and each target 45/90/135/180 deg: the open-loop swing with
the model's width, then the same trial (same seed, so the same exploration and noise)
re-tightened at every second sample of the loop's window, and the best of those and the
open loop kept, as an oracle that knew the outcome would. With `--overshoot D` the width is
chosen for the target + D deg (more momentum to stop). Prints the open-loop mean error and
the oracle's.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from stages import swing
from stages.feedback import RetightenAt, close_tail
from stages.trial import run as run_trial
from swingctl.config import recipe as recipes
from swingctl.deploy.swing_up import design_objects, design_swings, load_predictor, swing_up
from swingctl.rig.factory import make_backend


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("recipe")
    ap.add_argument("run", type=Path)
    ap.add_argument("--overshoot", type=float, default=0.0, help="deg added to the target")
    args = ap.parse_args()
    r = recipes.load(args.recipe)
    s, grip = r.swing, r.grasp.width_mm / 1000.0
    predictor = load_predictor(args.run)
    start, end = s.feedback_window
    open_errors, best_errors = [], []
    with make_backend(r, "sim") as backend:
        for obj, target, seed in design_swings(r):
            up = swing_up(backend, r, obj, seed, target, predictor)
            aim = min(target + args.overshoot, 200.0)
            chosen = swing_up(backend, r, obj, seed, aim, predictor) if args.overshoot else up
            if up.outcome != "ok" or chosen.outcome != "ok":
                continue
            width = chosen.decision.width_mm
            best = abs(chosen.achieved_deg - target)
            tail = close_tail(width / 1000.0, grip, s.close_s, s.rate_hz)
            traj = swing.trajectory(s, width, grip, r.grasp.force_n)
            for at in range(start, end, 2):
                run_trial(backend, r, obj, seed, width, only={"tilt", "shake"})
                measured = backend.execute(traj, RetightenAt(at, tail))
                backend.reset()
                if measured.in_hand:
                    final = float(np.rad2deg(measured.object_angle[-1]))
                    best = min(best, abs(final - target))
            open_errors.append(abs(up.achieved_deg - target))
            best_errors.append(best)
    print(f"{len(open_errors)} swings on {len(design_objects(r))} training objects")
    print(f"open loop: {np.mean(open_errors):.1f} deg mean error")
    print(
        f"best single re-tightening (overshoot {args.overshoot:g} deg): "
        f"{np.mean(best_errors):.1f} deg ({np.mean(best_errors) / np.mean(open_errors):.2f}x)"
    )


if __name__ == "__main__":
    main()
