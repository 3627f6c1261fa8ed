"""Whether a stricter verdict rule keeps runs of training seeds from disagreeing.

    python benchmarks/quick_size.py DATASET --seeds 0,...,11 --save R.npz ...
    python benchmarks/verdict_rules.py R.npz [--groups 2,3]

Reads the held-out residuals that `quick_size.py --save` kept (sister-grid objects, never a
recipe's test objects) and decides quick_size's five claims on each run of K consecutive seeds
by two rules: `pooled`, the report's (one interval over the objects and the run's seeds), and
`each`, which also asks every seed's own interval to agree (else unresolved). Prints each run's
verdicts, the claims whose verdict differs between runs, and any contradiction (holds in one
run, fails in another). The learned-nothing rule is left out: it only adds unresolved.
"""

from __future__ import annotations

import argparse

import numpy as np
from quick_size import CLAIMS, paired_claim

from swingctl.learn import intervals as iv


def decide(
    errors: dict[str, np.ndarray], group: list[int], codes: np.ndarray, rule: str
) -> list[str]:
    n = int(codes.max()) + 1
    draws = iv.draw(n)

    def one(seeds: list[int], kind: iv.Kind, a: str, b: str, line: float) -> str:
        est = paired_claim(errors[a][seeds], errors[b][seeds], kind, codes, draws, n)
        return iv.verdict(est, line)

    out = []
    for _, kind, a, b, line in CLAIMS:
        v = one(group, kind, a, b, line)
        if rule == "each" and any(one([s], kind, a, b, line) != v for s in group):
            v = iv.UNRESOLVED
        out.append(v)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("residuals", help="an .npz of quick_size.py --save")
    ap.add_argument("--groups", default="2,3", help="run sizes K, comma-separated")
    args = ap.parse_args()
    saved = np.load(args.residuals)
    codes = saved["codes"]
    errors = {v: np.abs(saved[v]) for v in ("none", "tilt", "shake", "combined")}
    seeds = len(errors["none"])
    for k in [int(k) for k in args.groups.split(",")]:
        for rule in ("pooled", "each"):
            runs = [
                decide(errors, list(range(i, i + k)), codes, rule)
                for i in range(0, seeds - k + 1, k)
            ]
            differ = [c[0] for j, c in enumerate(CLAIMS) if len({r[j] for r in runs}) > 1]
            clash = [
                c[0] for j, c in enumerate(CLAIMS) if {iv.HOLDS, iv.FAILS} <= {r[j] for r in runs}
            ]
            print(f"{len(runs)} runs of {k} seeds, rule {rule}:")
            for r in runs:
                print("   ", ", ".join(v.split(" ")[0] for v in r))
            print(f"  differ on {len(differ)} of {len(CLAIMS)} {differ}; contradict on {clash}")


if __name__ == "__main__":
    main()
