"""Training time and throughput of `combined` on a paper-scale dataset.

    .venv/bin/python benchmarks/bench_train.py [DATASET] [--threads 2] [--epochs N]

Without DATASET it synthesises the paper's shape: 33 objects x 50 trials, 65 shake frames,
with a final angle that depends on width and mass (visible in the tilt field), so that early
stopping behaves as on real data. With --epochs N it runs exactly N epochs (no early stop).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stages.evaluate import mae  # noqa: E402
from stages.train import Arrays, TrainSettings, fit, predict_angles  # noqa: E402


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
    from swingctl.learning import load_dataset, to_arrays
    from swingctl.splits import make_split

    data = load_dataset(path)
    split = make_split(data, "seen", 0.1)
    return to_arrays(data), split.train, split.val, split.test


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", nargs="?", type=Path)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--epochs", type=int, default=None, help="fixed epochs (no early stop)")
    ap.add_argument("--variant", default="combined")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    if args.dataset is not None:
        arrays, train, val, test = from_dataset(args.dataset)
    else:
        arrays = synthesise()
        perm = np.random.default_rng(0).permutation(len(arrays))
        k = len(arrays) // 10
        test, val, train = perm[:k], perm[k : 2 * k], perm[2 * k :]
    settings = TrainSettings()
    if args.epochs is not None:
        settings = settings.model_copy(update={"epochs": args.epochs, "patience": args.epochs})
    n, frames = len(arrays), arrays.shake.shape[1]
    print(
        f"{args.variant}: {n} trials, {frames} shake frames, train {len(train)} val {len(val)} "
        f"test {len(test)}; {args.threads} threads; settings epochs={settings.epochs} "
        f"patience={settings.patience} batch={settings.batch_size}"
    )
    start = time.perf_counter()
    result = fit(args.variant, arrays.take(train), arrays.take(val), settings)
    seconds = time.perf_counter() - start
    epochs = len(result.history)
    err = mae(
        predict_angles(result.model, result.stats, arrays.take(test)), arrays.take(test).angle_deg
    )
    print(
        f"trained {epochs} epochs (best {result.best_epoch}) in {seconds:.1f} s: "
        f"{seconds / epochs:.2f} s/epoch, {len(train) * epochs / seconds:.0f} trials/s; "
        f"test MAE {err:.1f} deg"
    )


if __name__ == "__main__":
    main()
