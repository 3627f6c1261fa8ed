"""Model selection without the test objects: the unseen protocol replayed on training objects.

    python benchmarks/dev_split.py runs/paper/dataset --variants pp,combined --seeds 0,1,2
    python benchmarks/dev_split.py runs/paper/dataset --set '{"dropout": 0.3}'

The recipe's unseen test objects are dropped first and never looked at. Six training objects
(two materials x three (mass, position) pairs, as the unseen split picks its own) become the
held-out set; validation is carved from the rest by the recipe's own rule (whole objects).
Prints each seed's error, the seeds' ensemble, and the per-object mean error and bias, beside
the noise floor of the held-out objects. `--set` overrides `[train]` settings (JSON).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from stages.train import fit, predict_angles
from swingctl.data.splits import make_split
from swingctl.learn import metrics
from swingctl.learn.train import load_dataset, settings_for, to_arrays

HELD_OUT = (
    "tape-7.3g@160mm",
    "tape-14.5g@115mm",
    "tape-3.7g@160mm",
    "foam-7.3g@160mm",
    "foam-14.5g@115mm",
    "foam-3.7g@160mm",
)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset")
    ap.add_argument("--variants", default="pp,combined")
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--set", default="{}", help="[train] overrides as JSON")
    args = ap.parse_args()
    data = load_dataset(args.dataset)
    recipe = data.manifest["recipe"]
    data = data.subset(~np.isin(data["object_id"], recipe["splits"]["unseen_test_objects"]))
    data.manifest = {**data.manifest, "recipe": _held_out(recipe)}
    settings = settings_for(data).model_copy(update=json.loads(args.set))
    split = make_split(data, "unseen", settings.val_objects_fraction)
    arrays, objects = to_arrays(data), data["object_id"]
    test, truth = arrays.take(split.test), arrays.angle_deg[split.test]
    floor, _ = metrics.noise_floor(objects, arrays.width_mm, arrays.angle_deg, split.test)
    print(f"train {len(split.train)} val {len(split.val)} held out {len(split.test)}", end="")
    print(f" (noise floor {floor:.2f} deg)", flush=True)
    for variant in args.variants.split(","):
        preds = []
        for seed in map(int, args.seeds.split(",")):
            t0 = time.perf_counter()
            s = settings.model_copy(update={"seed": seed})
            run = fit(variant, arrays.take(split.train), arrays.take(split.val), s)
            preds.append(predict_angles(run.model, run.stats, test))
            print(
                f"  {variant:9s} seed {seed}: {metrics.mae(preds[-1], truth):6.2f} deg"
                f" (best epoch {run.best_epoch}, val loss {run.best_val_loss:.3f},"
                f" {time.perf_counter() - t0:.0f} s)",
                flush=True,
            )
        mean = np.mean(preds, axis=0)
        if len(preds) > 1:
            print(f"  {variant:9s} ensemble of {len(preds)}: {metrics.mae(mean, truth):6.2f} deg")
        ids = objects[split.test]
        for obj in HELD_OUT:
            err = (mean - truth)[ids == obj]
            print(f"    {obj:18s} error {np.abs(err).mean():6.1f}  bias {err.mean():+6.1f}")


def _held_out(recipe: dict) -> dict:
    return {**recipe, "splits": {**recipe["splits"], "unseen_test_objects": list(HELD_OUT)}}


if __name__ == "__main__":
    main()
