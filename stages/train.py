"""Training of the swing-angle predictor and of the property networks, on numpy arrays.

Everything here is deterministic for a given `TrainSettings.seed`: torch is seeded, batches
are drawn from a seeded generator and deterministic algorithms are switched on while fitting.
Normalisation statistics come from the training arrays only and travel with the model.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from stages.models import (
    DisentangleHead,
    PropertyNet,
    SwingNet,
    build_model,
    uses_shake,
    uses_tilt,
)
from stages.numerics import active as numerics_pinned
from stages.numerics import pinned, under_policy
from stages.train_settings import TrainSettings
from stages.variants import FRICTIONS, PROPERTIES

EpochCallback = Callable[[int, float, float], None]
DEVICES = ("auto", "cpu", "cuda")
_default_device = "cpu"


def resolve_device(name: str) -> str:
    """ "auto": CUDA when torch sees a GPU, else the CPU. "cuda" without a GPU: ValueError."""
    if name not in DEVICES:
        raise ValueError(f"unknown device {name!r}; choose one of: {', '.join(DEVICES)}")
    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError(
            f"--device cuda: torch {torch.__version__} sees no CUDA GPU here "
            f"(a CPU-only build, or no driver); use --device cpu or auto"
        )
    return name


def set_default_device(name: str) -> str:
    """The device that `fit` trains on when it is given none (a command's --device)."""
    global _default_device
    _default_device = resolve_device(name)
    if _default_device == "cuda":
        # deterministic cuBLAS needs a fixed workspace (set before the first CUDA call)
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    return _default_device


def default_device() -> str:
    return _default_device


_default_threads: int | None = None


def set_default_threads(n: int | None) -> None:
    """The threads `fit` uses when it is given none (None: `auto_threads()`), where the
    numerics policy is off (SWINGCTL_NUMERICS=native); under it, one (`stages.numerics`)."""
    global _default_threads
    _default_threads = n


def cpu_cores() -> int:
    """The cores this process may run on."""
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, n or 1)


