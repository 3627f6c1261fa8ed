"""Training time of `combined`: today's path and the fast one, side by side in one run.

    .venv/bin/python benchmarks/bench_train.py [DATASET] [--epochs 60] [--paths today,fast]
        [--threads N] [--device cpu|cuda] [--variant combined]

DATASET: a paper-sized dataset (`swingctl collect recipes/paper.toml --out /tmp/ds17`);
without it the paper's shape is synthesised: 33 objects x 50 trials, 65 shake frames, with a
final angle that depends on width and mass (visible in the tilt field). Every path runs
exactly --epochs epochs (no early stop) on the seen split, one after the other in this one
process, so that the machine's drift hits both alike; `uptime`'s load is printed beside them.

today: the training loop as it was before issue 17 (torch's default threads, deterministic
mode filling every new tensor, a host sync per batch), kept here verbatim as the baseline.
fast:  `stages.train.fit` (a thread per core, no NaN fill, no per-batch sync).
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stages.models import build_model  # noqa: E402
from stages.train import (  # noqa: E402
    Arrays,
    FitResult,
    TrainSettings,
    auto_threads,
    compute_stats,
    fit,
    predict_angles,
    to_tensors,
)
from swingctl.learn.metrics import mae  # noqa: E402


def synthesise(objects: int = 33, trials: int = 50, frames: int = 65, seed: int = 0) -> Arrays:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:12, 0:14]
    pattern = np.stack([(xx - 6.5) / 7, (yy - 5.5) / 6], axis=-1).astype(np.float32)
    n = objects * trials
    obj = np.repeat(np.arange(objects), trials)
    mass = (0.0156 + rng.choice([0.0037, 0.0073, 0.0145], objects))[obj]
    com = rng.uniform(0.077, 0.134, objects)[obj]
    friction = (np.arange(objects) % 3)[obj]
    width = rng.uniform(10, 40, n)
    mid = 10 + 600 * (mass - 0.0156) + 100 * (com - 0.077)
    angle = 20 + 170 / (1 + np.exp(-(width - mid) / 4)) + rng.normal(0, 5, n)
    torque = (mass * com * 400)[:, None, None, None]
    tilt = rng.normal(0, 0.02, (n, 3, 12, 14, 2)).astype(np.float32)
    for a, deg in enumerate((0, 20, 45)):
        tilt[:, a] += (torque * np.sin(np.radians(deg)) * pattern).astype(np.float32)
    t = np.arange(frames, dtype=np.float32)[:, None, None, None]
    amp = (0.1 + 0.2 * friction).astype(np.float32)
    shake = amp[:, None, None, None, None] * np.sin(t)[None] * pattern[None, None]
    shake += rng.normal(0, 0.02, shake.shape).astype(np.float32)
    props = np.stack([mass, com, mass * com**2], axis=1)
    return Arrays(tilt, shake.astype(np.float32), width, angle, friction, props)


def from_dataset(path: Path) -> tuple[Arrays, np.ndarray, np.ndarray, np.ndarray]:
    from swingctl.data.splits import make_split
    from swingctl.learn.train import load_dataset, to_arrays

    data = load_dataset(path)
    split = make_split(data, "seen", 0.1)
    return to_arrays(data), split.train, split.val, split.test


def fit_today(variant: str, train: Arrays, val: Arrays, settings: TrainSettings) -> FitResult:
    """The training loop of `stages.train.fit` before issue 17, verbatim but for names."""

    def loss_of(model: torch.nn.Module, b: dict[str, torch.Tensor]) -> torch.Tensor:
        return F.smooth_l1_loss(model(b), b["angle"], beta=settings.huber_beta)

    def batch(t: dict[str, torch.Tensor], idx: torch.Tensor) -> dict[str, torch.Tensor]:
        return {k: v[idx] for k, v in t.items()}

    @torch.no_grad()
    def mean_loss(model: torch.nn.Module, t: dict[str, torch.Tensor]) -> float:
        n, total = len(t["width"]), 0.0
        for start in range(0, n, 256):
            idx = torch.arange(start, min(n, start + 256))
            total += float(loss_of(model, batch(t, idx))) * len(idx)
        return total / max(n, 1)

    start = time.perf_counter()
    stats = compute_stats(train)
    tr, va = to_tensors(train, stats, variant), to_tensors(val, stats, variant)
    was = torch.are_deterministic_algorithms_enabled()
    torch.manual_seed(settings.seed)
    torch.use_deterministic_algorithms(True)
    gen = torch.Generator().manual_seed(settings.seed)
    try:
        model = build_model(variant, settings.dims())
        opt = torch.optim.AdamW(
            model.parameters(), lr=settings.lr, weight_decay=settings.weight_decay
        )
        plateau = torch.optim.lr_scheduler.ReduceLROnPlateau(
            opt, factor=0.5, patience=settings.lr_patience
        )
        result = FitResult(model, stats)
        best_state = copy.deepcopy(model.state_dict())
        n = len(train)
        for epoch in range(1, settings.epochs + 1):
            model.train()
            perm = torch.randperm(n, generator=gen)
            total = 0.0
            for s in range(0, n, settings.batch_size):
                idx = perm[s : s + settings.batch_size]
                loss = loss_of(model, batch(tr, idx))
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                total += loss.item() * len(idx)
            model.eval()
            train_loss, val_loss = total / n, mean_loss(model, va)
            plateau.step(val_loss)
            result.history.append({"epoch": epoch, "train_loss": train_loss, "val_loss": val_loss})
            if val_loss < result.best_val_loss:
                result.best_val_loss, result.best_epoch = val_loss, epoch
                best_state = copy.deepcopy(model.state_dict())
            if epoch - result.best_epoch >= settings.patience:
                break
        model.load_state_dict(best_state)
        model.eval()
    finally:
        torch.use_deterministic_algorithms(was)
    result.seconds = time.perf_counter() - start
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", nargs="?", type=Path)
    ap.add_argument("--epochs", type=int, default=60, help="fixed epochs (no early stop)")
    ap.add_argument("--paths", default="today,fast", help="comma-separated: today, fast")
    ap.add_argument("--threads", type=int, default=None, help="fast path (default: one per core)")
    ap.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    ap.add_argument("--variant", default="combined")
    args = ap.parse_args()

    if args.dataset is not None:
        arrays, train, val, test = from_dataset(args.dataset)
    else:
        arrays = synthesise()
        perm = np.random.default_rng(0).permutation(len(arrays))
        k = len(arrays) // 10
        test, val, train = perm[:k], perm[k : 2 * k], perm[2 * k :]
    settings = TrainSettings(epochs=args.epochs, patience=args.epochs)
    print(
        f"{args.variant}: {len(arrays)} trials, {arrays.shake.shape[1]} shake frames, train "
        f"{len(train)} val {len(val)} test {len(test)}; epochs={settings.epochs} "
        f"batch={settings.batch_size}; {os.cpu_count()} cores, torch {torch.__version__}",
        flush=True,
    )
    tr, va, te = arrays.take(train), arrays.take(val), arrays.take(test)
    for path in args.paths.split(","):
        load = os.getloadavg()[0]
        if path == "today":
            how = f"{torch.get_num_threads()} threads (torch's default), cpu"
            result = fit_today(args.variant, tr, va, settings)
        elif path == "fast":
            n = args.threads or auto_threads()
            how = f"{n} threads, {args.device}"
            result = fit(args.variant, tr, va, settings, device=args.device, num_threads=n)
        else:
            raise SystemExit(f"unknown path {path!r}: today or fast")
        err = mae(predict_angles(result.model, result.stats, te), te.angle_deg)
        epochs = len(result.history)
        print(
            f"{path:>5}: {result.seconds:6.1f} s for {epochs} epochs "
            f"({result.seconds / epochs:.2f} s/epoch; {how}; load {load:.1f} at start, "
            f"{os.getloadavg()[0]:.1f} at end); best epoch {result.best_epoch}, "
            f"test MAE {err:.2f} deg",
            flush=True,
        )


if __name__ == "__main__":
    main()
