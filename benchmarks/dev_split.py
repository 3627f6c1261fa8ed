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
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from stages.train import Arrays, TrainSettings, fit, predict_angles
from swingctl.data.splits import Split, make_split
from swingctl.learn import metrics
from swingctl.learn.train import load_dataset, settings_for, to_arrays

# three (mass, position) pairs, none of them the unseen split's, in two materials
PAIRS = ("7.3g@160mm", "14.5g@115mm", "3.7g@160mm")
HELD_OUT = tuple(f"{material}-{pair}" for material in ("tape", "foam") for pair in PAIRS)


@dataclass(frozen=True)
class HeldOut:
    """The unseen protocol on training objects: its split, the held-out trials and their
    truth, and the held-out objects' noise floor."""

    settings: TrainSettings
    held: tuple[str, ...]
    split: Split
    arrays: Arrays
    objects: np.ndarray
    test: Arrays
    truth: np.ndarray
    floor: float

    def describe(self) -> str:
        s = self.split
        return (
            f"train {len(s.train)} val {len(s.val)} held out {len(s.test)}"
            f" (noise floor {self.floor:.2f} deg)"
        )


def held_out(
    dataset: str, overrides: dict, trials: int | None = None, held: Iterable[str] = HELD_OUT
) -> HeldOut:
    """The dataset without its unseen test objects (never read), `held` held out instead;
    each object cut to its first `trials` trials when given (what a smaller recipe collects)."""
    data = load_dataset(dataset)
    recipe = data.manifest["recipe"]
    drop, held = recipe["splits"]["unseen_test_objects"], tuple(held)
    unknown = sorted(set(held) - set(data["object_id"]) | set(held) & set(drop))
    if unknown:
        raise SystemExit(f"not objects of this dataset that may be held out: {unknown}")
    data = data.subset(~np.isin(data["object_id"], drop))
    if trials is not None:
        data = data.subset(first_trials(data["object_id"], data["trial_id"], trials))
    splits = {**recipe["splits"], "unseen_test_objects": list(held)}
    data.manifest = {**data.manifest, "recipe": {**recipe, "splits": splits}}
    settings = settings_for(data).model_copy(update=overrides)
    split = make_split(data, "unseen", settings.val_objects_fraction)
    arrays, objects = to_arrays(data), data["object_id"]
    floor, _ = metrics.noise_floor(objects, arrays.width_mm, arrays.angle_deg, split.test)
    test, truth = arrays.take(split.test), arrays.angle_deg[split.test]
    return HeldOut(settings, held, split, arrays, objects, test, truth, float(floor))


def first_trials(object_ids: np.ndarray, trial_ids: np.ndarray, n: int) -> np.ndarray:
    """A mask of each object's first `n` trials (by trial id)."""
    keep = np.zeros(len(object_ids), bool)
    for obj in np.unique(object_ids):
        rows = np.flatnonzero(object_ids == obj)
        keep[rows[np.argsort(trial_ids[rows])[:n]]] = True
    return keep


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset")
    ap.add_argument("--variants", default="pp,combined")
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--set", default="{}", help="[train] overrides as JSON")
    args = ap.parse_args()
    h = held_out(args.dataset, json.loads(args.set))
    settings, split, arrays, objects, test, truth = (
        h.settings, h.split, h.arrays, h.objects, h.test, h.truth,
    )  # fmt: skip
    print(h.describe(), flush=True)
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
        for obj in h.held:
            err = (mean - truth)[ids == obj]
            print(f"    {obj:18s} error {np.abs(err).mean():6.1f}  bias {err.mean():+6.1f}")


if __name__ == "__main__":
    main()
