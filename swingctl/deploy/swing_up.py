"""Deploying a trained model: the swing-up of one object, and Table III over the unseen ones.

A predictor is built from a run folder (one model: the paper's closest-prediction rule) or a
folder of run folders (an ensemble of training seeds: its spread feeds the `confident`
strategy). Everything that can be refused is refused before the robot moves.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from backends.base import ObjectSpec
from stages import deploy
from swingctl.common.errors import UserError
from swingctl.config import recipe as recipes
from swingctl.config.recipe import Recipe
from swingctl.data.dataset import trial_row
from swingctl.deploy import drop
from swingctl.learn import runs as checkpoint
from swingctl.record.recording import Recorder
from swingctl.rig.pipeline import trial_seed

TOUCH_VARIANTS = ("none", "tilt", "shake", "combined")  # variants that choose widths from touch
TARGETS_DEG = (45.0, 90.0, 135.0, 180.0)
PAPER_TABLE3_MEAN_DEG = 17.2
DEPLOY_SEED_OFFSET = 1_000_003  # deploy trials never reuse a collected trial's seed


def check_sensor(r: Recipe, why: str) -> None:
    """`why` (an option) needs the recipe's feedback sensor: refused where it has none."""
    if r.swing.feedback is None:
        raise UserError(
            f"{why} needs a feedback sensor: recipe {r.name!r} has no [swing.feedback] table"
        )


def check_target_angle(target_deg: float) -> None:
    if not 0.0 <= target_deg <= 200.0:
        raise UserError(f"target {target_deg:g} deg is outside 0-200 deg (the paper's range)")


@dataclass
class Predictor:
    """The models behind a decision: one run, or several (an ensemble), each with its folder
    (where its drop model is kept)."""

    runs: list[tuple[Any, dict]]
    path: Path
    dirs: list[Path]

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

    def drop_probability(self, tilt: np.ndarray, shake: np.ndarray, widths: np.ndarray):
        """P(drop) at each width: the members' drop models, averaged."""
        return np.mean(
            [
                drop.drop_probability(model, config, d, tilt, shake, widths)
                for (model, config), d in zip(self.runs, self.dirs, strict=True)
            ],
            axis=0,
        )

    @property
    def members(self) -> list[tuple[Any, dict, Path]]:
        return [(m, c, d) for (m, c), d in zip(self.runs, self.dirs, strict=True)]


def load_predictor(path: Path, variant: str | None = None, device: str = "cpu") -> Predictor:
    """The run (or ensemble) at `path`, its models on `device` (checkpoints load on the CPU)."""
    if not path.exists():
        raise UserError(f"{path}: no such run folder")
    runs = checkpoint.load_ensemble(path)
    dirs = checkpoint.member_dirs(path)
    for model, _ in runs:
        model.to(device)
    got = runs[0][1]["variant"]
    if variant is not None and got != variant:
        raise UserError(f"{path} holds a {got!r} model, not {variant!r}")
    if got not in TOUCH_VARIANTS:
        raise UserError(f"{path} holds a {got!r} model, which cannot choose a swing width")
    return Predictor(runs, path, dirs)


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
    closed_loop: bool = False,
) -> deploy.SwingUp:
    frames = predictor.config["inputs"]["shake"][0]
    if frames != r.shake.frames:
        raise UserError(
            f"the model expects {frames} shake frames, the recipe makes {r.shake.frames}"
        )
    if closed_loop:
        check_sensor(r, "--closed-loop")
    return deploy.run(
        backend, r, settings or r.deploy, obj, seed, target_deg, predictor, closed_loop,
        drops=predictor.drop_probability,
    )  # fmt: skip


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
        "drop_probability": None if d.drop_probability is None else round(d.drop_probability, 4),
        "safe_widths": d.safe_widths,
    } | feedback_dict(up)


def feedback_dict(up: deploy.SwingUp) -> dict[str, Any]:
    """What the closed loop did (empty for an open-loop swing)."""
    log = up.record.feedback if up.record is not None else None
    if not up.closed_loop or log is None:
        return {}
    return {
        "closed_loop": True,
        "retightened_s": None if log.fired_s is None else round(log.fired_s, 4),
        "retighten_reason": log.reason,
        "sensor_readings": len(log.readings),
    }


BEYOND_MODEL = "beyond the model's predictions"
BEYOND_DATA = "beyond what the training data reached"
BEYOND_SAFE = "beyond the widths that keep the object"


