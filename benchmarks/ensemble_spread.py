"""The seed term: single training seeds against their ensemble mean, from quick_size.py --save.

    python benchmarks/quick_size.py /tmp/sister45 --trials 15 --seeds 0,1 --variants combined \
        --held-out NINE --set '{"epochs": 30, "patience": 30, "batch_size": 32}' --save a.npz
    python benchmarks/ensemble_spread.py a.npz b.npz

Per variant: every seed's error on the held-out objects, their spread, and the error of the
mean of K seeds' predictions (the ensemble a Table I cell could read) over the disjoint groups
of K seeds and over every K-subset (overlapping, so their spread is not independent).
"""

from __future__ import annotations

import itertools
import sys

import numpy as np


def main(files: list[str]) -> None:
    data = [np.load(f) for f in files]
    for v in [k for k in data[0].files if k != "codes"]:
        res = np.concatenate([d[v] for d in data])  # (K, N) residuals, seed by seed
        single = np.abs(res).mean(1)
        print(f"{v}: {len(res)} seeds; single-seed MAE {np.round(single, 2).tolist()}")
        print(
            f"  single seeds: mean {single.mean():.2f}, SD {single.std(ddof=1):.2f}, "
            f"range {single.max() - single.min():.2f}"
        )
        for k in (2, 3):
            if len(res) < k:
                continue
            groups = [list(range(i, i + k)) for i in range(0, len(res) - k + 1, k)]
            ens = [float(np.abs(res[g].mean(0)).mean()) for g in groups]
            subsets = itertools.combinations(range(len(res)), k)
            every = np.array([np.abs(res[list(g)].mean(0)).mean() for g in subsets])
            print(f"  {k}-seed ensembles, disjoint {groups}: MAE {np.round(ens, 2).tolist()}")
            spread = f"SD {every.std(ddof=1):.2f}, " if len(every) > 1 else ""
            print(
                f"    every {k}-subset ({len(every)}): MAE mean {every.mean():.2f}, {spread}"
                f"range {every.max() - every.min():.2f}"
            )


if __name__ == "__main__":
    main(sys.argv[1:])
