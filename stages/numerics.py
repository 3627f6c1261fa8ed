"""The numerics policy: what a trained model's last bits depend on, pinned, so that one seed
trains the same model, bit for bit, on every x86-64 machine with AVX2 (docs/numerics.md).

Training here is chaotic: a difference in the last bit of one convolution's gradient grows
over 30 epochs into another model, 5-8 degrees apart on the unseen objects. On the CPU those
bits depend on which kernels run, and torch picks them by the machine:
- torch's own vectorised kernels (elementwise, reductions, the optimiser) by the CPU's widest
  instruction set (AVX-512, AVX2 or none), unless `ATEN_CPU_CAPABILITY` names one;
- oneDNN (convolutions, the LSTM) by the instruction set and by the CPU's cache sizes (its
  blocking, hence its order of summation: an ISA cap does not make it machine-independent);
- NNPACK (convolutions, where oneDNN is off) by its own CPU detection and cache sizes;
- MKL (every matrix product) by the CPU's instruction set *and vendor*, unless `MKL_CBWR`
  pins a code path; only its COMPATIBLE path is the same on Intel and AMD;
- and all of them by the number of threads a reduction is split over.

The policy: torch's kernels pinned to their AVX2 build (the plain build on a CPU without AVX2),
MKL to its COMPATIBLE path in strict mode, oneDNN capped at AVX2 and kept for the convolutions
only (their AVX2 kernels are blocked by registers, not by cache sizes, and run on one thread),
the LSTM through torch's own cell (oneDNN's RNN blocks its sums by the L2 cache size), NNPACK
off, one intra-op thread. `SWINGCTL_NUMERICS=strict` also takes the convolutions off oneDNN
(torch's im2col and MKL's matrix product: nothing of oneDNN left, 1.6-1.9x the time of a
convolutional model's training). The environment half must be in place before torch runs its
first operation: `pin_environment` is called when `swingctl` is imported (no import of torch
for it), and spawned workers inherit it. `pinned()` and `native_lstm()` are the runtime half.
`SWINGCTL_NUMERICS=native` leaves the machine's own choice (faster on some machines, and not
reproducible across them); `describe()` says which held, for meta.json.

This module imports nothing heavy at import time (`swingctl --help` stays light).
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
from collections.abc import Callable, Iterator, MutableMapping
from typing import Any, TypeVar

# The names of the policies, kept in every run's config: a run trained under another policy
# is another run (reproduce retrains it rather than reusing it).
POLICY = "avx2-mklcompatible-dnnlconv-1thread"
STRICT_POLICY = "avx2-mklcompatible-nodnnl-1thread"
SWITCH = "SWINGCTL_NUMERICS"  # "strict": no oneDNN at all; "native": leave everything alone
TRAIN_THREADS = 1
MKL_BRANCH = "COMPATIBLE,STRICT"
# what the numbers depend on that the environment can set, recorded whether pinned or not
RECORDED = (
    "ATEN_CPU_CAPABILITY",
    "MKL_CBWR",
    "ONEDNN_MAX_CPU_ISA",
    "DNNL_MAX_CPU_ISA",
    "ONEDNN_DEFAULT_FPMATH_MODE",
    "MKL_ENABLE_INSTRUCTIONS",
    "MKL_DEBUG_CPU_TYPE",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "MKL_DYNAMIC",
    SWITCH,
)
# MKL's CNR branch codes (mkl_cbwr_get), as the oneMKL reference names them
_MKL_BRANCHES = {
    0: "OFF",
    1: "BRANCH_OFF",
    2: "AUTO",
    3: "COMPATIBLE",
    4: "SSE2",
    6: "SSSE3",
    7: "SSE4_1",
    8: "SSE4_2",
    9: "AVX",
    10: "AVX2",
    12: "AVX512",
    14: "AVX512_E1",
}
_overridden: dict[str, str] = {}  # the values the user had set that the policy replaced

F = TypeVar("F", bound=Callable[..., Any])


def mode(environ: MutableMapping[str, str] | None = None) -> str:
    """The mode SWINGCTL_NUMERICS asks for: "pinned" (the default), "strict" or "native"."""
    env = os.environ if environ is None else environ
    value = env.get(SWITCH, "").strip().lower()
    return value if value in ("strict", "native") else "pinned"


def active(environ: MutableMapping[str, str] | None = None) -> bool:
    """Whether a policy applies (one does unless SWINGCTL_NUMERICS=native)."""
    return mode(environ) != "native"


def policy_name() -> str:
    """The policy a run is trained under, for its config ("native" where none is)."""
    return {"pinned": POLICY, "strict": STRICT_POLICY}.get(mode(), "native")


@functools.cache
def cpu_flags() -> frozenset[str]:
    """The CPU's feature flags as Linux reports them (empty where /proc/cpuinfo is not)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.startswith("flags"):
                    return frozenset(line.partition(":")[2].split())
    except OSError:
        pass
    return frozenset()


