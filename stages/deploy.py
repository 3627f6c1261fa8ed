"""Deploy: choose the swing width for a target angle from the model's predictions.

Candidates are sampled over the width range as the recipe's `[deploy]` settings say; the
model predicts the final angle for all of them in one batch. Two strategies:
- `closest` (the paper's rule): the width whose prediction is closest to the target;
- `confident`: the width minimising |prediction - target| + risk x (ensemble spread), which
  prefers widths whose outcome is both close to the target and predictable.
Either one may first keep only the widths that keep the object: with a drop model
(`stages.drop`) and `max_drop` below 1, the candidates whose P(drop) is below it. A target
that no such width reaches within the tolerance is reported unreachable before the swing,
with the nearest safe prediction; where no width at all is safe, the least risky one is
swung. `max_drop = 1` is the paper's rule as it was.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from backends.base import Backend, BackendError, ObjectSpec, TrajectoryResult
from stages import trial
from stages.settings import Settings
from stages.trial import Exploration, TrialRecord, TrialSettings


class DeploySettings(Settings):
    candidates: int = Field(1000, ge=2, le=100_000, description="widths sampled per decision")
    sampling: Literal["uniform", "random"] = "uniform"
    width_range_mm: tuple[float, float] | None = Field(
        None, description="candidate range; default: the swing's width range"
    )
    strategy: Literal["closest", "confident"] = "closest"
    risk: float = Field(1.0, ge=0, description="weight of the ensemble spread (confident)")
    ensemble: int = Field(3, ge=1, le=32, description="models trained for the spread")
    # one lost object in twenty swings is what a lab tolerates before it stops trusting the
    # tool (decided before any drop model was fitted); 1: no width is refused (the paper's)
    max_drop: float = Field(
        0.05, gt=0, le=1, description="widths whose predicted P(drop) is not below this are out"
    )

    @model_validator(mode="after")
    def _range(self) -> DeploySettings:
        if (
            self.width_range_mm is not None
            and not 0 < self.width_range_mm[0] < self.width_range_mm[1]
        ):
            raise ValueError(f"width_range_mm must be 0 < low < high, got {self.width_range_mm}")
        return self


def candidate_widths(
    settings: DeploySettings, swing_range_mm: tuple[float, float], rng: np.random.Generator
) -> np.ndarray:
    """The widths to predict for, inside the swing's range (a wider request is clipped)."""
    lo, hi = settings.width_range_mm or swing_range_mm
    lo, hi = max(lo, swing_range_mm[0]), min(hi, swing_range_mm[1])
    if settings.sampling == "uniform":
        return np.linspace(lo, hi, settings.candidates)
    return np.sort(rng.uniform(lo, hi, settings.candidates))


@dataclass
class Decision:
    width_mm: float
    predicted_angle_deg: float
    spread_deg: float
    index: int
    reachable: bool  # False: no allowed candidate's prediction comes within the tolerance
    drop_probability: float | None = None  # the chosen width's P(drop), with a drop model
    safe_widths: int | None = None  # candidates under max_drop (None: no drop model used)


def uses_drop_model(settings: DeploySettings) -> bool:
    return settings.max_drop < 1.0


def choose(
    widths: np.ndarray,
    predictions: np.ndarray,
    target_deg: float,
    settings: DeploySettings,
    spread: np.ndarray | None = None,
    tolerance_deg: float = 15.0,
    drop: np.ndarray | None = None,
) -> Decision:
    """Pick a width. `predictions` (n,) is the mean; `spread` (n,) the ensemble std, if any;
    `drop` (n,) each width's P(drop), if the rule keeps the object (`max_drop` < 1)."""
    error = np.abs(predictions - target_deg)
    score = error
    if settings.strategy == "confident" and spread is not None:
        score = error + settings.risk * spread
    allowed = np.ones(len(widths), bool)
    if drop is not None and uses_drop_model(settings):
        allowed = drop < settings.max_drop
        if not allowed.any():  # nothing is safe: the least risky width, reported as such
            allowed = drop == drop.min()
    i = int(np.flatnonzero(allowed)[np.argmin(score[allowed])])
    return Decision(
        width_mm=float(widths[i]),
        predicted_angle_deg=float(predictions[i]),
        spread_deg=float(spread[i]) if spread is not None else 0.0,
        index=i,
        reachable=bool(error[allowed].min() <= tolerance_deg),
        drop_probability=float(drop[i]) if drop is not None else None,
        safe_widths=int((drop < settings.max_drop).sum()) if drop is not None else None,
    )


PredictAngles = Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray | None]]
PredictDrops = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@dataclass
class SwingUp:
    """One deployed swing-up: what was felt, decided and achieved."""

    target_deg: float
    widths_mm: np.ndarray
    predictions_deg: np.ndarray
    spread_deg: np.ndarray | None
    decision: Decision
    achieved_deg: float
    outcome: str
    tilt: np.ndarray
    shake: np.ndarray
    stages: dict[str, TrajectoryResult]
    record: TrialRecord | None = None  # the trial it ran (None: a swing-up made by hand)
    closed_loop: bool = False  # the recipe's feedback loop re-tightened the gripper

    @property
    def error_deg(self) -> float:
        return abs(self.achieved_deg - self.target_deg)


def run(
    backend: Backend,
    settings: TrialSettings,
    deploy_settings: DeploySettings,
    obj: ObjectSpec,
    seed: int,
    target_deg: float,
    predictor: PredictAngles,
    closed_loop: bool = False,
    drops: PredictDrops | None = None,
) -> SwingUp:
    """The trial (stages.trial) with the width chosen from its exploration: predict over the
    candidates in one batch, choose, swing. A failed grasp is a BackendError. `closed_loop`:
    the recipe's feedback loop stops the swing (stages.feedback); the width is then chosen for
    the target plus its `overshoot_deg`, where the sensor is fast enough to act at all.
    `drops`: each candidate's P(drop), for a rule that keeps the object (`max_drop` < 1)."""
    rng = np.random.default_rng([seed, 7])
    widths = candidate_widths(deploy_settings, settings.swing.width_range_mm, rng)
    chosen: list[tuple[np.ndarray, np.ndarray | None, Decision]] = []
    aim = target_deg
    fb = settings.swing.feedback  # None: stages.swing.controller refuses the closed loop
    if closed_loop and fb is not None and settings.swing.feedback_acts(fb):
        aim += fb.overshoot_deg

    def decide(explored: Exploration) -> float:
        mean, spread = predictor(explored.tilt, explored.shake, widths)
        risk = None
        if drops is not None and uses_drop_model(deploy_settings):
            risk = drops(explored.tilt, explored.shake, widths)
        decision = choose(widths, mean, aim, deploy_settings, spread, drop=risk)
        chosen.append((mean, spread, decision))
        return decision.width_mm

    loop_target = target_deg if closed_loop else None
    record = trial.run(backend, settings, obj, seed, decide, closed_loop_target_deg=loop_target)
    if not chosen:
        raise BackendError("the grasp failed: the object is not between the pads")
    mean, spread, decision = chosen[0]
    return SwingUp(
        target_deg=target_deg,
        widths_mm=widths,
        predictions_deg=mean,
        spread_deg=spread,
        decision=decision,
        achieved_deg=record.final_angle_deg,
        outcome=record.outcome,
        tilt=record.exploration.tilt,
        shake=record.exploration.shake,
        stages=record.stages,
        record=record,
        closed_loop=closed_loop,
    )
