"""LeRobot's feature statistics (`meta/stats.json`, the episodes' `stats/...` columns), computed
as LeRobot computes them, without importing LeRobot.

A port of the numeric part of `lerobot/datasets/compute_stats.py` (lerobot 0.4.4, Apache-2.0,
Copyright 2024 The HuggingFace Inc. team): per episode, each numeric feature's min, max, mean,
std, count and the 1/10/50/90/99 % quantiles, estimated from 5000-bin histograms
(`RunningQuantileStats`); over episodes, min of mins, max of maxes, the count-weighted mean,
the pooled std and count-weighted quantiles (`aggregate_stats`). String features get none.
The reductions follow LeRobot's, shapes included: a (T,) column gives (1,) stats, a (T, D)
one (D,), and a (T, ..., C) array feature is reduced over every axis but its last, giving (C,)
(the tactile field's (dx, dy)). `tests/test_lerobot_export.py` checks the result against
LeRobot's own functions where a LeRobot environment is installed.
"""

from __future__ import annotations

from typing import Any

import numpy as np

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{int(q * 100):02d}" for q in QUANTILES)
BINS = 5000

Stats = dict[str, np.ndarray]


def _running_stats(batch: np.ndarray) -> Stats:
    """`RunningQuantileStats.update` once, then `get_statistics` (one batch: one episode)."""
    batch = batch.reshape(-1, batch.shape[-1])
    n, length = batch.shape
    mean = np.mean(batch, axis=0)
    mean_sq = np.mean(batch**2, axis=0)
    lo, hi = np.min(batch, axis=0), np.max(batch, axis=0)
    # the running update of the mean, as LeRobot applies it (a no-op for one batch, kept for
    # the rounding)
    batch_mean, batch_mean_sq = np.mean(batch, axis=0), np.mean(batch**2, axis=0)
    mean += (batch_mean - mean) * (n / n)
    mean_sq += (batch_mean_sq - mean_sq) * (n / n)
    edges = [np.linspace(lo[i] - 1e-10, hi[i] + 1e-10, BINS + 1) for i in range(length)]
    # a bool feature is histogrammed as uint8, as numpy converts it for LeRobot (with a warning)
    values = batch.astype(np.uint8) if batch.dtype == np.bool_ else batch
    hists = [np.histogram(values[:, i], bins=edges[i])[0].astype(np.float64) for i in range(length)]
    variance = mean_sq - mean**2
    out: Stats = {
        "min": lo.copy(),
        "max": hi.copy(),
        "mean": mean.copy(),
        "std": np.sqrt(np.maximum(0, variance)),
        "count": np.array([n]),
    }
    for key, q in zip(QUANTILE_KEYS, QUANTILES, strict=True):
        out[key] = np.array([_quantile(h, e, q * n) for h, e in zip(hists, edges, strict=True)])
    return out


def _quantile(hist: np.ndarray, edges: np.ndarray, target: float) -> float:
    """`RunningQuantileStats._compute_single_quantile`: interpolated within its bin."""
    cumsum = np.cumsum(hist)
    idx = int(np.searchsorted(cumsum, target))
    if idx == 0:
        return float(edges[0])
    if idx >= len(cumsum):
        return float(edges[-1])
    before = cumsum[idx - 1]
    in_bin = cumsum[idx] - before
    if in_bin == 0:
        return float(edges[idx])
    return float(edges[idx] + (target - before) / in_bin * (edges[idx + 1] - edges[idx]))


def feature_stats(array: np.ndarray) -> Stats:
    """`get_feature_stats(array, axis=0, keepdims=array.ndim == 1)` of one episode's values."""
    keepdims = array.ndim == 1
    reshaped = array.reshape(-1, 1) if array.ndim == 1 else array
    count = array.shape[0]
    if reshaped.shape[0] < 2:  # LeRobot's _compute_basic_stats: quantiles are the mean
        stats: Stats = {
            "min": np.min(reshaped, axis=0),
            "max": np.max(reshaped, axis=0),
            "mean": np.mean(reshaped, axis=0),
            "std": np.std(reshaped, axis=0),
            "count": np.array([count]),
        }
        for key in QUANTILE_KEYS:
            stats[key] = stats["mean"].copy()
    else:
        stats = _running_stats(reshaped)
        stats["count"] = np.array([count])
    if keepdims:  # _reshape_for_vector_stats of a (T,) feature
        stats = {k: v if k == "count" else v.reshape(1) for k, v in stats.items()}
    return stats


def episode_stats(columns: dict[str, np.ndarray], features: dict[str, dict[str, Any]]) -> dict:
    """`compute_episode_stats` for the numeric features of one episode."""
    return {
        key: feature_stats(values)
        for key, values in columns.items()
        if features[key]["dtype"] not in ("string", "image", "video")
    }


def aggregate(stats_list: list[dict[str, Stats]]) -> dict[str, Stats]:
    """`aggregate_stats`: every episode's stats as the dataset's."""
    keys = sorted({k for s in stats_list for k in s})
    return {key: _aggregate_feature([s[key] for s in stats_list if key in s]) for key in keys}


def _aggregate_feature(stats: list[Stats]) -> Stats:
    means = np.stack([s["mean"] for s in stats])
    variances = np.stack([s["std"] ** 2 for s in stats])
    counts = np.stack([s["count"] for s in stats])
    total = counts.sum(axis=0)
    while counts.ndim < means.ndim:
        counts = np.expand_dims(counts, axis=-1)
    mean = (means * counts).sum(axis=0) / total
    variance = ((variances + (means - mean) ** 2) * counts).sum(axis=0) / total
    out: Stats = {
        "min": np.min(np.stack([s["min"] for s in stats]), axis=0),
        "max": np.max(np.stack([s["max"] for s in stats]), axis=0),
        "mean": mean,
        "std": np.sqrt(variance),
        "count": total,
    }
    for key in QUANTILE_KEYS:
        if all(key in s for s in stats):
            out[key] = (np.stack([s[key] for s in stats]) * counts).sum(axis=0) / total
    return out


def to_json(stats: dict[str, Stats]) -> dict[str, dict[str, Any]]:
    """LeRobot's `serialize_dict`: arrays as (nested) lists."""
    return {k: {s: np.asarray(v).tolist() for s, v in ft.items()} for k, ft in stats.items()}
