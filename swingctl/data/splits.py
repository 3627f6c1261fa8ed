"""The paper's two splits, and the validation set carved from their training part.

seen:   90/10 of every object's trials (165 test trials of 33 objects in the paper);
unseen: the recipe's `unseen_test_objects` are the test set, all other objects train.

Both splits, and the validation carve, are seeded by the recipe's seed only, so every variant
and every training seed sees the same trials in the same roles. Validation never touches the
test set: for `seen` it is a fraction of every object's training trials; for `unseen` it is
whole training objects, so that early stopping selects for generalisation to new objects.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from swingctl.common.errors import UserError
from swingctl.data.dataset import Dataset

SPLITS = ("seen", "unseen")


@dataclass(frozen=True)
class Split:
    name: str
    train: np.ndarray  # row indices into the dataset, sorted
    val: np.ndarray
    test: np.ndarray

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "train": len(self.train),
            "val": len(self.val),
            "test": len(self.test),
        }


def keyed_rng(seed: int, key: str) -> np.random.Generator:
    # Keyed by the object id, so that one object's split does not move when others are added.
    return np.random.default_rng([seed, zlib.crc32(key.encode())])


def _per_object_fraction(
    data: Dataset, rows: np.ndarray, fraction: float, seed: int, salt: str
) -> np.ndarray:
    """From every object among `rows`, a seeded `fraction` of its trials (at least one)."""
    picked = []
    objects = data["object_id"][rows]
    for obj in sorted(set(objects.tolist())):
        mine = rows[objects == obj]
        mine = mine[np.argsort(data["trial_id"][mine], kind="stable")]
        if len(mine) < 2:
            continue  # a lone trial stays where it is: it cannot be split
        k = min(len(mine) - 1, max(1, round(fraction * len(mine))))
        picked.append(keyed_rng(seed, salt + obj).permutation(mine)[:k])
    return np.sort(np.concatenate(picked)) if picked else np.zeros(0, dtype=np.int64)


def _splits_config(recipe: dict[str, Any]) -> tuple[int, float, list[str]]:
    try:
        s = recipe["splits"]
        return int(recipe["seed"]), float(s["seen_test_fraction"]), list(s["unseen_test_objects"])
    except (KeyError, TypeError, ValueError) as exc:
        raise UserError(f"the dataset's recipe has no usable [splits] ({exc!r})") from None


def make_split(data: Dataset, name: str, val_fraction: float) -> Split:
    """The `seen` or `unseen` split of `data`, with validation rows carved from training."""
    if name not in SPLITS:
        raise UserError(f"unknown split {name!r}; choose one of: {', '.join(SPLITS)}")
    seed, test_fraction, unseen = _splits_config(data.manifest.get("recipe", {}))
    every = np.arange(len(data))
    objects = data["object_id"]
    if name == "seen":
        test = _per_object_fraction(data, every, test_fraction, seed, "test:")
    else:
        present = set(objects.tolist())
        missing = sorted(set(unseen) - present)
        if missing:
            raise UserError(
                f"the unseen split names objects the dataset lacks: {', '.join(missing)}"
            )
        test = np.flatnonzero(np.isin(objects, unseen))
    train = np.setdiff1d(every, test)
    if len(test) == 0 or len(train) == 0:
        raise UserError(f"split {name!r} leaves {len(train)} training and {len(test)} test trials")
    val = _carve_val(data, train, name, val_fraction, seed)
    return Split(name, np.setdiff1d(train, val), val, test)


def _carve_val(
    data: Dataset, train: np.ndarray, name: str, fraction: float, seed: int
) -> np.ndarray:
    train_objects = sorted(set(data["object_id"][train].tolist()))
    if name == "unseen" and len(train_objects) >= 3:
        k = max(1, round(fraction * len(train_objects)))
        held = keyed_rng(seed, "val-objects").permutation(train_objects)[:k]
        return train[np.isin(data["object_id"][train], held)]
    val = _per_object_fraction(data, train, fraction, seed, "val:")
    if len(val) == 0:
        raise UserError("too few training trials to carve a validation set")
    return val
