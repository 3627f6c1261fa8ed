"""What the nominal properties cannot know, and how much of it touch can: before any learning.

    python benchmarks/specimen_signal.py DATASET [IDEAL_DATASET]

On the recipe's training objects only (its unseen test objects are dropped first), each object
left out in turn:
(a) the nominal-properties ceiling: the final angle fitted on what pp is given (the material,
    the nominal mass, centre of mass and moment of inertia) and the width, by least squares on
    a cubic in the width per material whose coefficients are linear in the three properties;
    beside the repeat-noise floor (each object's own curve, `swingctl.learn.metrics.noise_floor`);
(b) how much of that fit's residual the tilt and the shake fields explain linearly: ridge on
    the first principal components of the 0/20/45 degree fields and of the shake's mean and
    standard deviation over its frames, each also times the fitted curve's slope in the width
    (a thicker handle acts as a narrower width: its effect is the slope times the shift);
(c) for comparison, the same residual against the specimen's actual deviations from its
    drawing (the dataset's actual_* columns), the same way: how much of it is the specimen.
Given a second dataset, collected from the same recipe with `[sim] specimens = false` (the same
trials, widths and noise draws on the ideal objects), it also prints (a)-(b) for it and the
specimens' effect trial by trial: each training object's mean shift of the final angle, and
how it goes with the specimen's extra thickness and friction. No learning: it measures the
signal, not a model.
"""

from __future__ import annotations

import argparse

import numpy as np

from swingctl.data.dataset import Dataset, load
from swingctl.learn.metrics import noise_floor

COMPONENTS = 5  # principal components per field block: 26 objects to fit across
RIDGE = 1e-3  # relative to the design's mean squared column: a guard, not a tuning knob


SLOPE_STEP_MM = 0.1


def _ridge(design: np.ndarray, y: np.ndarray, train: np.ndarray) -> np.ndarray:
    x = design[train]
    lam = RIDGE * np.mean(x**2) * len(x)
    return np.linalg.solve(x.T @ x + lam * np.eye(x.shape[1]), x.T @ y[train])


def _standard(x: np.ndarray) -> np.ndarray:
    return (x - x.mean(0)) / np.maximum(x.std(0), 1e-12)


def nominal_design(data: Dataset, shift_mm: float = 0.0) -> np.ndarray:
    """Per material, a cubic in the width whose four coefficients are linear in the nominal
    mass, centre of mass and moment of inertia (what pp is given)."""
    w = data["width_mm"] + shift_mm - data["width_mm"].mean()
    cubic = np.stack([w**0, w, w**2, w**3], 1)
    props = _standard(np.stack([data["mass_kg"], data["com_m"], data["moi_kgm2"]], 1))
    props = np.c_[np.ones(len(w)), props]
    terms = (cubic[:, :, None] * props[:, None, :]).reshape(len(w), -1)
    blocks = [terms * (data["friction"] == m)[:, None] for m in np.unique(data["friction"])]
    return np.concatenate(blocks, 1)


def _pcs(x: np.ndarray, train: np.ndarray) -> np.ndarray:
    """`x` on the first principal axes of its training rows, standardised."""
    x = x.reshape(len(x), -1).astype(np.float64)
    mean = x[train].mean(0)
    _, _, vt = np.linalg.svd(x[train] - mean, full_matrices=False)
    return _standard((x - mean) @ vt[:COMPONENTS].T)