@functools.cache
def _training_ranges(root: str, unseen: tuple[str, ...]) -> dict[str, tuple[float, float]]:
    """(lowest, highest) final angle of the swings that ended in hand in a dataset's training
    objects (the unseen test objects left out): per object id and per handle material."""
    from swingctl.data.dataset import read_table

    try:
        t = read_table(Path(root), columns=["object_id", "friction", "final_angle_deg", "outcome"])
    except UserError:
        return {}
    cols = {c: np.asarray(t.column(c).to_pylist()) for c in t.column_names}
    keep = (cols["outcome"] == "ok") & ~np.isin(cols["object_id"], list(unseen))
    out: dict[str, tuple[float, float]] = {}
    for key in ("object_id", "friction"):
        for k in np.unique(cols[key][keep]):
            a = cols["final_angle_deg"][keep & (cols[key] == k)].astype(float)
            out[str(k)] = (float(a.min()), float(a.max()))
    return out


def reach(up: deploy.SwingUp, obj: ObjectSpec, predictor: Predictor) -> dict[str, Any]:
    """Why a target is unreachable: beyond what the model predicts for this object anywhere in
    the width range, or beyond what the object (an unseen one: its material's training objects)
    reached in the training data, which no model can promise."""
    lo, hi = float(np.min(up.predictions_deg)), float(np.max(up.predictions_deg))
    out: dict[str, Any] = {"predicted_range_deg": [round(lo, 1), round(hi, 1)]}
    root = predictor.config.get("dataset", {}).get("root")
    unseen: tuple[str, ...] = ()
    manifest = Path(str(root)) / "manifest.json"
    if predictor.config.get("split") == "unseen" and manifest.is_file():
        recipe = json.loads(manifest.read_text()).get("recipe", {})
        unseen = tuple(recipe.get("splits", {}).get("unseen_test_objects", ()))
    ranges = _training_ranges(str(root), unseen) if root else {}
    key, of = (
        (obj.object_id, "this object")
        if obj.object_id in ranges
        else (obj.material, f"the {obj.material} training objects")
    )
    span = ranges.get(key)
    out["training_range_deg"] = [round(span[0], 1), round(span[1], 1)] if span else None
    out["training_range_of"] = of if span else None
    if up.decision.reachable:
        out["unreachable_because"] = None
    elif up.decision.safe_widths is not None and _reached_unfiltered(up):
        out["unreachable_because"] = BEYOND_SAFE
    elif span is not None and not span[0] <= up.target_deg <= span[1]:
        out["unreachable_because"] = BEYOND_DATA
    else:
        out["unreachable_because"] = BEYOND_MODEL
    return out


def _reached_unfiltered(up: deploy.SwingUp, tolerance_deg: float = 15.0) -> bool:
    """Some width, safe or not, is predicted within the tolerance of the target."""
    return bool(np.abs(up.predictions_deg - up.target_deg).min() <= tolerance_deg)


def unreachable_message(
    target: float, obj: ObjectSpec, why: dict[str, Any], up: deploy.SwingUp | None = None
) -> str:
    lo, hi = why["predicted_range_deg"]
    text = f"target {target:g} deg looks unreachable for {obj.object_id}: "
    if why["unreachable_because"] == BEYOND_SAFE and up is not None:
        d = up.decision
        return text + (
            f"no width whose predicted P(drop) is under the recipe's max_drop reaches it; the "
            f"nearest safe prediction, {d.predicted_angle_deg:.0f} deg at {d.width_mm:.1f} mm "
            f"(P(drop) {d.drop_probability:.2f}), is what it swings"
        )
    if why["unreachable_because"] == BEYOND_DATA:
        a, b = why["training_range_deg"]
        return text + (
            f"{BEYOND_DATA} for {why['training_range_of']} ({a:.0f}-{b:.0f} deg); "
            f"the model predicts {lo:.0f}-{hi:.0f} deg over the width range"
        )
    seen = ""
    if why["training_range_deg"] is not None:
        a, b = why["training_range_deg"]
        seen = f", though {why['training_range_of']} reached {a:.0f}-{b:.0f} deg in training"
    return text + f"{BEYOND_MODEL} ({lo:.0f}-{hi:.0f} deg over the width range){seen}"


def log_swing(rec: Recorder, up: deploy.SwingUp, trial_id: int) -> None:
    """The swing-up in the recording: its trial (as the dataset's row) and its decision."""
    if up.record is not None:
        rec.log_trial(trial_row(replace(up.record, trial_id=trial_id)), up.stages)
    log_decision(rec, up, trial_id)
    log_feedback(rec, up, trial_id)


