"""95 % intervals by bootstrap over the test objects (and training seeds), and the verdict a
claim draws from one.

What varies between two runs of the experiment is mostly which objects are held out and how
training fell, not the trials' noise: the trials of one object share its physics, so they are
resampled together (a resample draws whole objects, with replacement), and where several
training seeds exist each resample also draws them (see below). Every variant of one
split uses the same draws, so the difference of two variants is paired, object for object.

With few objects a percentile bootstrap is too narrow: it treats the objects' spread as known
(its variance is (n - 1) / n of the sample's), and it cannot reach beyond the objects it has,
so two objects that agree would "decide" a claim. The interval is therefore the bootstrap's
2.5-97.5 % percentiles widened about their median by sqrt(n / (n - 1)) t(n - 1) / z, as
Student's t widens a normal interval: for many objects the plain percentile interval, for two
objects nine times wider (the correction behind Hesterberg's expanded percentile interval,
"What teachers should know about the bootstrap", The American Statistician 69(4), 2015,
applied as a scale so that it is not capped by the resamples' range).

A learned variant's cell is its ensemble: the mean of its training seeds' predictions, scored
(`resampled_ensemble_means`); each resample also draws the seeds with replacement, so the
interval carries what other seeds would have read. A ratio's interval is taken on its
logarithm (a ratio of two errors is positive and skewed) and so is never widened below zero.
At another level than 95 % (Holm's step-down over a family of claims, `swingctl.learn.family`)
the same percentile half-widths are scaled by Student's t at that level, smooth where the
bootstrap's own far tails would rest on a handful of resamples; `p_value` inverts that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

LEVEL = 0.95  # the bootstrap's percentiles are taken at this level; others scale them
RESAMPLES = 2000
SEED = 2020  # fixed: the same data give the same intervals
MIN_OBJECTS = 2  # one object has no spread to resample
MAX_SEEDS = 16  # a recipe's training_seeds limit: each resample draws this many seed picks

HOLDS, FAILS, UNRESOLVED, NOT_TESTED = "holds", "fails", "unresolved at this size", "not tested"
EQUIVALENT = "equivalent"  # within a claim's margin of its line: neither better nor worse
Kind = Literal["ratio", "difference"]

_Z975 = 1.959964


@dataclass(frozen=True)
class Draws:
    """Which objects every resample takes, (B, n) indices, and (B, MAX_SEEDS) uniform
    numbers per resample that pick its training seeds among however many a variant has (the
    same picks for every variant: paired)."""

    objects: np.ndarray
    seed_pick: np.ndarray

    @property
    def n_objects(self) -> int:
        return int(self.objects.shape[1])


@dataclass(frozen=True)
class Estimate:
    """A point value and its 95 % interval (None: too few objects to have one)."""

    point: float
    interval: tuple[float, float] | None

    def as_dict(self) -> dict[str, float | list[float] | None]:
        return {
            "point": self.point,
            "interval": None if self.interval is None else [*self.interval],
        }


def draw(n_objects: int, *, stream: int = 0, resamples: int = RESAMPLES, seed: int = SEED) -> Draws:
    """The resamples of one set of test objects; `stream` keeps two sets (two splits)
    independent of each other while each stays fixed."""
    rng = np.random.default_rng([seed, stream])
    objects = rng.integers(0, max(n_objects, 1), size=(resamples, n_objects))
    return Draws(objects=objects, seed_pick=rng.random((resamples, MAX_SEEDS)))


def object_codes(object_ids: np.ndarray) -> tuple[np.ndarray, int]:
    """Each trial's object as an index into the sorted distinct objects, and how many."""
    names, codes = np.unique(np.asarray(object_ids).astype(str), return_inverse=True)
    return codes.reshape(-1), len(names)


def resampled_means(
    values: np.ndarray, codes: np.ndarray, draws: Draws, weights: np.ndarray | None = None
) -> np.ndarray:
    """(B,) the trial-weighted mean of `values` over each resample's objects.

    `values`: (N,) per trial, or (K, N) with one row per training seed: each resample reads
    the row its first `seed_pick` falls on. `weights` (N,): which trials count (1/0; default
    all), so a mean over the swings that stayed in hand is resampled with the same objects. A
    resample whose objects hold no counted trial is NaN."""
    rows = np.atleast_2d(np.asarray(values, np.float64))
    w = np.ones(rows.shape[1]) if weights is None else np.asarray(weights, np.float64)
    n = draws.n_objects
    # a trial that does not count adds 0, even where its value is NaN (a dropped swing's)
    sums = np.stack(
        [np.bincount(codes, weights=np.where(w > 0, row * w, 0.0), minlength=n) for row in rows]
    )
    counts = np.bincount(codes, weights=w, minlength=n)
    seed = _seed_picks(draws, len(rows))[:, 0]
    total = sums[seed[:, None], draws.objects].sum(1)
    count = counts[draws.objects].sum(1)
    return np.divide(total, count, out=np.full(len(total), np.nan), where=count > 0)


