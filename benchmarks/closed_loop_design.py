"""The closed loop against the open loop on training objects: where the loop's design and
settings are decided, with the unseen test objects left out.

    python benchmarks/closed_loop_design.py recipes/paper.toml RUNS/combined-unseen \\
        [--latency 0,10,50] [--set noise_deg=0 --set max_stop_std_deg=10]

Every third training object, the targets 45/90/135/180 deg, one swing each with the seeds of
Table III; per latency, the open-loop and the closed-loop swing of the same trial. `--set`
overrides a key of the recipe's `[swing.feedback]`. Prints the mean error per target and how
many swings the loop made better or worse (by more than 0.5 deg) than the open loop.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from stages.deploy import SwingUp
from stages.feedback import MAX_LATENCY_MS
from swingctl.config import recipe as recipes
from swingctl.deploy.latency import WORSE_BY_DEG, parse_list, with_sensor
from swingctl.deploy.swing_up import design_objects, design_swings, load_predictor, swing_up
from swingctl.rig.factory import make_backend


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("recipe")
    ap.add_argument("run", type=Path)
    ap.add_argument("--latency", default="0", help="ms, comma-separated")
    ap.add_argument("--set", action="append", default=[], help="[swing.feedback] key=value")
    ap.add_argument("--swings", action="store_true", help="print every swing")
    args = ap.parse_args()
    r = recipes.load(args.recipe)
    if r.swing.feedback is None:
        raise SystemExit("the recipe has no [swing.feedback]")
    overrides = dict(kv.split("=", 1) for kv in args.set)
    latencies = parse_list(args.latency, "--latency", 0.0, MAX_LATENCY_MS)
    loops = {lat: with_sensor(r, **overrides, latency_ms=lat) for lat in latencies}
    predictor = load_predictor(args.run)
    # per latency, per target: (open-loop error, closed-loop error) of each trial
    pairs: dict[float, dict[float, list[tuple[float, float]]]] = {lat: {} for lat in latencies}
    with make_backend(r, "sim") as backend:
        for obj, target, seed in design_swings(r):
            open_up = swing_up(backend, r, obj, seed, target, predictor)  # latency-free
            for lat, rc in loops.items():
                closed = swing_up(backend, rc, obj, seed, target, predictor, closed_loop=True)
                if args.swings:
                    print_swing(obj.object_id, target, lat, open_up, closed)
                if open_up.outcome == closed.outcome == "ok":
                    pair = (open_up.error_deg, closed.error_deg)
                    pairs[lat].setdefault(target, []).append(pair)
    for lat, per_target in pairs.items():
        open_e, closed_e = np.array([p for v in per_target.values() for p in v]).T
        diff = closed_e - open_e
        targets = "  ".join(
            f"{t:g}: {np.mean(v, axis=0)[0]:.1f} -> {np.mean(v, axis=0)[1]:.1f}"
            for t, v in per_target.items()
        )
        print(
            f"latency {lat:g} ms, {len(diff)} swings on {len(design_objects(r))} training objects:"
            f" open {open_e.mean():.2f} deg, closed {closed_e.mean():.2f} deg"
            f" ({closed_e.mean() / open_e.mean():.2f}x); better {(diff < -WORSE_BY_DEG).sum()},"
            f" worse {(diff > WORSE_BY_DEG).sum()}\n  per target (open -> closed): {targets}",
            flush=True,
        )


def print_swing(
    object_id: str, target: float, latency: float, open_up: SwingUp, closed: SwingUp
) -> None:
    log = closed.record.feedback if closed.record is not None else None
    acted = "left to the open loop"
    if log is not None and log.fired_s is not None:
        peak = np.rad2deg(max(log.angle_rad))
        acted = f"{log.reason} at {log.fired_s:.3f} s, estimated peak {peak:.1f}"
    print(
        f"  {latency:g} ms, {object_id} {target:g}: width {open_up.decision.width_mm:.2f} mm, open"
        f" {open_up.achieved_deg:.1f}, closed {closed.achieved_deg:.1f} ({acted})"
    )


if __name__ == "__main__":
    main()
