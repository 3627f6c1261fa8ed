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
from swingctl import recipe as recipes
from swingctl.backend_factory import make_backend
from swingctl.deployment import TARGETS_DEG, deploy_seed, load_predictor, swing_up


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
    unseen = set(r.splits.unseen_test_objects)
    objects = [o for o in r.object_specs() if o.object_id not in unseen][::3]
    predictor = load_predictor(args.run)
    with make_backend(r, "sim") as backend:
        for latency in (float(x) for x in args.latency.split(",")):
            fb = r.swing.feedback.model_validate(
                r.swing.feedback.model_dump() | overrides | {"latency_ms": latency}
            )
            rc = r.model_copy(update={"swing": r.swing.model_copy(update={"feedback": fb})})
            errors: dict[str, dict[float, list[float]]] = {"open": {}, "closed": {}}
            k = 0
            for obj in objects:
                for target in TARGETS_DEG:
                    seed = deploy_seed(r, k)
                    k += 1
                    ups = {
                        loop: swing_up(
                            backend, rc, obj, seed, target, predictor, closed_loop=loop == "closed"
                        )
                        for loop in errors
                    }
                    if args.swings:
                        print_swing(obj.object_id, target, ups["open"], ups["closed"])
                    if all(up.outcome == "ok" for up in ups.values()):
                        for loop, up in ups.items():
                            errors[loop].setdefault(target, []).append(up.error_deg)
            open_e, closed_e = (np.concatenate(list(errors[x].values())) for x in errors)
            diff = closed_e - open_e
            per_target = "  ".join(
                f"{t:g}: {np.mean(errors['open'][t]):.1f} -> {np.mean(errors['closed'][t]):.1f}"
                for t in errors["open"]
            )
            print(
                f"latency {latency:g} ms, {len(diff)} swings on {len(objects)} training objects:"
                f" open {open_e.mean():.2f} deg, closed {closed_e.mean():.2f} deg"
                f" ({closed_e.mean() / open_e.mean():.2f}x); better {(diff < -0.5).sum()},"
                f" worse {(diff > 0.5).sum()}\n  per target (open -> closed): {per_target}",
                flush=True,
            )


def print_swing(object_id: str, target: float, open_up: SwingUp, closed: SwingUp) -> None:
    log = closed.record.feedback if closed.record is not None else None
    acted = "left to the open loop"
    if log is not None and log.fired_s is not None:
        peak = np.rad2deg(max(log.angle_rad))
        acted = f"{log.reason} at {log.fired_s:.3f} s, estimated peak {peak:.1f}"
    print(
        f"  {object_id} {target:g}: width {open_up.decision.width_mm:.2f} mm, open"
        f" {open_up.achieved_deg:.1f}, closed {closed.achieved_deg:.1f} ({acted})"
    )


if __name__ == "__main__":
    main()