def nominal_fit(data: Dataset, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The nominal fit's prediction of each object from the others, and its slope in the width
    (deg/mm) at each trial."""
    design = nominal_design(data)
    shifted = nominal_design(data, SLOPE_STEP_MM)
    objects = data["object_id"]
    pred, slope = np.empty(len(y)), np.empty(len(y))
    for obj in np.unique(objects):
        test = objects == obj
        coef = _ridge(design, y, ~test)
        pred[test] = design[test] @ coef
        slope[test] = (shifted[test] @ coef - pred[test]) / SLOPE_STEP_MM
    return pred, slope


def _with_slope(x: np.ndarray, slope: np.ndarray) -> np.ndarray:
    """Each feature as an offset and as a width shift (times the curve's slope)."""
    s = (slope / np.std(slope))[:, None]
    return np.c_[np.ones(len(x)), s, x, x * s]


def touch_design(data: Dataset, train: np.ndarray, slope: np.ndarray) -> np.ndarray:
    """The tilt's three fields and the shake's mean and spread, each on its principal axes."""
    tilt = _pcs(data.tilt, train)
    shake = _pcs(np.concatenate([data.shake.mean(1), data.shake.std(1)], -1), train)
    return _with_slope(np.c_[tilt, shake], slope)


def actual_design(data: Dataset, slope: np.ndarray) -> np.ndarray:
    """The specimen's deviations from its drawing (actual minus nominal)."""
    dev = np.stack(
        [
            data["actual_mu"] / data["mu"] - 1,
            data["actual_handle_thickness_m"] - 0.010,
            data["actual_com_m"] - data["com_m"],
            data["actual_mass_kg"] - data["mass_kg"],
        ],
        1,
    )
    return _with_slope(_standard(dev), slope)


def leave_object_out(data: Dataset, y: np.ndarray, design_of) -> np.ndarray:
    """Each object's rows predicted from a ridge fit on every other object's."""
    objects = data["object_id"]
    pred = np.empty(len(y))
    for obj in np.unique(objects):
        test = objects == obj
        design = design_of(~test)
        pred[test] = design[test] @ _ridge(design, y, ~test)
    return pred


def explained(residual: np.ndarray, pred: np.ndarray) -> tuple[float, float]:
    """(share of the residual's variance explained out of sample, MAE left)."""
    left = residual - pred
    return 1 - float(np.var(left) / np.var(residual)), float(np.abs(left).mean())


def measure(path: str) -> None:
    data = training_trials(path)
    data = data.subset(data["outcome"] == "ok")
    y = data["final_angle_deg"]
    objects = data["object_id"]
    specimens = data.manifest["recipe"].get("sim", {}).get("specimens", False)
    floor, _ = noise_floor(objects, data["width_mm"], y, np.arange(len(y)))
    nominal, slope = nominal_fit(data, y)
    residual = y - nominal
    print(f"{path}: {len(y)} trials, {len(np.unique(objects))} training objects, ", end="")
    print(f"specimens {'on' if specimens else 'off'}")
    print(f"  (a) noise floor {floor:.2f} deg; nominal ceiling (object left out) ", end="")
    print(f"{np.abs(residual).mean():.2f} deg, rms {np.sqrt(np.mean(residual**2)):.2f}")
    touch = leave_object_out(data, residual, lambda t: touch_design(data, t, slope))
    share, left = explained(residual, touch)
    print(f"  (b) tilt + shake fields explain {share:.1%} of its residual's variance", end="")
    print(f" (left {left:.2f} deg)")
    if specimens:
        a = actual_design(data, slope)
        share, left = explained(residual, leave_object_out(data, residual, lambda _: a))
        print(f"  the specimen's actual deviations explain {share:.1%} (left {left:.2f} deg)")
    by_object = [np.abs(residual[objects == o]).mean() for o in np.unique(objects)]
    print(f"  per-object ceiling error: median {np.median(by_object):.1f}", end="")
    print(f", max {np.max(by_object):.1f} deg")


def training_trials(path: str) -> Dataset:
    data = load(path)
    unseen = data.manifest["recipe"]["splits"]["unseen_test_objects"]
    return data.subset(~np.isin(data["object_id"], unseen))


def paired(path: str, ideal_path: str) -> None:
    """The specimens' effect: the same trials on the specimens and on the ideal objects."""
    real, ideal = training_trials(path), training_trials(ideal_path)
    if len(real) != len(ideal) or not (real["trial_id"] == ideal["trial_id"]).all():
        raise SystemExit("the two datasets do not hold the same trials")
    both = (real["outcome"] == "ok") & (ideal["outcome"] == "ok")
    real, ideal = real.subset(both), ideal.subset(both)
    shift = real["final_angle_deg"] - ideal["final_angle_deg"]
    objects = real["object_id"]
    rows = []
    for obj in np.unique(objects):
        m = np.flatnonzero(objects == obj)
        extra_mm = (real["actual_handle_thickness_m"][m[0]] - 0.010) * 1000
        rows.append((shift[m].mean(), extra_mm, real["actual_mu"][m[0]] / real["mu"][m[0]] - 1))
    means, extra, dmu = np.array(rows).T
    print(f"specimens against the ideal objects, {both.sum()} trials in hand on both:")
    print(f"  per trial |shift| {np.abs(shift).mean():.2f} deg; per object mean shift ", end="")
    print(f"sd {means.std():.2f} deg (range {means.min():+.1f} to {means.max():+.1f})")
    r_thick, r_mu = np.corrcoef(means, extra)[0, 1], np.corrcoef(means, dmu)[0, 1]
    print(f"  the object's shift correlates {r_thick:+.2f} with its extra thickness", end="")
    print(f", {r_mu:+.2f} with its friction's deviation")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset", help="collected with specimens")
    ap.add_argument("ideal", nargs="?", help="the same recipe with [sim] specimens = false")
    args = ap.parse_args()
    measure(args.dataset)
    if args.ideal:
        measure(args.ideal)
        paired(args.dataset, args.ideal)


if __name__ == "__main__":
    main()
