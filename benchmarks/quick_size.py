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
from dev_split import _held_out

from stages.train import fit, predict_angles
from swingctl.data.splits import make_split
from swingctl.learn import intervals as iv
from swingctl.learn import metrics
from swingctl.learn.train import load_dataset, settings_for, to_arrays

VARIANTS = ("none", "tilt", "shake", "combined")
# (statistic, kind, a, b, line): the claim is that the statistic lies below the line
CLAIMS = (
    ("combined - none", "difference", "combined", "none", 0.0),
    ("combined / none", "ratio", "combined", "none", 0.5),
    ("tilt / none", "ratio", "tilt", "none", 0.75),
    ("combined - tilt", "difference", "combined", "tilt", 0.0),
    ("combined - shake", "difference", "combined", "shake", 0.0),
)


def first_trials(object_ids: np.ndarray, trial_ids: np.ndarray, n: int) -> np.ndarray:
    """A mask of each object's first `n` trials (by trial id): what a smaller recipe collects."""
    keep = np.zeros(len(object_ids), bool)
    for obj in np.unique(object_ids):
        rows = np.flatnonzero(object_ids == obj)
        keep[rows[np.argsort(trial_ids[rows])[:n]]] = True
    return keep


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset")
    ap.add_argument("--trials", type=int, default=20, help="trials per object")
    ap.add_argument("--seeds", default="0", help="training seeds, comma-separated")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--set", default="{}", help="[train] overrides as JSON")
    args = ap.parse_args()
    data = load_dataset(args.dataset)
    recipe = data.manifest["recipe"]
    data = data.subset(~np.isin(data["object_id"], recipe["splits"]["unseen_test_objects"]))
    data = data.subset(first_trials(data["object_id"], data["trial_id"], args.trials))
    data.manifest = {**data.manifest, "recipe": _held_out(recipe)}
    settings = settings_for(data).model_copy(update=json.loads(args.set))
    seeds = [int(k) for k in args.seeds.split(",")]
    variants = args.variants.split(",")
    split = make_split(data, "unseen", settings.val_objects_fraction)
    arrays, objects = to_arrays(data), data["object_id"]
    test, truth = arrays.take(split.test), arrays.angle_deg[split.test]
    floor, _ = metrics.noise_floor(objects, arrays.width_mm, arrays.angle_deg, split.test)
    print(f"{args.trials} trials per object: train {len(split.train)} val {len(split.val)}", end="")
    print(f" held out {len(split.test)} (noise floor {floor:.2f} deg)", flush=True)
    codes, n = iv.object_codes(objects[split.test])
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
