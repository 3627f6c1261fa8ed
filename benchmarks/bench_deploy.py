"""Decision latency of `swingctl swing`: embedding + prediction over 1000 candidate widths.

    python benchmarks/bench_deploy.py [--run RUN] [--candidates 1000]

With a run folder it times that model; without one, a `combined` model of the default
[train] settings with untrained weights (latency does not depend on the weights' values).
The time is the decision alone: exploration and the swing are robot time, not compute.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from backends.base import FIELD_COLS, FIELD_ROWS
from stages.models import build_model
from stages.train import Stats, TrainSettings, predict_widths


def untrained(frames: int):
    model = build_model("combined", TrainSettings().dims())
    model.eval()
    ch = lambda n: [0.0] * n  # noqa: E731
    stats = Stats(
        ch(4), [1.0] * 4, ch(2), [1.0] * 2, 7.0, 1.0, 90.0, 50.0, ch(4), [1.0] * 4, ch(3), [1.0] * 3
    )
    return model, stats, frames


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--run", type=Path)
    ap.add_argument("--candidates", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=50)
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.run:
        from swingctl.learn.runs import load_run

        model, config = load_run(args.run)
        stats, frames = Stats.from_dict(config["stats"]), config["inputs"]["shake"][0]
    else:
        model, stats, frames = untrained(65)
    rng = np.random.default_rng(0)
    tilt = rng.normal(0, 0.05, (3, FIELD_ROWS, FIELD_COLS, 2)).astype(np.float32)
    shake = rng.normal(0, 0.05, (frames, FIELD_ROWS, FIELD_COLS, 2)).astype(np.float32)
    widths = np.linspace(5.0, 9.7, args.candidates)
    predict_widths(model, stats, tilt, shake, widths)  # warm up
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        pred = predict_widths(model, stats, tilt, shake, widths)
        i = int(np.argmin(np.abs(pred - 90.0)))
        times.append(time.perf_counter() - t0)
    ms = np.array(times) * 1000
    source = args.run or "untrained combined (default settings)"
    print(f"model          {source}")
    print(f"candidates     {args.candidates}, shake frames {frames}, 1 thread")
    print(
        f"decision       median {np.median(ms):.2f} ms, p95 {np.percentile(ms, 95):.2f} ms"
        f" (chose width {widths[i]:.3f} mm)"
    )


if __name__ == "__main__":
    main()