def log_feedback(rec: Recorder, up: deploy.SwingUp, trial_id: int) -> None:
    """deploy/feedback/...: on the `swing_time` timeline (from the swing's start), the loop's
    estimated angle and velocity beside the true ones (where the backend knows them), the
    predicted stop and its uncertainty, each sensor reading, and the re-tightening instant."""
    log = up.record.feedback if up.record is not None else None
    if not rec.enabled or log is None or not log.time_s:
        return
    import rerun as rr

    def send(entity: str, times: np.ndarray, values: np.ndarray) -> None:
        idx = [
            rr.TimeColumn("swing_time", duration=times),
            rr.TimeColumn("trial", sequence=np.full(len(times), trial_id)),
        ]
        rec.send_columns(entity, idx, rr.Scalars.columns(scalars=values))

    t = np.asarray(log.time_s)
    send("deploy/feedback/angle/estimated", t, np.rad2deg(log.angle_rad))
    send("deploy/feedback/velocity/estimated", t, np.rad2deg(log.velocity_rad_s))
    send("deploy/feedback/predicted_stop", t, np.rad2deg(log.stop_rad))
    send("deploy/feedback/predicted_stop_sd", t, np.rad2deg(log.stop_std_rad))  # the gate's
    if log.readings:
        rt = np.array([r.true_at_s for r in log.readings])
        send("deploy/feedback/angle/reading", rt, np.rad2deg([r.angle_rad for r in log.readings]))
    swing = up.stages.get("swing")
    if swing is not None and np.isfinite(swing.object_angle).all():
        true = np.rad2deg(swing.object_angle)
        send("deploy/feedback/angle/true", swing.time_s, true)
        send("deploy/feedback/velocity/true", swing.time_s, np.gradient(true, swing.time_s))
    rec.set_time("trial", sequence=trial_id)
    rec.set_time("swing_time", seconds=log.fired_s or float(t[-1]))
    text = (
        f"re-tightened at {log.fired_s * 1000:.0f} ms ({log.reason})"
        if log.fired_s is not None
        else f"left to the open loop ({log.reason})"
    )
    rec.log("deploy/feedback/retighten", rr.TextLog(text))


def log_decision(rec: Recorder, up: deploy.SwingUp, trial_id: int) -> None:
    """deploy/plot: predicted angle over the candidate widths (and the ensemble's spread), the
    target, the choice and the result, as a chart; deploy/... scalars per trial."""
    if not rec.enabled:
        return
    from swingctl.record.recording import log_xy_plot

    d = up.decision
    rec.set_time("trial", sequence=trial_id)
    w = np.asarray(up.widths_mm, float)
    lines = {
        "predicted": (w, up.predictions_deg),
        "target": (w[[0, -1]], np.full(2, up.target_deg)),
    }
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


def design_objects(r: Recipe) -> list[ObjectSpec]:
    """The objects the closed loop is designed on: every third training object (no test one)."""
    return r.training_specs()[::3]


def design_swings(r: Recipe) -> Iterator[tuple[ObjectSpec, float, int]]:
    """(object, target, seed) of the design swings: each of `design_objects` at each target
    once, the k-th swing with Table III's k-th seed."""
    k = 0
    for obj in design_objects(r):
        for target in TARGETS_DEG:
            yield obj, target, deploy_seed(r, k)
            k += 1


# --- `swingctl swing`: one deployed swing-up, refused before the robot moves if it must be ---


def prepare(
    run: Path,
    target: float,
    recipe: Path | None,
    variant: str | None,
    device: str,
    closed_loop: bool,
) -> tuple[Predictor, Recipe]:
    """Everything refused before the robot moves: the target, the run, the recipe, the sensor."""
    check_target_angle(target)
    predictor = load_predictor(run, variant, device=device)
    r = recipe_of(predictor, recipe)
    if closed_loop:
        check_sensor(r, "--closed-loop")
    return predictor, r


def pick_object(r: Recipe, object_id: str | None):
    """The object asked for, else the first unseen test object, else the recipe's first."""
    if object_id:
        return r.object(object_id)
    return r.object((r.splits.unseen_test_objects or [r.object_specs()[0].object_id])[0])


def run_swing(
    r: Recipe,
    predictor: Predictor,
    obj,
    target: float,
    seed: int,
    backend: str,
    strategy: str | None,
    closed_loop: bool,
    rec,
) -> tuple[dict[str, Any], str | None]:
    """The swing-up on `backend`, logged to `rec`; its result, and why the target looks
    unreachable (None when it does not): the command shows it as a warning."""
    from swingctl.rig.factory import make_backend

    settings = r.deploy if strategy is None else r.deploy.model_copy(update={"strategy": strategy})
    with make_backend(r, backend) as robot:
        up = swing_up(robot, r, obj, seed, target, predictor, settings, closed_loop)
    why = reach(up, obj, predictor)
    result = result_dict(up, obj, settings.strategy) | why
    result |= {
        "variant": predictor.variant,
        "seed": seed,
        "recording": str(rec.path) if rec.path else None,
    }
    with rec:
        log_swing(rec, up, 0)
    warning = None if up.decision.reachable else unreachable_message(target, obj, why, up)
    return result, warning
