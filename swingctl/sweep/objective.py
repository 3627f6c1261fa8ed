"""What a sweep trial is scored on: object-level cross-validation on the training objects.

The objects of the unseen split's test set (the dataset's and the recipe's
`splits.unseen_test_objects`) are dropped before anything else happens: their rows never
reach training, early stopping or scoring, so a sweep cannot tune on the test objects.
The remaining (training) objects are dealt into `folds` groups. For fold k the model trains on
the other groups, stops early on whole objects carved from them (as the unseen split does),
and is scored on the objects of group k, which it has never seen:

- model space: the mean absolute final-angle error (deg) over the held-out trials, each at its
  own recorded width (Table I's metric on objects new to the model);
- sampling (and both) space: the swing-selection error. For every held-out trial (one
  exploration of an object: its tilt and shake fields) and every target angle, the deploy rule
  under test (candidates, their sampling and range, closest/confident) picks a width from the
  model's predictions; the score is |oracle(object, width) - target|, where the oracle is the
  object's own angle-vs-width curve: a local-linear smooth of its trials' (width, final angle),
  bandwidth by leave-one-out error (as `swingctl.learn.metrics.noise_floor` does). This is what a
  swing would achieve on average without the robot, minus the repetition noise (about 6 deg)
  that no width choice can remove. A narrower width range pays when a target needs a width
  outside it, fewer candidates pay with a coarser choice.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from stages import deploy
from stages.train import Arrays, FitResult, TrainSettings, angle_model, embed, fit, to_tensors
from swingctl.common.errors import UserError
from swingctl.data.dataset import Dataset
from swingctl.data.splits import keyed_rng
from swingctl.learn.metrics import BANDWIDTHS, local_linear
from swingctl.learn.train import to_arrays

EpochCallback = Callable[[int, float, float], None]


@dataclass(frozen=True)
class Fold:
    index: int
    train: np.ndarray  # rows (of the CV subset) the model fits
    val: np.ndarray  # rows for early stopping: whole objects from the training folds
    held: np.ndarray  # rows scored: the fold's own objects
    held_objects: tuple[str, ...]


def excluded_objects(data: Dataset, recipe_unseen: list[str]) -> set[str]:
    """Every object named as an unseen test object by the dataset's recipe or the given one."""
    manifest = data.manifest.get("recipe", {}).get("splits", {}).get("unseen_test_objects", [])
    return set(manifest) | set(recipe_unseen)


