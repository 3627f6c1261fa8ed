"""Run folders: one trained model with everything needed to use it again.

    RUN/config.json   variant, split, settings, normalisation stats, dataset fingerprint,
                      input shapes, training summary
    RUN/model.pt      the state dict only
    RUN/curves.csv    epoch, train_loss, val_loss, seconds

Weights are a plain state dict written by `torch.save` and read with
`torch.load(weights_only=True)`: that loader only rebuilds tensors and plain containers and
refuses any other pickled object, so a run folder from elsewhere cannot execute code. (No
extra dependency, unlike safetensors; unlike .npz it keeps dtypes and names exactly.)
A folder is written under a temporary name and renamed into place: complete or absent.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch
from pydantic import ValidationError

from backends.base import FIELD_COLS, FIELD_ROWS
from stages.models import PropertyNet, SwingNet, build_model
from stages.numerics import policy_name
from stages.train import FitResult, Stats, TrainSettings, predict_widths
from stages.variants import VARIANTS
from swingctl.common.errors import UserError
from swingctl.data.dataset import Dataset, read_json

FORMAT = "swingctl-run"
# 2: the tilt encoder reads the three angles' fields (6 channels; 1 read 20/45 minus 0, 4)
FORMAT_VERSION = 2
CONFIG = "config.json"
WEIGHTS = "model.pt"
CURVES = "curves.csv"
TILT_SHAPE = [3, FIELD_ROWS, FIELD_COLS, 2]


def dataset_fingerprint(data: Dataset) -> str:
    """A hash of which trials, widths and angles a model saw: ties a run to its dataset."""
    h = hashlib.sha256()
    for name in ("trial_id", "object_id", "width_mm", "final_angle_deg"):
        col = data[name]
        h.update(("\n".join(col.tolist())).encode() if col.dtype == object else col.tobytes())
    return h.hexdigest()[:16]


def dataset_info(data: Dataset) -> dict[str, Any]:
    return {
        "fingerprint": dataset_fingerprint(data),
        "trials": len(data),
        "objects": len(set(data["object_id"].tolist())),
        "shake_frames": int(data.shake.shape[1]),
        "root": str(data.root),
    }


def make_config(
    variant: str,
    split: str,
    settings: TrainSettings,
    data: Dataset,
    fit: FitResult,
    split_sizes: dict[str, Any],
) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "variant": variant,
        "split": split,
        "settings": settings.model_dump(mode="json"),
        "stats": fit.stats.to_dict(),
        "dataset": dataset_info(data),
        "inputs": {
            "tilt": TILT_SHAPE,
            "shake": [int(data.shake.shape[1]), FIELD_ROWS, FIELD_COLS, 2],
        },
        "split_sizes": split_sizes,
        "numerics": numerics_policy(),
        "training": {
            "epochs": len(fit.history),
            "best_epoch": fit.best_epoch,
            "best_val_loss": fit.best_val_loss,
            "stopped_early": fit.stopped_early,
            "seconds": round(fit.seconds, 3),
        },
    }


def numerics_policy() -> str:
    """The numerics policy a run is trained under (`stages.numerics`): its bits depend on it."""
    return policy_name()


def identity(config: dict[str, Any], *, numerics: bool = True) -> tuple:
    """What makes two runs the same run (timings aside): retraining it reproduces it. A run
    of another numerics policy (or of none: before it existed) trained other bits, so it is
    not reused; `numerics=False`: the same run otherwise (retraining it in place is fine)."""
    return (
        config.get("variant"),
        config.get("split"),
        json.dumps(config.get("settings"), sort_keys=True),
        config.get("dataset", {}).get("fingerprint"),
        config.get("numerics") if numerics else None,
    )


def read_config(run_dir: Path) -> dict[str, Any]:
    path = Path(run_dir) / CONFIG
    config = read_json(path, "run config", f"{run_dir}: not a swingctl run folder (no {CONFIG})")
    if not isinstance(config, dict) or config.get("format") != FORMAT:
        raise UserError(f"{path}: not a swingctl run config")
    if config.get("format_version") != FORMAT_VERSION:
        raise UserError(
            f"{path}: run format {config.get('format_version')!r}, "
            f"this swingctl reads {FORMAT_VERSION}: train the run again"
        )
    return config


def check_target(run_dir: Path, config: dict[str, Any], force: bool) -> None:
    """Refuse to replace a folder that holds anything but this very run, unless forced."""
    run_dir = Path(run_dir)
    if force or not run_dir.exists() or (run_dir.is_dir() and not any(run_dir.iterdir())):
        return
    if not run_dir.is_dir():
        raise UserError(f"{run_dir} exists and is not a folder")
    try:
        old = read_config(run_dir)
    except UserError:
        raise UserError(
            f"{run_dir} exists and is not this run; pass --force to replace it"
        ) from None
    if identity(old, numerics=False) != identity(config, numerics=False):
        raise UserError(
            f"{run_dir} holds a different run (variant {old.get('variant')}, split "
            f"{old.get('split')}); pass --force to replace it"
        )


def save_run(
    run_dir: Path, model: torch.nn.Module, config: dict[str, Any], history: list[dict]
) -> None:
    """Write the run folder atomically (a reader sees the old run or the new one)."""
    run_dir = Path(run_dir)
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=run_dir.parent, prefix=f".{run_dir.name}."))
    try:
        buf = io.BytesIO()
        torch.save(model.state_dict(), buf)
        (tmp / WEIGHTS).write_bytes(buf.getvalue())
        config = {**config, "weights_sha256": hashlib.sha256(buf.getvalue()).hexdigest()}
        (tmp / CONFIG).write_text(json.dumps(config, indent=2, sort_keys=True) + "\n")
        with open(tmp / CURVES, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=["epoch", "train_loss", "val_loss", "seconds"])
            w.writeheader()
            w.writerows(history)
        old = None
        if run_dir.exists():
            old = run_dir.with_name(f".{run_dir.name}.old-{tmp.name[-8:]}")
            run_dir.rename(old)
        tmp.rename(run_dir)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def load_run(
    run_dir: Path | str,
    *,
    variant: str | None = None,
    split: str | None = None,
    shake_frames: int | None = None,
) -> tuple[SwingNet | PropertyNet, dict[str, Any]]:
    """Rebuild a trained model; `variant`, `split`, `shake_frames` say what the caller expects."""
    run_dir = Path(run_dir)
    config = read_config(run_dir)
    got = config.get("variant")
    if got not in VARIANTS:
        raise UserError(f"{run_dir}: unknown variant {got!r} in {CONFIG}")
    if variant is not None and got != variant:
        raise UserError(f"{run_dir} holds a {got!r} model, not the {variant!r} one expected")
    if split is not None and config.get("split") != split:
        raise UserError(
            f"{run_dir} was trained on the {config.get('split')!r} split, not {split!r}"
        )
    frames = config.get("inputs", {}).get("shake", [None])[0]
    if shake_frames is not None and frames != shake_frames:
        raise UserError(f"{run_dir} expects {frames} shake frames, the data has {shake_frames}")
    try:
        settings = TrainSettings(**config["settings"])
        Stats.from_dict(config["stats"])  # validated here; `predict` rebuilds it
    except (KeyError, TypeError, ValidationError) as exc:
        raise UserError(f"{run_dir}: {CONFIG} lacks valid settings or stats ({exc})") from None
    model = build_model(got, settings.dims())
    try:
        state = torch.load(run_dir / WEIGHTS, map_location="cpu", weights_only=True)
        model.load_state_dict(state, strict=True)
    except FileNotFoundError:
        raise UserError(f"{run_dir}: no {WEIGHTS}") from None
    except Exception as exc:  # corrupt file, foreign pickle, or shapes of another model
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UserError(f"{run_dir}: weights do not fit a {got!r} model ({first})") from None
    model.eval()
    return model, config


def predict(
    model: SwingNet,
    config: dict[str, Any],
    tilt: np.ndarray,
    shake: np.ndarray,
    widths_mm: np.ndarray,
) -> np.ndarray:
    """Predicted final angles (deg) of one explored object at each candidate width.

    `tilt` (3, 12, 14, 2), `shake` (T, 12, 14, 2) as the dataset stores them; the embedding is
    computed once and the widths go through the predictor as one batch.
    """
    if not isinstance(model, SwingNet) or model.variant == "pp":
        raise UserError(f"a {config.get('variant')!r} model cannot choose widths from touch")
    tilt, shake = np.asarray(tilt), np.asarray(shake)
    want_shake = tuple(config["inputs"]["shake"])
    if tilt.shape != tuple(TILT_SHAPE) or shake.shape != want_shake:
        raise UserError(
            f"the model expects tilt {tuple(TILT_SHAPE)} and shake {want_shake}, "
            f"got {tilt.shape} and {shake.shape}"
        )
    return predict_widths(model, Stats.from_dict(config["stats"]), tilt, shake, widths_mm)


def predict_ensemble(
    runs: list[tuple[SwingNet, dict[str, Any]]],
    tilt: np.ndarray,
    shake: np.ndarray,
    widths_mm: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Mean and spread (std) of the predictions of several runs (e.g. K training seeds)."""
    preds = np.stack([predict(m, c, tilt, shake, widths_mm) for m, c in runs])
    return preds.mean(0), preds.std(0)


def member_dirs(path: Path | str) -> list[Path]:
    """A run folder as a one-member ensemble, or every run folder directly inside `path`."""
    path = Path(path)
    if (path / CONFIG).is_file():
        return [path]
    members = sorted(p for p in path.iterdir() if (p / CONFIG).is_file()) if path.is_dir() else []
    if not members:
        raise UserError(f"{path}: neither a run folder nor a folder of run folders")
    return members


def load_ensemble(path: Path | str, **expect: Any) -> list[tuple[SwingNet | PropertyNet, dict]]:
    """A run folder as a one-member ensemble, or every run folder directly inside `path`."""
    members = member_dirs(path)
    if len(members) == 1 and members[0] == Path(path):
        return [load_run(members[0], **expect)]
    runs = [load_run(p, **expect) for p in members]
    kinds = {(c["variant"], c["split"], c["dataset"].get("fingerprint")) for _, c in runs}
    if len(kinds) > 1:
        raise UserError(f"{path}: ensemble members differ in variant, split or dataset")
    return runs
