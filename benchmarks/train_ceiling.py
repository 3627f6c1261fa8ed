"""How fast can `combined` train on this CPU? The step's work against what the cores deliver.

    .venv/bin/python benchmarks/train_ceiling.py [--reproduce DIR] [--repeats 9]

Counts the FLOPs of one training step of `combined` (batch 64, the paper's 65 shake frames,
forward and backward) with torch's own FLOP counter, and times, on 1 and 2 threads, the
step, each layer of the per-frame shake CNN, and a large matrix product (2048 x 2048: the
most these cores do for any float32 work). From them: 60 epochs on the paper's seen split at
the measured step, and at the matrix product's rate (a bound no step can beat on the CPU).
The inputs are random tensors of the paper's shapes: the cost does not depend on the values.

--reproduce DIR: the runs of a `swingctl reproduce` (DIR/runs or DIR): each run's seconds,
their sum, and that sum spread over the cores (the training wall no schedule can beat).
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch
from torch.nn import functional as F
from torch.utils.flop_counter import FlopCounterMode

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stages.models import build_model  # noqa: E402
from stages.train import TrainSettings  # noqa: E402

BATCH, FRAMES = 64, 65
TRAIN_TRIALS = 1327  # the paper dataset's seen split, as `bench_train.py` reports it
EPOCHS = 60


def median_s(fn: Callable[[], object], repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return sorted(times)[len(times) // 2]


def flops(fn: Callable[[], object]) -> int:
    with FlopCounterMode(display=False) as counter:
        fn()
    return counter.get_total_flops()


def paper_batch() -> dict[str, torch.Tensor]:
    return {
        "tilt": torch.randn(BATCH, 6, 12, 14),
        "shake": torch.randn(BATCH, FRAMES, 2, 12, 14),
        "width": torch.randn(BATCH, 1),
        "angle": torch.randn(BATCH),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reproduce", type=Path, help="a reproduce's folder: its runs' seconds")
    ap.add_argument("--repeats", type=int, default=9)
    args = ap.parse_args()
    torch.manual_seed(0)
    model = build_model("combined", TrainSettings().dims())
    opt = torch.optim.AdamW(model.parameters())
    batch = paper_batch()

    def fwd_bwd() -> None:
        F.smooth_l1_loss(model(batch), batch["angle"]).backward()

    def step() -> None:
        opt.zero_grad(set_to_none=True)
        fwd_bwd()
        opt.step()

    step_flop = flops(fwd_bwd)
    cnn = model.encoder.shake.cnn.net  # type: ignore[union-attr]
    frames = torch.randn(BATCH * FRAMES, 2, 12, 14)
    layers, x = [], frames
    for layer in cnn:
        layers.append((layer, x.detach().requires_grad_(x is not frames)))
        x = layer(x)
    a, b = torch.randn(2048, 2048), torch.randn(2048, 2048)
    steps = -(-TRAIN_TRIALS // BATCH)
    print(f"one step of combined: {step_flop / 1e9:.2f} GFLOP (forward and backward)")
    for threads in (1, 2):
        torch.set_num_threads(threads)
        peak = 2 * 2048**3 / median_s(lambda: a @ b, args.repeats)
        t_step = median_s(step, args.repeats)
        print(f"\n{threads} thread{'s' * (threads > 1)}:")
        print(f"  matrix product 2048^2   {peak / 1e9:6.1f} GFLOP/s (the cores' float32 rate)")
        rate = step_flop / t_step / 1e9
        print(f"  step                    {t_step * 1e3:6.1f} ms, {rate:5.1f} GFLOP/s")
        for layer, inp in layers:
            if not any(p.requires_grad for p in layer.parameters()):
                continue

            def layer_fwd_bwd(layer=layer, inp=inp) -> None:
                layer(inp).sum().backward()

            f, t = flops(layer_fwd_bwd), median_s(layer_fwd_bwd, args.repeats)
            name = f"{type(layer).__name__} {tuple(layer.weight.shape)}"
            print(f"    {name:24s} {t * 1e3:6.1f} ms, {f / t / 1e9:5.1f} GFLOP/s")
        print(
            f"  {EPOCHS} epochs x {steps} steps: {EPOCHS * steps * t_step:6.1f} s at this step, "
            f"{EPOCHS * steps * step_flop / peak:5.1f} s at the matrix product's rate"
        )
    if args.reproduce:
        runs = args.reproduce / "runs" if (args.reproduce / "runs").is_dir() else args.reproduce
        seconds, seen = {}, set()
        for path in sorted(runs.glob("**/curves.csv")):
            if path.read_bytes() in seen:
                continue  # a run copied, not trained again (the ensemble's seed 0)
            seen.add(path.read_bytes())
            rows = list(csv.DictReader(path.open()))
            seconds[str(path.parent.relative_to(runs))] = float(rows[-1]["seconds"])
        total, cores = sum(seconds.values()), os.cpu_count() or 1
        print(f"\nruns of {runs}: {len(seconds)}, {total:.0f} s of training in all")
        for name, s in sorted(seconds.items(), key=lambda kv: -kv[1]):
            print(f"  {name:40s} {s:7.1f} s")
        print(f"  spread over {cores} cores: {total / cores:.0f} s at the least")


if __name__ == "__main__":
    main()
