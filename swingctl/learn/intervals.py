"""95 % intervals by bootstrap over the test objects (and training seeds), and the verdict a
claim draws from one.

What varies between two runs of the experiment is mostly which objects are held out and how
training fell, not the trials' noise: the trials of one object share its physics, so they are
resampled together (a resample draws whole objects, with replacement), and where several
training seeds exist each resample also draws which seed's run it reads. Every variant of one
split uses the same draws, so the difference of two variants is paired, object for object.

With few objects a percentile bootstrap is too narrow: it treats the objects' spread as known
(its variance is (n - 1) / n of the sample's), and it cannot reach beyond the objects it has,
so two objects that agree would "decide" a claim. The interval is therefore the bootstrap's
2.5-97.5 % percentiles widened about their median by sqrt(n / (n - 1)) t(n - 1) / z, as
Student's t widens a normal interval: for many objects the plain percentile interval, for two
objects nine times wider (the correction behind Hesterberg's expanded percentile interval,
"What teachers should know about the bootstrap", The American Statistician 69(4), 2015,
applied as a scale so that it is not capped by the resamples' range).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

LEVEL = 0.95  # fixed: the t table below holds its 97.5 % quantiles
RESAMPLES = 2000
SEED = 2020  # fixed: the same data give the same intervals
MIN_OBJECTS = 2  # one object has no spread to resample

HOLDS, FAILS, UNRESOLVED, NOT_TESTED = "holds", "fails", "unresolved at this size", "not tested"
Kind = Literal["ratio", "difference"]

# Student's t, 97.5 % quantile, 1-30 degrees of freedom (beyond: a Cornish-Fisher expansion)
_T975 = (
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
    2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
)  # fmt: skip
_Z975 = 1.959964


@dataclass(frozen=True)
class Draws:
    """Which objects every resample takes, (B, n) indices, and a uniform number per resample
    that picks its training seed among however many a variant has."""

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
    return Draws(objects=objects, seed_pick=rng.random(resamples))


def object_codes(object_ids: np.ndarray) -> tuple[np.ndarray, int]:
    """Each trial's object as an index into the sorted distinct objects, and how many."""
    names, codes = np.unique(np.asarray(object_ids).astype(str), return_inverse=True)
    return codes.reshape(-1), len(names)


def resampled_means(
    values: np.ndarray, codes: np.ndarray, draws: Draws, weights: np.ndarray | None = None
) -> np.ndarray:
    """(B,) the trial-weighted mean of `values` over each resample's objects.

    `values`: (N,) per trial, or (K, N) with one row per training seed: each resample reads
    the row its `seed_pick` falls on. `weights` (N,): which trials count (1/0; default all), so
    a mean over the swings that stayed in hand is resampled with the same objects. A resample
    whose objects hold no counted trial is NaN."""
    rows = np.atleast_2d(np.asarray(values, np.float64))
    w = np.ones(rows.shape[1]) if weights is None else np.asarray(weights, np.float64)
    n = draws.n_objects
    # a trial that does not count adds 0, even where its value is NaN (a dropped swing's)
    sums = np.stack(
        [np.bincount(codes, weights=np.where(w > 0, row * w, 0.0), minlength=n) for row in rows]
    )
    counts = np.bincount(codes, weights=w, minlength=n)
    seed = np.minimum((draws.seed_pick * len(rows)).astype(np.int64), len(rows) - 1)
    total = sums[seed[:, None], draws.objects].sum(1)
    count = counts[draws.objects].sum(1)
    return np.divide(total, count, out=np.full(len(total), np.nan), where=count > 0)


def t975(dof: int) -> float:
    """Student's t 97.5 % quantile."""
    if dof <= len(_T975):
        return _T975[dof - 1]
    z = _Z975
    return z + (z**3 + z) / (4 * dof) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * dof**2)


def widening(n_objects: int) -> float:
    """How much wider than the bootstrap's own percentiles the interval is: 1 as n grows."""
    return math.sqrt(n_objects / (n_objects - 1)) * t975(n_objects - 1) / _Z975


Bounds = tuple[float, float]
UNBOUNDED: Bounds = (-math.inf, math.inf)
ERROR: Bounds = (0.0, math.inf)  # a mean absolute error
RATE: Bounds = (0.0, 1.0)  # an accuracy, a success rate


def interval(
    samples: np.ndarray, n_objects: int, bounds: Bounds = UNBOUNDED
) -> tuple[float, float] | None:
    """The 95 % interval of a resampled statistic, within the values it can take (`bounds`);
    None below MIN_OBJECTS objects or where the resamples hold no number."""
    s = np.asarray(samples, np.float64)
    s = s[np.isfinite(s)]
    if n_objects < MIN_OBJECTS or len(s) == 0:
        return None
    lo, mid, hi = np.quantile(s, [(1 - LEVEL) / 2, 0.5, (1 + LEVEL) / 2])
    k = widening(n_objects)
    return float(max(mid - k * (mid - lo), bounds[0])), float(min(mid + k * (hi - mid), bounds[1]))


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
    """a / b or a - b of two variants, with the interval of the paired resamples."""
    return estimate(float(combine(kind, *points)), combine(kind, *samples), n_objects)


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
    if FAILS in verdicts:
        return FAILS
    if verdicts and all(v == HOLDS for v in verdicts):
        return HOLDS
    return UNRESOLVED


def as_bool(v: str) -> bool | None:
    """True holds, False fails, None otherwise (unresolved, not tested)."""
    return {HOLDS: True, FAILS: False}.get(v)


def fmt_interval(iv: tuple[float, float] | list[float] | None, pattern: str = "{:.1f}") -> str:
    """'[lo, hi]', or '[no interval]' where there is none."""
    if iv is None:
        return "[no interval]"
    return "[" + ", ".join(pattern.format(x) for x in iv) + "]"
