"""The whole paper, end to end: `swingctl reproduce` as a user runs it, timed per phase.

    .venv/bin/python benchmarks/bench_reproduce.py [RECIPE] [--train-jobs N] [--keep DIR]
        [--no-record]

Runs `swingctl reproduce RECIPE` (default recipes/paper.toml, collection included) in a
subprocess and prints its wall time, the phases it timed itself (collect, train, eval, swing),
Table I's unseen row and Table III, beside the 10-minute target of issue 17 for the paper.
The experiment lands in a temporary folder unless `--keep DIR` names one (it must not exist).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 600.0  # the paper's reproduce on this 2-core machine, collection included


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recipe", nargs="?", default=str(ROOT / "recipes" / "paper.toml"))
    ap.add_argument("--train-jobs", type=int, default=0, help="0: one per core (the default)")
    ap.add_argument("--keep", type=Path, help="experiment folder to keep (must not exist)")
    ap.add_argument("--no-record", action="store_true", help="no Rerun recordings")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = args.keep or Path(tmp) / "experiment"
        cmd = [sys.executable, "-m", "swingctl", "reproduce", args.recipe, "--out", str(out)]
        cmd += ["--train-jobs", str(args.train_jobs), "--json"]
        cmd += ["--no-record"] if args.no_record else []
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        done = subprocess.run(cmd, check=True, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        result = json.loads(done.stdout)
    seconds = result["seconds"]
    print(f"reproduce {args.recipe}: {wall:.1f} s wall (target {TARGET_S:.0f} s for the paper);")
    print(f"  load {load:.1f} at start, {os.getloadavg()[0]:.1f} at end; {os.cpu_count()} cores")
    print("  " + ", ".join(f"{k} {v:.1f}" for k, v in seconds.items()))
    unseen = (result.get("table1") or {}).get("unseen") or {}
    print("  Table I unseen: " + ", ".join(f"{k} {v:.1f}" for k, v in unseen.items()))
    print("  Table III: " + ", ".join(f"{k} {v:.1f}" for k, v in result["table3"].items()))


if __name__ == "__main__":
    main()
