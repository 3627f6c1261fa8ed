"""Deploying a trained model: the swing-up of one object, and Table III over the unseen ones.

A predictor is built from a run folder (one model: the paper's closest-prediction rule) or a
folder of run folders (an ensemble of training seeds: its spread feeds the `confident`
strategy). Everything that can be refused is refused before the robot moves.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from backends.base import ObjectSpec
from stages import deploy
from swingctl import checkpoint
from swingctl import recipe as recipes
from swingctl.errors import UserError
from swingctl.pipeline import trial_seed
from swingctl.recipe import Recipe
from swingctl.recording import Recorder

TOUCH_VARIANTS = ("none", "tilt", "shake", "combined")  # variants that choose widths from touch
TARGETS_DEG = (45.0, 90.0, 135.0, 180.0)
PAPER_TABLE3_MEAN_DEG = 17.2
DEPLOY_SEED_OFFSET = 1_000_003  # deploy trials never reuse a collected trial's seed


def check_target(target_deg: float) -> None:
    if not 0.0 <= target_deg <= 200.0:
        raise UserError(f"target {target_deg:g} deg is outside 0-200 deg (the paper's range)")


@dataclass
class Predictor:
    """The models behind a decision: one run, or several (an ensemble)."""

    runs: list[tuple[Any, dict]]
    path: Path

    @property
    def variant(self) -> str:
        return self.runs[0][1]["variant"]

    @property
    def config(self) -> dict:
        return self.runs[0][1]

    def __call__(self, tilt: np.ndarray, shake: np.ndarray, widths: np.ndarray):
        if len(self.runs) == 1:
            model, config = self.runs[0]
            return checkpoint.predict(model, config, tilt, shake, widths), None
        return checkpoint.predict_ensemble(self.runs, tilt, shake, widths)


def load_predictor(path: Path, variant: str | None = None) -> Predictor:
    if not path.exists():
        raise UserError(f"{path}: no such run folder")
    runs = checkpoint.load_ensemble(path)
    got = runs[0][1]["variant"]
    if variant is not None and got != variant:
        raise UserError(f"{path} holds a {got!r} model, not {variant!r}")
    if got not in TOUCH_VARIANTS:
        raise UserError(f"{path} holds a {got!r} model, which cannot choose a swing width")
    return Predictor(runs, path)


def recipe_of(predictor: Predictor, recipe_path: Path | None) -> Recipe:
    """The recipe given, or the one that collected the model's training data."""
    if recipe_path is not None:
        return recipes.load(recipe_path)
    manifest = Path(predictor.config["dataset"]["root"]) / "manifest.json"
    if not manifest.is_file():
        raise UserError(f"{predictor.path}: its dataset is gone; pass --recipe")
    return recipes.from_dict(json.loads(manifest.read_text())["recipe"], str(manifest))


def swing_up(
    backend,
    r: Recipe,
    obj: ObjectSpec,
    seed: int,
    target_deg: float,
    predictor: Predictor,
    settings: deploy.DeploySettings | None = None,
) -> deploy.SwingUp:
    frames = predictor.config["inputs"]["shake"][0]
    if frames != r.shake.frames:
        raise UserError(
            f"the model expects {frames} shake frames, the recipe makes {r.shake.frames}"
        )
    return deploy.run(
        backend,
        obj,
        seed,
        target_deg,
        predictor,
        settings or r.deploy,
        grasp_settings=r.grasp,
        tilt_settings=r.tilt,
        shake_settings=r.shake,
        swing_settings=r.swing,
    )


def result_dict(up: deploy.SwingUp, obj: ObjectSpec, strategy: str) -> dict[str, Any]:
    d = up.decision
    return {
        "object_id": obj.object_id,
        "target_deg": up.target_deg,
        "strategy": strategy,
        "width_mm": round(d.width_mm, 4),
        "predicted_angle_deg": round(d.predicted_angle_deg, 3),
        "prediction_spread_deg": round(d.spread_deg, 3),
        "achieved_angle_deg": round(up.achieved_deg, 3),
        "error_deg": round(up.error_deg, 3),
        "reachable": d.reachable,
        "outcome": up.outcome,
        "candidates": int(len(up.widths_mm)),
    }


def log_decision(rec: Recorder, up: deploy.SwingUp, trial_id: int) -> None:
    """deploy/plot: predicted angle over the candidate widths (and the ensemble's spread), the
    target, the choice and the result, as a chart; deploy/... scalars per trial."""
    if not rec.enabled:
        return
    from swingctl.recording import log_xy_plot

    d = up.decision
    rec.set_time("trial", sequence=trial_id)
    w = np.asarray(up.widths_mm, float)
    lines = {"predicted": (w, up.predictions_deg), "target": (w[[0, -1]], [up.target_deg] * 2)}
    if up.spread_deg is not None:
        lines["predicted-1sd"] = (w, up.predictions_deg - up.spread_deg)
        lines["predicted+1sd"] = (w, up.predictions_deg + up.spread_deg)
    log_xy_plot(
        rec,
        "deploy/plot",
        x_range=(float(w.min()), float(w.max())),
        y_range=(0.0, 200.0),
        lines=lines,
        points={
            "chosen": (d.width_mm, d.predicted_angle_deg),
            "achieved": (d.width_mm, up.achieved_deg),
        },
        x_unit="mm",
        y_unit="deg",
    )
    for name, value in (
        ("deploy/chosen_width", d.width_mm),
        ("deploy/predicted_angle", d.predicted_angle_deg),
        ("deploy/achieved_angle", up.achieved_deg),
        ("deploy/error", up.error_deg),
    ):
        rec.scalar(name, value)


def deploy_seed(r: Recipe, k: int) -> int:
    return trial_seed(r.seed + DEPLOY_SEED_OFFSET, k)