def environment_policy(flags: frozenset[str] | None = None) -> dict[str, str]:
    """The variables the policy sets. torch's AVX2 kernels need AVX2 and FMA: on a CPU
    without them (or one that cannot be read) the plain build, which every x86-64 runs."""
    flags = cpu_flags() if flags is None else flags
    return {
        "ATEN_CPU_CAPABILITY": "avx2" if {"avx2", "fma"} <= flags else "default",
        "MKL_CBWR": MKL_BRANCH,
        "ONEDNN_MAX_CPU_ISA": "AVX2",  # the convolutions' kernels: AVX2 on AVX-512 machines too
        "ONEDNN_DEFAULT_FPMATH_MODE": "STRICT",  # float32 sums in float32, never bf16/tf32
    }


def pin_environment(environ: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """Set the policy's variables (replacing the user's; those are kept for `describe`).
    Returns what was set. Must run before torch's first operation to take effect."""
    env = os.environ if environ is None else environ
    if not active(env):
        return {}
    wanted = environment_policy()
    for name, value in wanted.items():
        old = env.get(name)
        if old is not None and old != value and environ is None:
            _overridden.setdefault(name, old)
        env[name] = value
    return wanted


@contextlib.contextmanager
def pinned() -> Iterator[None]:
    """The runtime half, around training and inference: one thread, NNPACK off, oneDNN on for
    the convolutions (off under "strict"); the flags and thread count are restored after.
    Under SWINGCTL_NUMERICS=native: nothing."""
    import torch

    how = mode()
    if how == "native":
        yield
        return
    was = torch.get_num_threads(), torch._C._get_mkldnn_enabled(), torch._C._get_nnpack_enabled()
    torch.set_num_threads(TRAIN_THREADS)
    torch._C._set_mkldnn_enabled(how != "strict")
    torch.backends.nnpack.set_flags(False)
    try:
        yield
    finally:
        torch.set_num_threads(was[0])
        torch._C._set_mkldnn_enabled(was[1])
        torch.backends.nnpack.set_flags(was[2])


@contextlib.contextmanager
def native_lstm() -> Iterator[None]:
    """Around an LSTM's forward pass: torch's own cell rather than oneDNN's RNN, whose blocking
    follows the CPU's L2 cache (its backward is then autograd's, through the same cell).
    Under SWINGCTL_NUMERICS=native: nothing."""
    import torch

    if not active():
        yield
        return
    was = torch._C._get_mkldnn_enabled()
    torch._C._set_mkldnn_enabled(False)
    try:
        yield
    finally:
        torch._C._set_mkldnn_enabled(was)


def under_policy(fn: F) -> F:
    """`fn` run inside `pinned()`."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with pinned():
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


def mkl_branch() -> str | None:
    """The code path MKL runs (its CNR branch), read from the MKL inside torch; None where it
    cannot be read (no MKL, or a build that does not export it)."""
    import ctypes

    import torch

    lib_dir = os.path.join(os.path.dirname(torch.__file__), "lib")
    for name in ("libtorch_cpu.so", "libmkl_rt.so", "libmkl_rt.so.2"):
        path = os.path.join(lib_dir, name)
        if not os.path.exists(path):
            continue
        try:
            lib = ctypes.CDLL(path)
            get = getattr(lib, "mkl_serv_cbwr_get", None) or lib.mkl_cbwr_get
        except (OSError, AttributeError):
            continue
        get.argtypes, get.restype = [ctypes.c_int], ctypes.c_int
        code = int(get(1))  # MKL_CBWR_BRANCH (strict mode is not readable: see MKL_CBWR)
        return _MKL_BRANCHES.get(code, str(code))
    return None


def _cpu_model() -> str | None:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.partition(":")[2].strip()
    except OSError:
        pass
    return None


def describe() -> dict[str, Any]:
    """What a run's numbers depend on, for meta.json: the policy, the environment, the CPU,
    and (where torch is loaded) torch's build and the kernels it really dispatches to."""
    flags = cpu_flags()
    out: dict[str, Any] = {
        "policy": policy_name(),
        "environment": {k: os.environ.get(k) for k in RECORDED},
        "overridden": dict(_overridden),
        "cpu": {
            "model": _cpu_model(),
            "avx2": "avx2" in flags if flags else None,
            "avx512f": "avx512f" in flags if flags else None,
        },
    }
    torch = sys.modules.get("torch")
    if torch is not None:
        show = torch.__config__.show()
        keep = ("Math Kernel Library", "MKL-DNN", "OpenMP", "CPU capability usage")
        out["torch"] = {
            "version": torch.__version__,
            "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "mkl_branch": mkl_branch(),
            "build": [ln.strip(" -") for ln in show.splitlines() if any(k in ln for k in keep)],
            "threads_outside_training": torch.get_num_threads(),
            "training_threads": TRAIN_THREADS if active() else torch.get_num_threads(),
            "onednn_in_training": {
                "pinned": "convolutions (AVX2 at most)",
                "strict": "none",
            }.get(mode(), "convolutions and LSTM (the machine's ISA)"),
        }
    return out
