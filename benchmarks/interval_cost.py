"""What Table I's ensemble cell costs beside the cell it replaced: the resampling of one variant,
timed side by side on synthetic arrays of a recipe's size (no dataset is read).

    python benchmarks/interval_cost.py [--objects 24] [--trials 25] [--seeds 3]

Before 2026-12-23 a learned variant's resamples read one seed's errors each
(`intervals.resampled_means` on the (K, N) error matrix); now each draws the K seeds with
replacement and scores their ensemble (`intervals.resampled_ensemble_means`). Prints the median
of 7 rounds of each, in one run.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from swingctl.learn import intervals as iv


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--objects", type=int, default=24)
    ap.add_argument("--trials", type=int, default=25)
    ap.add_argument("--seeds", type=int, default=3)
    a = ap.parse_args()
    rng = np.random.default_rng(0)
    n = a.objects * a.trials
    codes = np.repeat(np.arange(a.objects), a.trials)
    truth = rng.uniform(0, 180, n)
    preds = truth + rng.normal(0, 15, (a.seeds, n))
    draws = iv.draw(a.objects)
    errors = np.abs(preds - truth)
    jobs = {
        "one seed per resample (before)": lambda: iv.resampled_means(errors, codes, draws),
        "the seeds' ensemble (now)": lambda: iv.resampled_ensemble_means(
            preds, truth, codes, draws
        ),
    }
    times: dict[str, list[float]] = {k: [] for k in jobs}
    for _ in range(7):
        for name, job in jobs.items():
            t0 = time.perf_counter()
            job()
            times[name].append(time.perf_counter() - t0)
    print(f"{a.objects} objects x {a.trials} trials, {a.seeds} seeds, {iv.RESAMPLES} resamples:")
    for name, t in times.items():
        print(f"  {name:32s} {statistics.median(t) * 1e3:7.2f} ms a variant")


if __name__ == "__main__":
    main()
