"""How long `swingctl --help` (and a few other start-ups) take, as a user sees them: wall time
of the console script, median of N runs, each in a fresh process. Not a timed test: this
machine's speed drifts, so compare runs taken side by side.

    .venv/bin/python benchmarks/bench_startup.py [-n 10]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SWINGCTL = str(Path(sys.executable).parent / "swingctl")
CASES = [
    ["--help"],
    ["--version"],
    ["collect", "--help"],
    ["objects", str(ROOT / "recipes" / "smoke.toml")],
    ["hw", "--help"],
]


def timed(argv: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(argv, capture_output=True, check=True)
    return time.perf_counter() - t


def wall(args: list[str]) -> float:
    return timed([SWINGCTL, *args])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=10, help="runs per command")
    n = ap.parse_args().n
    wall(["--version"])  # warm the file cache
    python = statistics.median(timed([sys.executable, "-c", "pass"]) for _ in range(n))
    print(f"{'bare python':30s} {python * 1000:7.0f} ms")
    for args in CASES:
        times = [wall(args) for _ in range(n)]
        label = "swingctl " + " ".join(a if "/" not in a else Path(a).name for a in args)
        print(
            f"{label:30s} {statistics.median(times) * 1000:7.0f} ms (min {min(times) * 1000:.0f})"
        )


if __name__ == "__main__":
    main()
