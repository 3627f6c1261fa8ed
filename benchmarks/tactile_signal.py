"""How much of the object the tilt fields carry, from simple field moments.

    python benchmarks/tactile_signal.py runs/paper/dataset

Per moment of the fields (mean shear right/down, torsion about the grid centre) at 0° and
referenced to 0° at 20° and 45°: the ratio of its between-object to within-object variance.
Then a linear fit of the referenced moments (the tilt encoder's input) on every other object's
trials, scored on the left-out object: mass and centre of mass error as a share of their range
(the 0-1 scale of Table II). No learning, so it measures the signal, not a model.
"""

from __future__ import annotations

import argparse

import numpy as np

from stages.evaluate import field_moments, leave_one_object_out, tilt_moments
from swingctl.dataset import load


def variance_ratio(x: np.ndarray, objects: np.ndarray) -> float:
    groups = [x[objects == o] for o in np.unique(objects)]
    return float(np.var([g.mean() for g in groups]) / np.mean([g.var() for g in groups]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset")
    args = ap.parse_args()
    data = load(args.dataset, only_ok=True)
    tilt = data.tilt.astype(np.float64)
    objects = data["object_id"]
    upright, referenced = field_moments(tilt[:, 0]), tilt_moments(tilt)
    print(f"{len(data)} trials, {len(np.unique(objects))} objects")
    print("between/within-object variance of the field moments")
    names = [f"{a:>3s} {b}" for a in ("0", "20", "45") for b in ("right", "down", "torsion")]
    for name, x in zip(names, np.concatenate([upright, referenced], axis=1).T, strict=True):
        print(f"  {name:12s} {variance_ratio(x, objects):7.2f}")
    print("linear fit on the referenced moments, each object left out (0-1 error)")
    for prop in ("mass_kg", "com_m"):
        print(f"  {prop:12s} {leave_one_object_out(referenced, data[prop], objects):.3f}")


if __name__ == "__main__":
    main()
