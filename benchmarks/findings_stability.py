"""Whether two runs of the main job that should agree give the same findings.

    swingctl reproduce recipes/quick.toml --out A
    swingctl reproduce recipes/quick.toml --out B --train-seed 10
    python benchmarks/findings_stability.py A/reproduce.json B/reproduce.json

B trains every variant with other seeds (10 and 11 against A's 0 and 1: no run in common) on
a dataset collected again (equal to A's where the collection is deterministic, else differing
in the fields' last digits). Prints each finding's verdict and statistic in both, counts the
verdicts that changed, and exits 1 where one run contradicts the other (a claim holds in one
and fails in the other). A claim whose interval ends near its line may be resolved by one
seed pair and not by another; that is counted and shown, not failed: no rule on a finite
sample can keep a claim at the edge of resolution on one side of it (docs/first-hour.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def verdicts(path: Path) -> dict[str, tuple[str, str]]:
    findings = json.loads(path.read_text())["findings"]
    return {f["claim"]: (f["verdict"], f.get("evidence", "")) for f in findings}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    args = ap.parse_args()
    a, b = verdicts(args.a), verdicts(args.b)
    changed = contradicted = 0
    for claim in a:
        (va, ea), (vb, eb) = a[claim], b.get(claim, ("missing", ""))
        changed += va != vb
        contradicted += {va, vb} == {"holds", "fails"}
        print(f"{'  ' if va == vb else '! '}{claim}\n    A: {va}: {ea}\n    B: {vb}: {eb}")
    print(f"{changed} of {len(a)} verdicts changed, {contradicted} contradict (holds vs fails)")
    sys.exit(1 if contradicted else 0)


if __name__ == "__main__":
    main()
