"""Metrics of the paper's Tables I and II, the noise floor, and PCA of embeddings (numpy only)."""

from __future__ import annotations

import numpy as np

from stages.variants import PROPERTIES


def mae(pred: np.ndarray, true: np.ndarray) -> float:
    """Mean absolute error (degrees for angles)."""
    pred, true = np.asarray(pred, np.float64), np.asarray(true, np.float64)
    if pred.shape != true.shape or pred.size == 0:
        raise ValueError(f"mae needs two equal, non-empty shapes, got {pred.shape} {true.shape}")
    return float(np.mean(np.abs(pred - true)))


def random_angles(n: int, train_angles: np.ndarray, seed: int) -> np.ndarray:
    """The Random baseline: uniform over the range of final angles seen in training."""
    lo, hi = float(np.min(train_angles)), float(np.max(train_angles))
    return np.random.default_rng(seed).uniform(lo, hi, size=n)


def friction_accuracy(pred: np.ndarray, true: np.ndarray) -> float:
    return float(np.mean(np.asarray(pred) == np.asarray(true)))


def property_trial_errors(
    pred: np.ndarray, true: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> dict[str, np.ndarray]:
    """Each trial's absolute error of each property on the 0-1 scale given by `lo` and `hi`."""
    span = np.maximum(np.asarray(hi) - np.asarray(lo), 1e-12)
    err = np.abs(np.asarray(pred) - np.asarray(true)) / span
    return {name: err[:, i] for i, name in enumerate(PROPERTIES)}


def property_errors(
    pred: np.ndarray, true: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> dict[str, float]:
    """Mean absolute error of each property on the 0-1 scale given by `lo` and `hi`."""
    return {k: float(v.mean()) for k, v in property_trial_errors(pred, true, lo, hi).items()}


def random_properties(
    true: np.ndarray, lo: np.ndarray, hi: np.ndarray, n_classes: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """The Random row of Table II: uniform properties within [lo, hi], uniform friction class."""
    rng = np.random.default_rng(seed)
    props = rng.uniform(lo, hi, size=true.shape)
    return props, rng.integers(0, n_classes, size=len(true))


# Kernel widths tried per object, as fractions of its width range: narrow enough to follow a
# steep rise of the angle, wide enough to average the repetition noise away.
BANDWIDTHS = (0.02, 0.035, 0.05, 0.08, 0.12, 0.2, 0.35, 0.6, 1.0)


def local_linear(
    w: np.ndarray, y: np.ndarray, h: float, at: np.ndarray | None = None
) -> np.ndarray:
    """Local-linear (Gaussian kernel) estimate of y at `at`; with `at` None, leave-one-out
    at every w (trial i is left out of its own estimate)."""
    loo = at is None
    at = w if at is None else at
    d = w[None, :] - at[:, None]  # d[i, j] = w_j - at_i
    k = np.exp(-0.5 * (d / h) ** 2)
    if loo:
        np.fill_diagonal(k, 0.0)
    s0, s1, s2 = k.sum(1), (k * d).sum(1), (k * d * d).sum(1)
    t0, t1 = k @ y, (k * d) @ y
    det = s0 * s2 - s1 * s1
    safe = det > 1e-9 * np.maximum(s0 * s2, 1e-300)
    nw = np.divide(t0, s0, out=np.full_like(t0, y.mean()), where=s0 > 1e-300)
    return np.where(safe, (s2 * t0 - s1 * t1) / np.where(safe, det, 1.0), nw)


def object_curve_loo(w: np.ndarray, y: np.ndarray) -> np.ndarray:
    """LOO predictions of one object's angles from its other trials (bandwidth by LOO MAE)."""
    w, y = np.asarray(w, np.float64), np.asarray(y, np.float64)
    if len(w) < 2:
        raise ValueError("an object needs two trials for a leave-one-out curve")
    span = np.ptp(w)
    if span == 0:
        return (y.sum() - y) / (len(y) - 1)
    fits = [local_linear(w, y, f * span) for f in BANDWIDTHS]
    return min(fits, key=lambda p: float(np.mean(np.abs(p - y))))


def noise_floor(
    object_ids: np.ndarray,
    widths: np.ndarray,
    angles: np.ndarray,
    test: np.ndarray,
) -> tuple[float, np.ndarray]:
    """Error of an oracle that knows each object's mean final angle at every width.

    Per object, a local-linear smooth of angle on width, fitted to all the object's other
    trials (leave-one-out), so it never sees the repetition noise of the trial it predicts.
    Its one bandwidth is chosen per object by the same leave-one-out error over the object's
    trials (one parameter per ~50 trials: little optimism). Returns (MAE, oracle predictions)
    for the `test` rows (indices or a mask).
    """
    test = np.flatnonzero(test) if np.asarray(test).dtype == bool else np.asarray(test)
    oracle = np.empty(len(angles))
    for obj in set(np.asarray(object_ids)[test].tolist()):
        rows = np.flatnonzero(object_ids == obj)
        oracle[rows] = object_curve_loo(widths[rows], angles[rows])
    return mae(oracle[test], angles[test]), oracle[test]


def state_share(
    object_ids: np.ndarray, widths: np.ndarray, angles: np.ndarray, states: np.ndarray
) -> float:
    """How much of the trials' scatter about their object's mean curve per-trial state explains.

    The scatter is what the noise floor leaves; per-trial state (the grasp offset, the contact's
    friction: `states`, (N,) or (N, k)) is the only part of it that touch could see and the true
    properties (pp) cannot. Per object, a linear fit of the leave-one-out residuals on the
    states; returns the pooled R², adjusted for the fitted slopes (NaN without states)."""
    states = np.asarray(states, dtype=np.float64).reshape(len(angles), -1)
    ok = np.isfinite(states).all(1) & np.isfinite(angles)
    ids, w, y, x = object_ids[ok], widths[ok], angles[ok], states[ok]
    if len(y) < 3 or np.ptp(x, axis=0).min() == 0:
        return float("nan")
    unexplained = total = 0.0
    dof_total = dof_left = 0
    for obj in set(ids.tolist()):
        rows = np.flatnonzero(ids == obj)
        if len(rows) <= x.shape[1] + 2:
            continue
        resid = y[rows] - object_curve_loo(w[rows], y[rows])
        design = np.c_[np.ones(len(rows)), x[rows]]
        coef, *_ = np.linalg.lstsq(design, resid, rcond=None)
        unexplained += float(((resid - design @ coef) ** 2).sum())
        total += float(((resid - resid.mean()) ** 2).sum())
        dof_total += len(rows) - 1
        dof_left += len(rows) - design.shape[1]
    if total == 0 or dof_left <= 0:
        return float("nan")
    return float(1.0 - (unexplained / dof_left) / (total / dof_total))


def com_slopes(
    friction: np.ndarray, widths: np.ndarray, mass: np.ndarray, com: np.ndarray, angles: np.ndarray
) -> dict[str, float]:
    """Per handle material, the final angle's change (deg) per 10 mm of centre of mass at a
    fixed width and mass (least squares on a cubic in width, mass and com).

    Slopes of opposite sign mean the centre of mass acts on the angle only together with the
    friction: a model that cannot see the friction (tilt) averages its effect away."""
    out = {}
    for material in sorted(set(friction.tolist())):
        rows = (friction == material) & np.isfinite(angles)
        w = widths[rows] - widths[rows].mean()
        design = np.c_[np.ones(len(w)), w, w**2, w**3, mass[rows], com[rows] * 100.0]
        if len(w) <= design.shape[1] or np.ptp(com[rows]) == 0:
            continue
        coef, *_ = np.linalg.lstsq(design, angles[rows], rcond=None)
        out[material] = float(coef[-1])
    return out


def field_moments(fields: np.ndarray) -> np.ndarray:
    """(N, H, W, 2) -> (N, 3): mean right, mean down, torsion (counter-clockwise on the image)."""
    rows, cols = np.mgrid[0 : fields.shape[1], 0 : fields.shape[2]]
    r, c = rows - rows.mean(), cols - cols.mean()
    ux, uy = fields[..., 0], fields[..., 1]
    return np.stack([ux.mean((1, 2)), uy.mean((1, 2)), (c * uy - r * ux).mean((1, 2))], -1)


def tilt_moments(tilt: np.ndarray) -> np.ndarray:
    """(N, 3, H, W, 2) -> (N, 6): the moments of the 20 and 45 degree fields minus the upright
    one (the load the tilt adds), reduced to what a linear read needs."""
    tilt = np.asarray(tilt, np.float64)
    return np.concatenate([field_moments(tilt[:, k] - tilt[:, 0]) for k in (1, 2)], axis=1)


def leave_one_object_out(x: np.ndarray, y: np.ndarray, object_ids: np.ndarray) -> float:
    """Mean |error| of a linear fit of `y` on `x`, each object predicted from all the others,
    as a share of y's range (the 0-1 scale of Table II)."""
    design = np.c_[np.asarray(x, np.float64).reshape(len(y), -1), np.ones(len(y))]
    errors = []
    for obj in set(object_ids.tolist()):
        test = object_ids == obj
        coef, *_ = np.linalg.lstsq(design[~test], y[~test], rcond=None)
        errors.append(np.abs(design[test] @ coef - y[test]))
    return float(np.concatenate(errors).mean() / np.ptp(y))


def classify_leave_one_object_out(
    x: np.ndarray, labels: np.ndarray, object_ids: np.ndarray, components: int = 20
) -> float:
    """Accuracy of a linear classifier of `labels` from rows of `x`, each object predicted from
    all the others: ridge regression on one-hot labels over the training fold's first
    `components` principal axes (standardised), the largest score wins."""
    x = np.asarray(x, np.float64).reshape(len(labels), -1)
    classes, y = np.unique(labels, return_inverse=True)
    onehot = np.eye(len(classes))[y]
    hits = 0
    for obj in np.unique(object_ids):
        test = object_ids == obj
        mean = x[~test].mean(0)
        _, _, vt = np.linalg.svd(x[~test] - mean, full_matrices=False)
        axes = vt[:components].T
        train_scores = (x[~test] - mean) @ axes
        scale = train_scores.std(0) + 1e-12
        design = np.c_[train_scores / scale, np.ones(len(train_scores))]
        ridge = np.eye(design.shape[1]) * 1e-3 * len(design)
        coef = np.linalg.solve(design.T @ design + ridge, design.T @ onehot[~test])
        test_design = np.c_[((x[test] - mean) @ axes) / scale, np.ones(test.sum())]
        hits += int((np.argmax(test_design @ coef, 1) == y[test]).sum())
    return hits / len(labels)


def pca(x: np.ndarray, k: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Project rows of `x` on their first `k` principal axes: (scores (N, k), explained ratio)."""
    x = np.asarray(x, np.float64)
    centred = x - x.mean(0)
    _, s, vt = np.linalg.svd(centred, full_matrices=False)
    k = min(k, vt.shape[0])
    var = s**2
    ratio = var[:k] / var.sum() if var.sum() > 0 else np.zeros(k)
    return centred @ vt[:k].T, ratio