def _seed_picks(draws: Draws, k: int) -> np.ndarray:
    """(B, k) seed indices in 0..k-1, drawn with replacement."""
    if k > draws.seed_pick.shape[1]:
        raise ValueError(f"{k} training seeds: at most {draws.seed_pick.shape[1]}")
    return np.minimum((draws.seed_pick[:, :k] * k).astype(np.int64), k - 1)


def ensemble_errors(predictions: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(N,) |the mean of the seeds' predictions - the truth|: a learned variant's errors."""
    return np.abs(np.atleast_2d(np.asarray(predictions, np.float64)).mean(0) - truth)


def resampled_ensemble_means(
    predictions: np.ndarray, truth: np.ndarray, codes: np.ndarray, draws: Draws
) -> np.ndarray:
    """(B,) the mean error of the seeds' ensemble over each resample's objects, where each
    resample also draws the K seeds with replacement (K rows of `predictions`, (K, N)) and
    scores the mean of their predictions: the ensemble another set of seeds would have been."""
    preds = np.atleast_2d(np.asarray(predictions, np.float64))
    n = draws.n_objects
    picks = np.sort(_seed_picks(draws, len(preds)), axis=1)  # a multiset: order does not matter
    sets, which = np.unique(picks, axis=0, return_inverse=True)
    sums = np.stack(
        [np.bincount(codes, weights=ensemble_errors(preds[m], truth), minlength=n) for m in sets]
    )
    counts = np.bincount(codes, minlength=n).astype(np.float64)
    total = sums[which.reshape(-1)[:, None], draws.objects].sum(1)
    return total / counts[draws.objects].sum(1)


def t_quantile(level: float, dof: int) -> float:
    """Student's t two-sided quantile: the (1 + level) / 2 point."""
    from scipy.stats import t  # imported here: the CLI's start-up does not pay for it

    return float(t.ppf((1 + level) / 2, dof))


def t975(dof: int) -> float:
    """Student's t 97.5 % quantile."""
    return t_quantile(LEVEL, dof)


def widening(n_objects: int, level: float = LEVEL) -> float:
    """How much wider than the bootstrap's own 95 % percentiles the interval at `level` is:
    at 95 %, 1 as n grows."""
    return math.sqrt(n_objects / (n_objects - 1)) * t_quantile(level, n_objects - 1) / _Z975


Bounds = tuple[float, float]
UNBOUNDED: Bounds = (-math.inf, math.inf)
ERROR: Bounds = (0.0, math.inf)  # a mean absolute error
RATE: Bounds = (0.0, 1.0)  # an accuracy, a success rate


def _spread(samples: np.ndarray, log: bool) -> tuple[float, float, float] | None:
    """The resamples' 2.5 %, 50 % and 97.5 % points (of their logarithm where `log`)."""
    s = np.asarray(samples, np.float64)
    s = s[np.isfinite(s) & (s > 0)] if log else s[np.isfinite(s)]
    if len(s) == 0:
        return None
    lo, mid, hi = np.quantile(np.log(s) if log else s, [(1 - LEVEL) / 2, 0.5, (1 + LEVEL) / 2])
    return float(lo), float(mid), float(hi)


def interval(
    samples: np.ndarray,
    n_objects: int,
    bounds: Bounds = UNBOUNDED,
    *,
    level: float = LEVEL,
    log: bool = False,
) -> tuple[float, float] | None:
    """The interval of a resampled statistic at `level`, within the values it can take
    (`bounds`; `log`: taken on the logarithm of a positive statistic, a ratio); None below
    MIN_OBJECTS objects or where the resamples hold no number."""
    got = _spread(samples, log) if n_objects >= MIN_OBJECTS else None
    if got is None:
        return None
    lo, mid, hi = got
    k = widening(n_objects, level)
    a, b = mid - k * (mid - lo), mid + k * (hi - mid)
    if log:
        a, b = math.exp(a), math.exp(b)
    return float(max(a, bounds[0])), float(min(b, bounds[1]))


def p_value(samples: np.ndarray, n_objects: int, line: float, *, log: bool = False) -> float | None:
    """Two-sided: 1 - the highest level whose interval (`interval`, unbounded) excludes
    `line`; 1 where the resamples' median is on the line. None where there is no interval."""
    got = _spread(samples, log) if n_objects >= MIN_OBJECTS else None
    if got is None or (log and line <= 0):
        return None if got is None else 0.0
    lo, mid, hi = got
    x = math.log(line) if log else line
    half = (mid - lo) if x < mid else (hi - mid)
    if x == mid or half <= 0:
        return 1.0 if x == mid else 0.0
    from scipy.stats import t

    scale = math.sqrt(n_objects / (n_objects - 1)) / _Z975  # widening() without its quantile
    return float(2 * t.sf(abs(x - mid) / (half * scale), n_objects - 1))


def estimate(
    point: float, samples: np.ndarray, n_objects: int, bounds: Bounds = UNBOUNDED
) -> Estimate:
    return Estimate(float(point), interval(samples, n_objects, bounds))


def combine(kind: Kind, a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    """a / b or a - b, elementwise over resamples (paired where both come from one draw);
    a ratio to zero is NaN."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if kind == "difference":
        return a - b
    safe = np.where(b != 0, b, 1.0)
    return np.where(b != 0, a / safe, np.nan)


def paired(
    kind: Kind, points: tuple[float, float], samples: tuple[np.ndarray, np.ndarray], n_objects: int
) -> Estimate:
    """a / b or a - b of two variants, with the interval of the paired resamples (a ratio's on
    its logarithm)."""
    got = combine(kind, *samples)
    return Estimate(float(combine(kind, *points)), interval(got, n_objects, log=kind == "ratio"))


@dataclass(frozen=True)
class Test:
    """A claim that a statistic lies below `line`, as a verdict at any level reads it: the
    side its resamples' median lies on (HOLDS below the line, FAILS above), the p value for
    that side (`p_value`), and, where the claim has an equivalence margin, the p value of
    lying within line +- margin (both of its ends excluded: two one-sided tests)."""

    direction: str
    p: float | None
    p_equivalent: float | None = None
    margin: float | None = None

    @classmethod
    def of(
        cls,
        kind: Kind,
        point: float,
        samples: np.ndarray,
        n_objects: int,
        line: float,
        margin: float | None = None,
    ) -> Test:
        log = kind == "ratio"
        got = _spread(samples, log) if n_objects >= MIN_OBJECTS else None
        if got is None:
            return cls(HOLDS if point < line else FAILS, None, None, margin)
        mid = math.exp(got[1]) if log else got[1]
        p_eq = None
        if margin is not None:
            ends = (line - margin, line + margin)
            inside = ends[0] < mid < ends[1]
            pe = [p_value(samples, n_objects, e, log=log) for e in ends]
            p_eq = max(x for x in pe if x is not None) if inside and None not in pe else 1.0
        direction = HOLDS if mid < line else FAILS
        return cls(direction, p_value(samples, n_objects, line, log=log), p_eq, margin)

    def verdict(self, alpha: float = 1 - LEVEL) -> str:
        """At level 1 - alpha: the direction where its interval excludes the line, else
        equivalent where it lies within the margin, else unresolved."""
        if self.p is not None and self.p < alpha:
            return self.direction
        if self.p_equivalent is not None and self.p_equivalent < alpha:
            return EQUIVALENT
        return UNRESOLVED

    @property
    def p_decided(self) -> float:
        """The smallest p of what it could be decided as (1 where none): Holm's order."""
        return min(x for x in (self.p, self.p_equivalent, 1.0) if x is not None)

    def as_dict(self) -> dict[str, Any]:
        return {
            "direction": self.direction,
            "p": self.p,
            "p_equivalent": self.p_equivalent,
            "margin": self.margin,
        }


def verdict(est: Estimate, line: float) -> str:
    """For a claim that the statistic lies below `line`: holds where the whole interval does,
    fails where the whole interval lies above it, unresolved where it straddles the line (or
    there is no interval)."""
    if est.interval is None:
        return UNRESOLVED
    lo, hi = est.interval
    if hi < line:
        return HOLDS
    if lo > line:
        return FAILS
    return UNRESOLVED


def all_of(verdicts: list[str]) -> str:
    """The verdict of a claim made of parts: it fails where one part fails, holds where all do."""
    verdicts = [UNRESOLVED if v == EQUIVALENT else v for v in verdicts]
    if FAILS in verdicts:
        return FAILS
    if verdicts and all(v == HOLDS for v in verdicts):
        return HOLDS
    return UNRESOLVED


def as_bool(v: str) -> bool | None:
    """True holds, False fails, None otherwise (equivalent, unresolved, not tested)."""
    return {HOLDS: True, FAILS: False}.get(v)


def fmt_interval(iv: tuple[float, float] | list[float] | None, pattern: str = "{:.1f}") -> str:
    """'[lo, hi]', or '[no interval]' where there is none."""
    if iv is None:
        return "[no interval]"
    return "[" + ", ".join(pattern.format(x) for x in iv) + "]"
