"""The drop model: P(the object leaves the hand | what was felt, width), beside the angle model.

The angle predictor learns from the trials that stayed in hand only, so nothing it knows says
that a width lets the object go. This model learns from every swung trial's outcome. It is a
ridge logistic regression, fitted by Newton's method: no seed, no kernel choice, the same bits
on every machine, and few enough parameters for the tens of drops a dataset holds.

Features (decided before any fit, from the mechanism): a grip lets go when the width passes
what the handle's friction and the swing's load allow, so the logit is a smooth function of
the width whose threshold moves with the object. The object enters as the first `COMPONENTS`
principal components of its physical embedding (the embedding's scale is arbitrary; four, as
the properties the paper's disentangle head reads from it: mass, centre of mass, moment of
inertia, friction), the width as its normalised value and its square, and their products:
  [z, w, w^2, w z],  z = PCA(embedding) scaled to unit variance,  w = normalised width.
`none` has no embedding (the width alone), `pp` its nominal properties.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

COMPONENTS = 4
RIDGE = 1.0  # a unit Gaussian prior on each coefficient of the standardised features
NEWTON_STEPS = 50


@dataclass(frozen=True)
class DropModel:
    """A fitted drop model, JSON-serialisable via `to_dict` (no pickle)."""

    mean: list[float]  # of the training embeddings
    components: list[list[float]]  # (k, E): principal axes
    scale: list[float]  # (k,): the scores' std
    feature_mean: list[float]
    feature_std: list[float]
    coef: list[float]
    bias: float
    trials: int
    drops: int

    def features(self, embedding: np.ndarray, width: np.ndarray) -> np.ndarray:
        """(N, F) standardised features of embeddings (N, E) (or one (E,)) at widths (N,)."""
        width = np.asarray(width, np.float64)
        emb = np.broadcast_to(np.asarray(embedding, np.float64), (len(width), len(self.mean)))
        z = _scores(emb, np.asarray(self.mean), np.asarray(self.components), self.scale)
        raw = _raw_features(z, width)
        return (raw - np.asarray(self.feature_mean)) / np.asarray(self.feature_std)

    def probability(self, embedding: np.ndarray, width: np.ndarray) -> np.ndarray:
        """P(drop) at each width (N,), for embeddings (N, E) or one embedding (E,)."""
        logit = self.features(embedding, width) @ np.asarray(self.coef) + self.bias
        return 1.0 / (1.0 + np.exp(-logit))

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> DropModel:
        return cls(**d)


def fit_drop(embedding: np.ndarray, width: np.ndarray, dropped: np.ndarray) -> DropModel:
    """Fit on trials: embeddings (N, E), normalised widths (N,), dropped (N,) bool."""
    embedding = np.asarray(embedding, np.float64).reshape(len(width), -1)
    dropped = np.asarray(dropped, np.float64)
    mean = embedding.mean(0) if embedding.shape[1] else np.zeros(0)
    centred = embedding - mean
    k = min(COMPONENTS, embedding.shape[1], max(0, len(width) - 1))
    if k:
        _, _, vt = np.linalg.svd(centred, full_matrices=False)
        components = vt[:k]
        scale = (centred @ components.T).std(0)
        scale = np.where(scale > 1e-12, scale, 1.0)
    else:
        components, scale = np.zeros((0, embedding.shape[1])), np.zeros(0)
    raw = _raw_features(_scores(embedding, mean, components, scale.tolist()), width)
    f_mean, f_std = raw.mean(0), raw.std(0)
    f_std = np.where(f_std > 1e-12, f_std, 1.0)
    x = (raw - f_mean) / f_std
    coef, bias = _ridge_logistic(x, dropped)
    return DropModel(
        mean=mean.tolist(),
        components=components.tolist(),
        scale=scale.tolist(),
        feature_mean=f_mean.tolist(),
        feature_std=f_std.tolist(),
        coef=coef.tolist(),
        bias=float(bias),
        trials=len(width),
        drops=int(dropped.sum()),
    )


def _scores(
    emb: np.ndarray, mean: np.ndarray, components: np.ndarray, scale: list[float]
) -> np.ndarray:
    """The embedding's principal-component scores, unit variance on the training trials."""
    if not len(scale):
        return np.zeros((len(emb), 0))
    return (emb - mean) @ components.reshape(len(scale), -1).T / np.asarray(scale)


def _raw_features(z: np.ndarray, w: np.ndarray) -> np.ndarray:
    w = w[:, None]
    return np.concatenate([z, w, w * w, w * z], axis=1)


def _ridge_logistic(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float]:
    """Newton's method on the penalised log-likelihood (the bias unpenalised), each step
    halved until the objective falls: with few drops the data are close to separable, where a
    full Newton step can overshoot without bound."""
    n, f = x.shape
    design = np.concatenate([x, np.ones((n, 1))], axis=1)
    beta = np.zeros(f + 1)
    rate = np.clip(y.mean(), 1e-3, 1 - 1e-3)
    beta[-1] = np.log(rate / (1 - rate))
    penalty = np.diag([RIDGE] * f + [0.0])

    def objective(b: np.ndarray) -> float:
        logit = design @ b
        return float(np.sum(np.logaddexp(0.0, logit) - y * logit) + 0.5 * b @ penalty @ b)

    current = objective(beta)
    for _ in range(NEWTON_STEPS):
        p = 1.0 / (1.0 + np.exp(-(design @ beta)))
        grad = design.T @ (p - y) + penalty @ beta
        hess = (design * (p * (1 - p))[:, None]).T @ design + penalty + 1e-9 * np.eye(f + 1)
        step = np.linalg.solve(hess, grad)
        for _ in range(40):  # backtracking: never a step that makes the fit worse
            trial = beta - step
            value = objective(trial)
            if value <= current:
                break
            step = step / 2
        else:
            break
        beta, done = trial, current - value < 1e-12 * max(1.0, abs(current))
        current = value
        if done:
            break
    return beta[:-1], float(beta[-1])


RELIABILITY_BINS = (0.0, 0.05, 0.1, 0.2, 0.5, 1.0)


def reliability(
    probability: np.ndarray, dropped: np.ndarray, edges: tuple[float, ...] = RELIABILITY_BINS
) -> list[dict[str, Any]]:
    """Per bin of predicted P(drop): trials, mean prediction, observed drop rate."""
    probability, dropped = np.asarray(probability), np.asarray(dropped, np.float64)
    rows = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        inside = (probability >= lo) & ((probability < hi) | (hi == edges[-1]))
        n = int(inside.sum())
        rows.append(
            {
                "bin": f"{lo:g}-{hi:g}",
                "trials": n,
                "predicted": float(probability[inside].mean()) if n else float("nan"),
                "observed": float(dropped[inside].mean()) if n else float("nan"),
            }
        )
    return rows