def auto_threads(jobs: int = 1) -> int:
    """Intra-op threads for one of `jobs` trainings side by side on this process's cores.

    Fixed by the cores and the jobs, never by the machine's load: torch's weight gradients
    differ in their last bits between 1 and 2 threads, so a thread count read from the load
    average made a retrained run differ from the first whenever the load had moved (it was
    chosen that way because two spinning OpenMP threads ran 3-10x slower than one on a 2-core
    machine that other processes loaded; `--train-jobs` is the way to use such cores)."""
    return max(1, cpu_cores() // max(1, jobs))


@dataclass
class Arrays:
    """Trials as plain arrays; `friction` holds indices into `stages.variants.FRICTIONS`."""

    tilt: np.ndarray  # (N, 3, 12, 14, 2): fields at 0, 20, 45 degrees
    shake: np.ndarray  # (N, T, 12, 14, 2)
    width_mm: np.ndarray  # (N,)
    angle_deg: np.ndarray  # (N,)
    friction: np.ndarray  # (N,) int
    props: np.ndarray  # (N, 3): mass kg, com m, moi kg m^2

    def __len__(self) -> int:
        return len(self.width_mm)

    def take(self, idx: np.ndarray) -> Arrays:
        return Arrays(*(getattr(self, f)[idx] for f in self.__dataclass_fields__))


@dataclass
class Stats:
    """Normalisation statistics of the training arrays, JSON-serialisable via `to_dict`."""

    tilt_mean: list[float]
    tilt_std: list[float]
    shake_mean: list[float]
    shake_std: list[float]
    width_mean: float
    width_std: float
    angle_mean: float
    angle_std: float
    props_mean: list[float]
    props_std: list[float]
    props_min: list[float]
    props_max: list[float]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Stats:
        return cls(**d)


def _std(x: np.ndarray, axis: Any) -> np.ndarray:
    # A floor keeps constant inputs (a dead marker channel, one width) from dividing by zero.
    return np.maximum(x.std(axis=axis, dtype=np.float64), 1e-6)


def tilt_channels(tilt: np.ndarray) -> np.ndarray:
    """(N, 3, H, W, 2) -> (N, 6, H, W): the fields at 0, 20 and 45 degrees, concatenated (the
    paper: "the model concatenates the marker information of three angles"). The upright
    field is kept whole, not subtracted out: it is where the grasp's pressure over the handle's
    surface layer shows (docs/learning.md: "The tilt's input")."""
    n, a, h, w, c = tilt.shape
    return np.array(tilt.transpose(0, 1, 4, 2, 3), order="C").reshape(n, a * c, h, w)  # a copy


def shake_channels(shake: np.ndarray) -> np.ndarray:
    """(N, T, H, W, 2) -> (N, T, 2, H, W)."""
    return np.ascontiguousarray(shake.transpose(0, 1, 4, 2, 3))


def compute_stats(a: Arrays) -> Stats:
    t = tilt_channels(a.tilt)
    # Shake statistics from a strided subsample of trials: exact enough, and cheap.
    s = a.shake[:: max(1, len(a) // 256)]
    return Stats(
        tilt_mean=t.mean(axis=(0, 2, 3), dtype=np.float64).tolist(),
        tilt_std=_std(t, (0, 2, 3)).tolist(),
        shake_mean=s.mean(axis=(0, 1, 2, 3), dtype=np.float64).tolist(),
        shake_std=_std(s, (0, 1, 2, 3)).tolist(),
        width_mean=float(a.width_mm.mean()),
        width_std=float(_std(a.width_mm, None)),
        angle_mean=float(a.angle_deg.mean()),
        angle_std=float(_std(a.angle_deg, None)),
        props_mean=a.props.mean(axis=0).tolist(),
        props_std=_std(a.props, 0).tolist(),
        props_min=a.props.min(axis=0).tolist(),
        props_max=a.props.max(axis=0).tolist(),
    )


def props01(props: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Scale each property to 0-1 by the given min and max (the paper's Table II scale)."""
    return (props - lo) / np.maximum(hi - lo, 1e-12)


def to_tensors(a: Arrays, stats: Stats, variant: str) -> dict[str, torch.Tensor]:
    """The model inputs and targets of `variant`, normalised, as float32 tensors (built once)."""
    f32 = np.float32
    out: dict[str, torch.Tensor] = {
        "width": torch.from_numpy(
            ((a.width_mm - stats.width_mean) / stats.width_std).astype(f32)[:, None]
        ),
        "angle": torch.from_numpy(((a.angle_deg - stats.angle_mean) / stats.angle_std).astype(f32)),
        "friction": torch.from_numpy(a.friction.astype(np.int64)),
        "props01": torch.from_numpy(
            props01(a.props, np.array(stats.props_min), np.array(stats.props_max)).astype(f32)
        ),
    }
    if uses_tilt(variant):
        t = tilt_channels(a.tilt)  # a fresh array: normalise it in place
        t -= np.array(stats.tilt_mean, f32)[:, None, None]
        t /= np.array(stats.tilt_std, f32)[:, None, None]
        out["tilt"] = torch.from_numpy(t)
    if uses_shake(variant):
        s = shake_channels(a.shake)
        s -= np.array(stats.shake_mean, f32)[:, None, None]
        s /= np.array(stats.shake_std, f32)[:, None, None]
        out["shake"] = torch.from_numpy(s)
    if variant == "pp":
        onehot = np.eye(len(FRICTIONS), dtype=f32)[a.friction]
        z = (a.props - np.array(stats.props_mean)) / np.array(stats.props_std)
        out["pp"] = torch.from_numpy(np.concatenate([onehot, z.astype(f32)], axis=1))
    return out


def _batch(t: dict[str, torch.Tensor], idx: torch.Tensor) -> dict[str, torch.Tensor]:
    return {k: v[idx] for k, v in t.items()}


@contextlib.contextmanager
def deterministic(seed: int) -> Iterator[torch.Generator]:
    """Seed torch and turn on deterministic kernels for the block; restore the flags after.

    Deterministic mode would also fill every new tensor with NaN (5 % of a training step in
    the profile): every buffer here is written before it is read, so that fill is off."""
    # fill_uninitialized_memory is a module-level property, which torch's stubs do not declare
    flags: Any = torch.utils.deterministic
    was = torch.are_deterministic_algorithms_enabled()
    fill = flags.fill_uninitialized_memory
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True)
    flags.fill_uninitialized_memory = False
    try:
        yield torch.Generator().manual_seed(seed)
    finally:
        torch.use_deterministic_algorithms(was)
        flags.fill_uninitialized_memory = fill


@contextlib.contextmanager
def threads(n: int | None) -> Iterator[None]:
    """torch's intra-op threads for the block (None: leave them)."""
    was = torch.get_num_threads()
    if n is not None:
        torch.set_num_threads(max(1, n))
    try:
        yield
    finally:
        torch.set_num_threads(was)


@contextlib.contextmanager
def one_thread() -> Iterator[None]:
    """Run tiny ops on one thread: on a busy machine, more threads spin and run ~10x slower."""
    was = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(was)


def _loss(model: nn.Module, b: dict[str, torch.Tensor], settings: TrainSettings) -> torch.Tensor:
    if isinstance(model, PropertyNet):
        props, logits = model(b)
        return F.mse_loss(props, b["props01"]) + F.cross_entropy(logits, b["friction"])
    pred = model(b)
    if settings.loss == "mse":
        return F.mse_loss(pred, b["angle"])
    if settings.loss == "l1":
        return F.l1_loss(pred, b["angle"])
    return F.smooth_l1_loss(pred, b["angle"], beta=settings.huber_beta)


@torch.no_grad()
def _mean_loss(model: nn.Module, t: dict[str, torch.Tensor], settings: TrainSettings) -> float:
    n = len(t["width"])
    total = torch.zeros((), device=t["width"].device)
    for start in range(0, n, 256):  # slices: views, no copy
        part = {k: v[start : start + 256] for k, v in t.items()}
        total += _loss(model, part, settings) * len(part["width"])
    return float(total) / max(n, 1)  # one device sync per evaluation


@dataclass
class FitResult:
    model: SwingNet | PropertyNet
    stats: Stats
    history: list[dict[str, float]] = field(default_factory=list)
    best_epoch: int = 0
    best_val_loss: float = float("inf")
    seconds: float = 0.0
    stopped_early: bool = False


def fit(
    variant: str,
    train: Arrays,
    val: Arrays,
    settings: TrainSettings,
    on_epoch: EpochCallback | None = None,
    *,
    device: str | None = None,
    num_threads: int | None = None,
) -> FitResult:
    """Train `variant` with early stopping on `val`; returns the best-on-val weights, on the CPU.

    `on_epoch(epoch, train_loss, val_loss)` runs after every epoch (epochs count from 1); it
    may raise (an Optuna pruner does) to abandon the run. `device`: "cpu" or "cuda" (default:
    `default_device()`); the weights are initialised on the CPU either way, so a seed starts
    from the same model everywhere. `num_threads`: torch's CPU threads (default: one, the
    numerics policy's, so that a seed trains the same bits on every machine; under
    SWINGCTL_NUMERICS=native the cores, `auto_threads()`). The policy's runtime half
    (`stages.numerics.pinned`: oneDNN and NNPACK off) holds around the whole fit.

    The data path is built once: every input normalised into one tensor on the device, each
    batch one gather by index; the shake CNN sees all frames of a batch at once.
    """
    if len(train) == 0 or len(val) == 0:
        raise ValueError("fit needs at least one training and one validation trial")
    start = time.perf_counter()
    dev = torch.device(device or default_device())
    stats = compute_stats(train)
    tr = {k: v.to(dev) for k, v in to_tensors(train, stats, variant).items()}
    va = {k: v.to(dev) for k, v in to_tensors(val, stats, variant).items()}
    n_threads = num_threads or (None if numerics_pinned() else _default_threads or auto_threads())
    with pinned(), threads(n_threads), deterministic(settings.seed) as gen:
        model = build_model(variant, settings.dims()).to(dev)
        opt = torch.optim.AdamW(
            model.parameters(), lr=settings.lr, weight_decay=settings.weight_decay
        )
        # Halving the lr on a plateau lets the fit settle before early stopping gives up.
        plateau = torch.optim.lr_scheduler.ReduceLROnPlateau(
            opt, factor=0.5, patience=settings.lr_patience
        )
        result = FitResult(model, stats)
        best_state = _cpu_state(model)
        n = len(train)
        for epoch in range(1, settings.epochs + 1):
            model.train()
            perm = torch.randperm(n, generator=gen).to(dev)  # the CPU generator: same batches
            total = torch.zeros((), device=dev)
            for s in range(0, n, settings.batch_size):
                idx = perm[s : s + settings.batch_size]
                loss = _loss(model, _batch(tr, idx), settings)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                total += loss.detach() * len(idx)  # no per-batch sync with the device
            model.eval()
            train_loss, val_loss = float(total) / n, _mean_loss(model, va, settings)
            plateau.step(val_loss)
            result.history.append(
                {
                    "epoch": epoch,
                    "train_loss": train_loss,
                    "val_loss": val_loss,
                    "seconds": time.perf_counter() - start,
                }
            )
            if val_loss < result.best_val_loss:
                result.best_val_loss, result.best_epoch = val_loss, epoch
                best_state = _cpu_state(model)
            if on_epoch is not None:
                on_epoch(epoch, train_loss, val_loss)
            if epoch - result.best_epoch >= settings.patience:
                result.stopped_early = True
                break
        model.to("cpu").load_state_dict(best_state)
        model.eval()
    result.seconds = time.perf_counter() - start
    return result


def _cpu_state(model: nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().to("cpu", copy=True) for k, v in model.state_dict().items()}


# --- inference -------------------------------------------------------------------------------


@under_policy
@torch.no_grad()
def embed(
    model: SwingNet | PropertyNet, t: dict[str, torch.Tensor], batch: int = 256
) -> np.ndarray:
    """Physical embeddings (N, E) of prepared tensors, in eval mode, on the model's device."""
    model.eval()
    dev = model_device(model)
    n = len(t["width"])
    parts = [
        model.embed({k: v[s : s + batch].to(dev) for k, v in t.items()}) for s in range(0, n, batch)
    ]
    return torch.cat(parts).cpu().numpy() if parts else np.zeros((0, 0), np.float32)


def model_device(model: nn.Module) -> torch.device:
    return next(model.parameters()).device


def angle_model(model: SwingNet | PropertyNet) -> SwingNet:
    """`model` as a final-angle predictor; a property net (Table II's heads) is refused."""
    if not isinstance(model, SwingNet):
        raise TypeError(f"a {type(model).__name__} predicts properties, not final angles")
    return model


@under_policy
@torch.no_grad()
def predict_angles(model: SwingNet, stats: Stats, a: Arrays) -> np.ndarray:
    """Final angles in degrees for every trial of `a` at its own width."""
    model.eval()
    t = to_tensors(a, stats, model.variant)
    dev = model_device(model)
    emb = torch.from_numpy(embed(model, t)).to(dev)
    pred = model.predict(emb, t["width"].to(dev)).cpu().numpy().astype(np.float64)
    return pred * stats.angle_std + stats.angle_mean


@under_policy
@torch.no_grad()
def predict_widths(
    model: SwingNet,
    stats: Stats,
    tilt: np.ndarray,
    shake: np.ndarray,
    widths_mm: np.ndarray,
    friction: int | None = None,
    props: np.ndarray | None = None,
) -> np.ndarray:
    """One explored object, many candidate widths: angles (K,) with one embedding pass."""
    widths_mm = np.asarray(widths_mm, dtype=np.float64).reshape(-1)
    if model.variant == "pp" and (friction is None or props is None):
        raise ValueError("the pp variant needs the object's friction and properties")
    one = Arrays(
        tilt=np.asarray(tilt, np.float32)[None],
        shake=np.asarray(shake, np.float32)[None],
        width_mm=widths_mm[:1] if len(widths_mm) else np.zeros(1),
        angle_deg=np.zeros(1),
        friction=np.array([friction or 0]),
        props=np.zeros((1, len(PROPERTIES))) if props is None else np.asarray(props)[None],
    )
    model.eval()
    emb = torch.from_numpy(embed(model, to_tensors(one, stats, model.variant)))
    w = torch.from_numpy(((widths_mm - stats.width_mean) / stats.width_std).astype(np.float32))
    dev = model_device(model)
    emb, w = emb.to(dev), w.to(dev)
    pred = model.predict(emb.expand(len(w), -1), w[:, None]).cpu().numpy().astype(np.float64)
    return pred * stats.angle_std + stats.angle_mean


@under_policy
@torch.no_grad()
def predict_properties(
    model: PropertyNet, stats: Stats, a: Arrays
) -> tuple[np.ndarray, np.ndarray]:
    """End-to-end network: properties (N, 3) in physical units and friction classes (N,)."""
    model.eval()
    t = to_tensors(a, stats, model.variant)
    emb = torch.from_numpy(embed(model, t)).to(model_device(model))
    return _decode(model.head, emb, stats)


def _decode(
    head: DisentangleHead, emb: torch.Tensor, stats: Stats
) -> tuple[np.ndarray, np.ndarray]:
    p01, logits = head(emb)
    lo, hi = np.array(stats.props_min), np.array(stats.props_max)
    return lo + p01.cpu().numpy().astype(np.float64) * (hi - lo), logits.argmax(1).cpu().numpy()


# --- Table II: the disentangle head on a frozen embedding -----------------------------------


@dataclass
class HeadModel:
    head: DisentangleHead
    emb_mean: np.ndarray
    emb_std: np.ndarray
    stats: Stats  # only props_min / props_max are used: the target scale


def fit_head(
    emb: np.ndarray, friction: np.ndarray, props: np.ndarray, settings: TrainSettings
) -> HeadModel:
    """Train the three-layer disentangle MLP on frozen embeddings (full batch, fixed epochs)."""
    mean, std = emb.mean(0), _std(emb, 0)
    x = torch.from_numpy(((emb - mean) / std).astype(np.float32))
    lo, hi = props.min(0), props.max(0)
    y = torch.from_numpy(props01(props, lo, hi).astype(np.float32))
    c = torch.from_numpy(friction.astype(np.int64))
    stats = Stats([], [], [], [], 0, 1, 0, 1, [], [], lo.tolist(), hi.tolist())
    with deterministic(settings.seed), pinned(), one_thread():
        head = DisentangleHead(x.shape[1], settings.head_hidden)
        opt = torch.optim.AdamW(
            head.parameters(), lr=settings.head_lr, weight_decay=settings.weight_decay
        )
        for _ in range(settings.head_epochs):
            p, logits = head(x)
            loss = F.mse_loss(p, y) + F.cross_entropy(logits, c)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        head.eval()
    return HeadModel(head, mean, std, stats)


@under_policy
@torch.no_grad()
def predict_head(h: HeadModel, emb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = torch.from_numpy(((emb - h.emb_mean) / h.emb_std).astype(np.float32))
    return _decode(h.head, x, h.stats)
