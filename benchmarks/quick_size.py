"""Which size of the quick recipe resolves Table I's main comparisons: chosen on training objects.

    python benchmarks/quick_size.py runs/paper/dataset --trials 20 --set '{"epochs": 30}' \
        [--seeds 0,1] [--variants shake]

The paper dataset's unseen test objects are dropped first and never looked at. Its 27 training
objects replay the unseen protocol as `dev_split.py` does (six of them held out, two materials
x three (mass, position) pairs), each cut to its first `--trials` trials: the data a quick
recipe of that size would collect. Trains none, tilt, shake and combined at the given [train]
settings and prints, on the held-out objects, each variant's error and the comparisons the
report decides (touch against none, combined against each action) with their 95 % intervals
and verdicts (`swingctl/learn/intervals.py`: whole objects resampled, widened for few objects).
With several `--seeds` each variant is trained once per seed, as `reproduce` does with a
recipe's `training_seeds`: its error is their mean and every resample also draws the seed.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from dev_split import held_out

from stages.train import fit, predict_angles
from swingctl.learn import intervals as iv

VARIANTS = ("none", "tilt", "shake", "combined")
# (statistic, kind, a, b, line): the claim is that the statistic lies below the line
CLAIMS = (
    ("combined - none", "difference", "combined", "none", 0.0),
    ("combined / none", "ratio", "combined", "none", 0.5),
    ("tilt / none", "ratio", "tilt", "none", 0.75),
    ("combined - tilt", "difference", "combined", "tilt", 0.0),
    ("combined - shake", "difference", "combined", "shake", 0.0),
)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset")
    ap.add_argument("--trials", type=int, default=20, help="trials per object")
    ap.add_argument("--seeds", default="0", help="training seeds, comma-separated")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--set", default="{}", help="[train] overrides as JSON")
    args = ap.parse_args()
    h = held_out(args.dataset, json.loads(args.set), trials=args.trials)
    settings, split, arrays, test, truth = h.settings, h.split, h.arrays, h.test, h.truth
    seeds = [int(k) for k in args.seeds.split(",")]
    variants = args.variants.split(",")
    print(f"{args.trials} trials per object: {h.describe()}", flush=True)
    codes, n = iv.object_codes(h.objects[split.test])
    draws = iv.draw(n)
    points, samples = {}, {}
    for variant in variants:
        errors = []
        for seed in seeds:
            t0 = time.perf_counter()
            s = settings.model_copy(update={"seed": seed})
            run = fit(variant, arrays.take(split.train), arrays.take(split.val), s)
            errors.append(np.abs(predict_angles(run.model, run.stats, test) - truth))
            print(f"  {variant:9s} seed {seed}: {errors[-1].mean():6.2f} deg", end="")
            print(f" (best epoch {run.best_epoch}, {time.perf_counter() - t0:.0f} s)", flush=True)
        err = np.stack(errors)
        points[variant], samples[variant] = float(err.mean()), iv.resampled_means(err, codes, draws)
        interval = iv.interval(samples[variant], n, iv.ERROR)
        print(f"  {variant:9s} {points[variant]:6.2f} deg {iv.fmt_interval(interval)}", flush=True)
    for name, kind, a, b, line in CLAIMS:
        if a not in points or b not in points:
            continue
        est = iv.paired(kind, (points[a], points[b]), (samples[a], samples[b]), n)
        print(f"  {name:17s} {est.point:+7.2f} {iv.fmt_interval(est.interval, '{:+.2f}')}", end="")
        print(f" below {line:g}: {iv.verdict(est, line)}")


if __name__ == "__main__":
    main()
