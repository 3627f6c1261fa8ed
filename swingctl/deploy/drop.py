"""A run's drop model (`stages.drop`): fitted on its dataset's swung trials, kept beside it.

It is fitted on the trials of the run's training objects, every one that was swung, in hand
or dropped (the unseen test objects never: their trials only measure its calibration), on the
frozen embedding of the run's own model, and written to RUN/drop.json (plain JSON, keyed by
the dataset's fingerprint) the first time a swing-up needs it: training is not slowed, a run
folder from before the drop model gains one, and every later swing-up reuses it.
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from stages.drop import DropModel, fit_drop, reliability
from stages.models import SwingNet
from stages.train import Arrays, Stats, embed, to_tensors
from swingctl.common.errors import UserError
from swingctl.data.dataset import Dataset, atomic_write_bytes, load
from swingctl.learn.train import to_arrays

DROP_FILE = "drop.json"
# 2: Newton's steps backtrack (format 1's could diverge on few drops: a bias of -1e11, every
# P(drop) 0); a file of another format is fitted again
DROP_FORMAT = 2
SWUNG = ("ok", "dropped")  # a trial whose swing ran: in hand at its end, or not


def _dataset(config: dict[str, Any], run_dir: Path) -> tuple[Dataset, set[str]]:
    root = Path(config["dataset"]["root"])
    if not (root / "manifest.json").is_file():
        raise UserError(
            f"{run_dir}: its drop model needs the run's dataset, and {root} is gone "
            "(set [deploy] max_drop = 1 for the paper's rule without it)"
        )
    data = load(root)
    unseen = set(data.manifest.get("recipe", {}).get("splits", {}).get("unseen_test_objects", []))
    return data, unseen


def _embedding(model: SwingNet, config: dict[str, Any], a: Arrays) -> np.ndarray:
    return embed(model, to_tensors(a, Stats.from_dict(config["stats"]), model.variant))


def _width(config: dict[str, Any], width_mm: np.ndarray) -> np.ndarray:
    stats = config["stats"]
    return (np.asarray(width_mm, np.float64) - stats["width_mean"]) / stats["width_std"]


def drop_model(model: SwingNet, config: dict[str, Any], run_dir: Path) -> DropModel:
    """The run's drop model: read from RUN/drop.json, or fitted and written there."""
    path = run_dir / DROP_FILE
    key = config["dataset"].get("fingerprint")
    if path.is_file():
        saved = json.loads(path.read_text())
        if saved.get("fingerprint") == key and saved.get("format") == DROP_FORMAT:
            return DropModel.from_dict(saved["model"])
    data, unseen = _dataset(config, run_dir)
    train = np.isin(data["outcome"], SWUNG) & ~np.isin(data["object_id"], sorted(unseen))
    part = data.subset(train)
    if len(part) == 0:
        raise UserError(f"{run_dir}: no swung trial of a training object to fit a drop model")
    a = to_arrays(part)
    fitted = fit_drop(
        _embedding(model, config, a), _width(config, a.width_mm), part["outcome"] == "dropped"
    )
    payload = {
        "format": DROP_FORMAT,
        "fingerprint": key,
        "variant": config["variant"],
        "model": fitted.to_dict(),
    }
    with contextlib.suppress(OSError):  # a read-only run folder: fitted again next time
        atomic_write_bytes(path, json.dumps(payload).encode())
    return fitted


def drop_probability(
    model: SwingNet,
    config: dict[str, Any],
    run_dir: Path,
    tilt: np.ndarray,
    shake: np.ndarray,
    widths_mm: np.ndarray,
) -> np.ndarray:
    """P(drop) of one explored object at each candidate width."""
    n_props = len(config["stats"]["props_mean"])
    one = Arrays(
        tilt=np.asarray(tilt, np.float32)[None],
        shake=np.asarray(shake, np.float32)[None],
        width_mm=np.zeros(1),
        angle_deg=np.zeros(1),
        friction=np.zeros(1, np.int64),
        props=np.zeros((1, n_props)),
    )
    emb = _embedding(model, config, one)[0]
    return drop_model(model, config, run_dir).probability(emb, _width(config, widths_mm))


def calibration(
    members: list[tuple[SwingNet, dict[str, Any], Path]], objects: list[str]
) -> dict[str, Any]:
    """How well the (ensemble's mean) P(drop) matched what happened on the collected trials of
    `objects` (the unseen test objects, which no drop model saw): reliability per bin of the
    prediction, the Brier score, and the base rate's Brier score beside it."""
    model, config, run_dir = members[0]
    data, _ = _dataset(config, run_dir)
    held = data.subset(np.isin(data["outcome"], SWUNG) & np.isin(data["object_id"], objects))
    if len(held) == 0:
        return {"trials": 0}
    a = to_arrays(held)
    probs = []
    for m, c, d in members:
        probs.append(drop_model(m, c, d).probability(_embedding(m, c, a), _width(c, a.width_mm)))
    p = np.mean(probs, axis=0)
    dropped = (held["outcome"] == "dropped").astype(np.float64)
    base = drop_model(model, config, run_dir)
    base_rate = base.drops / max(1, base.trials)
    return {
        "trials": len(held),
        "drops": int(dropped.sum()),
        "brier": float(np.mean((p - dropped) ** 2)),
        "brier_base_rate": float(np.mean((base_rate - dropped) ** 2)),
        "bins": reliability(p, dropped),
    }
