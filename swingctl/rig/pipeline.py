"""The pipeline runner: plans the trials of a recipe and runs each (stages.trial) as a row.

A trial is grasp -> tilt -> shake -> swing -> reset on one object with one seed. Every
trial's randomness (its grasp offset, its actuation noise, its width) comes from its own seed,
derived from the recipe's seed and the trial's id, so a trial's result does not depend on
which worker ran it or on what ran before: `--workers N` and `--resume` give the same data.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from backends.base import Backend, ObjectSpec, TrajectoryResult
from stages.trial import run as trial_run
from swingctl.config.recipe import Recipe
from swingctl.data.dataset import trial_row

CHUNK_TRIALS = 25  # trials per shard: the unit of parallel work and of resume


@dataclass(frozen=True)
class TrialSpec:
    trial_id: int
    object: ObjectSpec
    seed: int
    width_mm: float


def trial_seed(recipe_seed: int, trial_id: int) -> int:
    return int(np.random.SeedSequence([recipe_seed, trial_id]).generate_state(1)[0])


def plan(recipe: Recipe, trials_per_object: int | None = None) -> list[TrialSpec]:
    """Every trial of the recipe, in trial-id order; the width is uniform over the range."""
    n = trials_per_object or recipe.trials_per_object
    lo, hi = recipe.swing.width_range_mm
    specs = []
    for i, obj in enumerate(recipe.object_specs()):
        for k in range(n):
            tid = i * n + k
            seed = trial_seed(recipe.seed, tid)
            width = float(np.random.default_rng([seed, 1]).uniform(lo, hi))
            specs.append(TrialSpec(tid, obj, seed, round(width, 4)))
    return specs


def chunks(trials: list[TrialSpec], trials_per_object: int) -> list[tuple[int, list[TrialSpec]]]:
    """Group the trials of each object into chunks of up to CHUNK_TRIALS; chunk ids are stable
    (they follow from trial ids), so a resumed run finds the same chunks."""
    per_object = -(-trials_per_object // CHUNK_TRIALS)
    by_chunk: dict[int, list[TrialSpec]] = {}
    for t in trials:
        obj, k = divmod(t.trial_id, trials_per_object)
        by_chunk.setdefault(obj * per_object + k // CHUNK_TRIALS, []).append(t)
    return sorted(by_chunk.items())


@dataclass
class TrialResult:
    row: dict
    stages: dict[str, TrajectoryResult] = field(default_factory=dict)


def run_trial(backend: Backend, recipe: Recipe, trial: TrialSpec) -> TrialResult:
    """One trial end to end (stages.trial), as the dataset's row and the stages' signals."""
    record = trial_run(
        backend, recipe, trial.object, trial.seed, trial.width_mm, trial_id=trial.trial_id
    )
    return TrialResult(trial_row(record), record.stages)
