"""How much of the object the tilt fields carry, from simple field moments.

    python benchmarks/tactile_signal.py runs/paper/dataset [--all-objects]

Per moment of the fields (mean shear right/down, torsion about the grid centre) at 0° and
referenced to 0° at 20° and 45°: the ratio of its between-object to within-object variance.
Then a linear fit of the referenced moments (the gravity's load alone), and of the 0/20/45°
moments (what the tilt encoder reads), on every other object's trials, scored on the left-out
object: mass and centre of mass error as a share of their range (the 0-1 scale of Table II).
Then the handle material from the fields by a linear classifier
(20 principal components, each object left out in turn), from the referenced 20/45° fields
and from the absolute 0/20/45° ones (what the tilt encoder reads). No learning, so it measures
the signal, not a model. The recipe's unseen test objects are left out unless --all-objects:
physics is decided on the training objects alone.
"""

from __future__ import annotations

import argparse

import numpy as np

from swingctl.data.dataset import load
from swingctl.learn.metrics import (
    classify_leave_one_object_out,
    field_moments,
    leave_one_object_out,
    tilt_moments,
)


def variance_ratio(x: np.ndarray, objects: np.ndarray) -> float:
    groups = [x[objects == o] for o in np.unique(objects)]
    return float(np.var([g.mean() for g in groups]) / np.mean([g.var() for g in groups]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset")
    ap.add_argument("--all-objects", action="store_true", help="keep the unseen test objects")
    args = ap.parse_args()
    data = load(args.dataset, only_ok=True)
    if not args.all_objects:
        unseen = data.manifest["recipe"]["splits"]["unseen_test_objects"]
        data = data.subset(~np.isin(data["object_id"], unseen))
    tilt = data.tilt.astype(np.float64)
    objects = data["object_id"]
    upright, referenced = field_moments(tilt[:, 0]), tilt_moments(tilt)
    every = np.concatenate([upright, referenced], axis=1)
    print(f"{len(data)} trials, {len(np.unique(objects))} objects")
    print("between/within-object variance of the field moments")
    names = [f"{a:>3s} {b}" for a in ("0", "20", "45") for b in ("right", "down", "torsion")]
    for name, x in zip(names, every.T, strict=True):
        print(f"  {name:12s} {variance_ratio(x, objects):7.2f}")
    print("linear fit of the moments, each object left out (0-1 error): referenced, 0/20/45")
    for prop in ("mass_kg", "com_m"):
        errors = [leave_one_object_out(x, data[prop], objects) for x in (referenced, every)]
        print(f"  {prop:12s} {errors[0]:.3f}  {errors[1]:.3f}")
    print("material by a linear classifier, each object left out (accuracy)")
    material = data["friction"]
    for name, x in (("20/45 - 0", tilt[:, 1:] - tilt[:, :1]), ("0/20/45", tilt)):
        print(f"  {name:12s} {classify_leave_one_object_out(x, material, objects):.3f}")


if __name__ == "__main__":
    main()
