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

from swingctl.dataset import load


def moments(fields: np.ndarray) -> np.ndarray:
    """(N, H, W, 2) -> (N, 3): mean right, mean down, torsion (counter-clockwise on the image)."""
    rows, cols = np.mgrid[0 : fields.shape[1], 0 : fields.shape[2]]
    r, c = rows - rows.mean(), cols - cols.mean()
    ux, uy = fields[..., 0], fields[..., 1]
    return np.stack([ux.mean((1, 2)), uy.mean((1, 2)), (c * uy - r * ux).mean((1, 2))], -1)


def variance_ratio(x: np.ndarray, objects: np.ndarray) -> float:
    groups = [x[objects == o] for o in np.unique(objects)]
    return float(np.var([g.mean() for g in groups]) / np.mean([g.var() for g in groups]))


def leave_one_object_out(x: np.ndarray, y: np.ndarray, objects: np.ndarray) -> float:
    errors = []
    for o in np.unique(objects):
        test = objects == o
        design = np.c_[x, np.ones(len(x))]
        coef, *_ = np.linalg.lstsq(design[~test], y[~test], rcond=None)
        errors.append(np.abs(design[test] @ coef - y[test]))
    return float(np.concatenate(errors).mean() / np.ptp(y))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset")
    args = ap.parse_args()
    data = load(args.dataset, only_ok=True)
    tilt = data.tilt.astype(np.float64)
    objects = data["object_id"]
    upright = moments(tilt[:, 0])
    referenced = np.concatenate([moments(tilt[:, k] - tilt[:, 0]) for k in (1, 2)], axis=1)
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