def make_folds(objects: np.ndarray, k: int, val_fraction: float, seed: int) -> list[Fold]:
    """Object-level folds over the rows' `objects` (already free of test objects)."""
    names = sorted(set(objects.tolist()))
    if len(names) - -(-len(names) // k) < 2:  # what the largest fold leaves to train + validate
        raise UserError(
            f"{len(names)} training objects cannot make {k} cross-validation folds "
            "(each fold needs an object to hold out and the rest to train and validate)"
        )
    order = keyed_rng(seed, "sweep-folds").permutation(names).tolist()
    folds = []
    for i in range(k):
        held = sorted(order[i::k])
        rest = sorted(set(names) - set(held))
        n_val = min(len(rest) - 1, max(1, round(val_fraction * len(rest))))
        val = keyed_rng(seed, f"sweep-val-{i}").permutation(rest)[:n_val]
        folds.append(
            Fold(
                index=i,
                train=np.flatnonzero(np.isin(objects, sorted(set(rest) - set(val)))),
                val=np.flatnonzero(np.isin(objects, list(val))),
                held=np.flatnonzero(np.isin(objects, held)),
                held_objects=tuple(held),
            )
        )
    return folds


# --- the oracle: an object's own smoothed angle-vs-width curve ------------------------------


@dataclass(frozen=True)
class Oracle:
    """The mean final angle of one object as a function of the width (within its trials)."""

    widths: np.ndarray
    angles: np.ndarray
    bandwidth: float

    @classmethod
    def fit(cls, widths: np.ndarray, angles: np.ndarray) -> Oracle:
        w, y = np.asarray(widths, np.float64), np.asarray(angles, np.float64)
        span = float(np.ptp(w)) or 1.0
        if len(w) < 3:
            return cls(w, y, span)
        errs = [np.mean(np.abs(local_linear(w, y, f * span) - y)) for f in BANDWIDTHS]
        return cls(w, y, BANDWIDTHS[int(np.argmin(errs))] * span)

    def __call__(self, at: np.ndarray) -> np.ndarray:
        at = np.clip(np.asarray(at, np.float64), self.widths.min(), self.widths.max())
        return local_linear(self.widths, self.angles, self.bandwidth, at.reshape(-1))


# --- cross-validation -------------------------------------------------------------------------


class CrossValidation:
    """The CV subset of a dataset (test objects removed), its folds, and cached fits."""

    def __init__(
        self, data: Dataset, exclude: set[str], folds: int, val_fraction: float, seed: int
    ) -> None:
        keep = ~np.isin(data["object_id"], sorted(exclude))
        self.data = data.subset(keep)
        self.objects = self.data["object_id"]
        self.trial_ids = self.data["trial_id"]
        self.arrays: Arrays = to_arrays(self.data)
        self.folds = make_folds(self.objects, folds, val_fraction, seed)
        self._fits: dict[tuple[int, str, str], FitResult] = {}

    def fit(
        self,
        fold: Fold,
        variant: str,
        settings: TrainSettings,
        on_epoch: EpochCallback | None,
        keep: bool = False,
    ) -> FitResult:
        """The fold's model; with `keep` (sampling space: the model repeats) it is reused."""
        key = (fold.index, variant, json.dumps(settings.model_dump(mode="json"), sort_keys=True))
        if key in self._fits:
            return self._fits[key]
        a = self.arrays
        result = fit(variant, a.take(fold.train), a.take(fold.val), settings, on_epoch)
        if keep:
            self._fits[key] = result
        return result

    def angle_errors(self, fold: Fold, result: FitResult) -> np.ndarray:
        """|predicted - recorded| final angle (deg) of every held-out trial at its own width."""
        held = self.arrays.take(fold.held)
        pred = predict_grid(result, held, held.width_mm[:, None])[:, 0]
        return np.abs(pred - held.angle_deg)

    def selection_errors(
        self,
        fold: Fold,
        results: list[FitResult],
        settings: deploy.DeploySettings,
        swing_range_mm: tuple[float, float],
        targets_deg: list[float],
    ) -> np.ndarray:
        """|oracle(object, chosen width) - target| for every held-out trial and target."""
        held = self.arrays.take(fold.held)
        objects, tids = self.objects[fold.held], self.trial_ids[fold.held]
        widths = np.stack(
            [
                deploy.candidate_widths(
                    settings, swing_range_mm, np.random.default_rng([int(t), 7])
                )
                for t in tids
            ]
        )
        preds = np.stack([predict_grid(r, held, widths) for r in results])  # (M, n, K)
        mean = preds.mean(0)
        spread = preds.std(0) if len(results) > 1 else None
        oracles = {
            o: Oracle.fit(held.width_mm[objects == o], held.angle_deg[objects == o])
            for o in fold.held_objects
        }
        errors = []
        for i, obj in enumerate(objects):
            for target in targets_deg:
                d = deploy.choose(
                    widths[i], mean[i], target, settings, None if spread is None else spread[i]
                )
                errors.append(abs(float(oracles[obj](np.array([d.width_mm]))[0]) - target))
        return np.asarray(errors)


@torch.no_grad()
def predict_grid(result: FitResult, a: Arrays, widths_mm: np.ndarray) -> np.ndarray:
    """(n, K) predicted angles (deg): trial i of `a` at each of its K widths `widths_mm[i]`."""
    model, stats = angle_model(result.model), result.stats
    emb = torch.from_numpy(embed(model, to_tensors(a, stats, model.variant)))
    w = torch.from_numpy(((widths_mm - stats.width_mean) / stats.width_std).astype(np.float32))
    n, k = w.shape
    out = np.empty((n, k))
    chunk = max(1, 65536 // k)  # bounds the (rows x embedding) batch
    model.eval()
    for s in range(0, n, chunk):
        e, ww = emb[s : s + chunk], w[s : s + chunk]
        pred = model.predict(e.repeat_interleave(k, 0), ww.reshape(-1, 1))
        out[s : s + chunk] = pred.numpy().reshape(len(e), k)
    return out * stats.angle_std + stats.angle_mean
