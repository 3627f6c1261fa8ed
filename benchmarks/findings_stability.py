"""Whether two runs of the main job that should agree give the same findings.

    python benchmarks/findings_stability.py RUN_A/reproduce.json RUN_B/reproduce.json

Two `swingctl reproduce` experiments on the same dataset with another training seed (copy the
first's `dataset/` into the second's folder and set `[train] seed` in a copy of the recipe):
prints each finding's verdict and statistic in both, and exits 1 where a verdict changed. A
finding is meant to be decided by its interval, so another seed (or the fields' last digits)
may move the numbers inside it but should not flip a verdict.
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
    changed = 0
    for claim in a:
        (va, ea), (vb, eb) = a[claim], b.get(claim, ("missing", ""))
        changed += va != vb
        print(f"{'  ' if va == vb else '! '}{claim}\n    A: {va}: {ea}\n    B: {vb}: {eb}")
    print(f"{changed} of {len(a)} verdicts changed")
    sys.exit(1 if changed else 0)


if __name__ == "__main__":
    main()
