"""What a trained model's bits depend on: one training under conditions that should not matter.

    python benchmarks/numerics.py /tmp/smoke --variant combined --epochs 3
    python benchmarks/numerics.py /tmp/quick --variant combined --epochs 4 --timing 3

Each condition trains the same variant, seed and split (unseen) in a fresh process (the
instruction-set variables are read once, before torch's first operation), and prints a hash
of the weights: under SWINGCTL_NUMERICS=native (the machine's own kernels, as before the
numerics policy) and under the policy (stages.numerics). A condition whose hash differs from
its mode's first row trained another model (modes: native, the policy, and strict: the policy
with no oneDNN at all). `--timing N`: N alternating rounds of the native default, the native
run with only the instruction sets pinned (oneDNN on), the policy and strict, one thread
each, with each fit's seconds (the machine's load moves them: compare one round).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# what may differ between two machines, or two users' shells, and should not change a model
CONDITIONS: list[tuple[str, dict[str, str], int]] = [
    ("as the machine is", {}, 1),
    ("ATEN_CPU_CAPABILITY=default", {"ATEN_CPU_CAPABILITY": "default"}, 1),
    ("ATEN_CPU_CAPABILITY=avx2", {"ATEN_CPU_CAPABILITY": "avx2"}, 1),
    ("ONEDNN_MAX_CPU_ISA=SSE41", {"ONEDNN_MAX_CPU_ISA": "SSE41"}, 1),
    ("ONEDNN_MAX_CPU_ISA=AVX2", {"ONEDNN_MAX_CPU_ISA": "AVX2"}, 1),
    ("MKL_CBWR=COMPATIBLE", {"MKL_CBWR": "COMPATIBLE"}, 1),
    ("MKL_CBWR=AVX2", {"MKL_CBWR": "AVX2"}, 1),
    ("2 torch threads", {}, 2),
]
ISA_PINS = {
    "ATEN_CPU_CAPABILITY": "avx2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
    "MKL_CBWR": "COMPATIBLE,STRICT",
    "ONEDNN_DEFAULT_FPMATH_MODE": "STRICT",
}
CHILD = """
import hashlib, json, sys, time
import swingctl  # pins the policy's environment (unless SWINGCTL_NUMERICS=native)
import torch
from stages import numerics
from stages.train import fit, set_default_threads
from swingctl.data.splits import make_split
from swingctl.learn.train import load_dataset, settings_for, to_arrays

ds, variant, epochs, threads = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
torch.set_num_threads(threads)
set_default_threads(threads)  # what a caller's thread count did before the policy
data = load_dataset(ds)
s = settings_for(data, epochs=epochs).model_copy(update={"patience": 10**6})
split = make_split(data, "unseen", s.val_fraction_for("unseen"))
a = to_arrays(data)
t0 = time.perf_counter()
r = fit(variant, a.take(split.train), a.take(split.val), s)
dt = time.perf_counter() - t0
h = hashlib.sha256()
for k, v in r.model.state_dict().items():
    h.update(k.encode())
    h.update(v.detach().contiguous().numpy().tobytes())
d = numerics.describe()["torch"]
print(json.dumps({"hash": h.hexdigest()[:16], "val_loss": r.best_val_loss, "seconds": dt,
                  "capability": d["cpu_capability"], "mkl": d["mkl_branch"]}))
"""


def train_once(
    dataset: str, variant: str, epochs: int, env: dict[str, str], threads: int
) -> dict[str, object]:
    full = {k: v for k, v in os.environ.items() if k not in ISA_PINS}
    full.update(env)
    out = subprocess.run(
        [sys.executable, "-c", CHILD, dataset, variant, str(epochs), str(threads)],
        capture_output=True,
        text=True,
        env=full,
        cwd=ROOT,
        check=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def identity_table(args: argparse.Namespace) -> None:
    modes = (
        ("native", {"SWINGCTL_NUMERICS": "native"}),
        ("policy", {}),
        ("strict", {"SWINGCTL_NUMERICS": "strict"}),
    )
    for mode, base in modes:
        print(f"\n{mode}: {args.variant}, {args.epochs} epochs, seed from the recipe")
        first = None
        for name, env, threads in CONDITIONS:
            r = train_once(args.dataset, args.variant, args.epochs, {**base, **env}, threads)
            first = first or r["hash"]
            same = "same" if r["hash"] == first else "DIFFERS"
            print(
                f"  {name:30s} {r['hash']}  {same:8s} val {r['val_loss']:.10f}  "
                f"(torch kernels {r['capability']}, MKL {r['mkl']})"
            )


def timing(args: argparse.Namespace) -> None:
    modes = {
        "native (before the policy)": {"SWINGCTL_NUMERICS": "native"},
        "native + ISA pins, oneDNN on": {"SWINGCTL_NUMERICS": "native", **ISA_PINS},
        "policy": {},
        "strict (no oneDNN)": {"SWINGCTL_NUMERICS": "strict"},
    }
    seconds: dict[str, list[float]] = {m: [] for m in modes}
    for k in range(args.timing):
        for name, env in modes.items():
            r = train_once(args.dataset, args.variant, args.epochs, env, 1)
            seconds[name].append(float(r["seconds"]))  # type: ignore[arg-type]
            print(f"  round {k + 1} {name:30s} {r['seconds']:7.2f} s  {r['hash']}", flush=True)
    base = statistics.median(seconds["native (before the policy)"])
    print(f"\n{args.variant}, {args.epochs} epochs, 1 thread, median of {args.timing}:")
    for name, s in seconds.items():
        med = statistics.median(s)
        print(f"  {name:30s} {med:7.2f} s  x{med / base:.2f}")
    print(f"  load average {os.getloadavg()[0]:.2f} at {time.strftime('%H:%M:%S')}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dataset")
    p.add_argument("--variant", default="combined")
    p.add_argument("--epochs", type=int, default=3)
    p.add_argument("--timing", type=int, default=0, help="rounds of the timing comparison")
    args = p.parse_args()
    if args.timing:
        timing(args)
    else:
        identity_table(args)


if __name__ == "__main__":
    main()
