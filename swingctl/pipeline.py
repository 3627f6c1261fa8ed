"""The pipeline runner: composes the stages into trials and trials into a dataset.

A trial is grasp -> tilt -> shake -> swing -> reset on one object with one seed. Every
trial's randomness (its grasp offset, its actuation noise, its width) comes from its own seed,
derived from the recipe's seed and the trial's id, so a trial's result does not depend on
which worker ran it or on what ran before: `--workers N` and `--resume` give the same data.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from backends.base import Backend, ObjectSpec, TrajectoryResult
from stages import grasp, reset, shake, swing, tilt
from swingctl.recipe import Recipe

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
    """One trial end to end. An object that leaves the hand is an outcome, not a crash."""
    g, obj = recipe.grasp, trial.object
    grip_w, force = g.width_mm / 1000.0, g.force_n
    backend.prepare(obj, trial.seed)
    stages: dict[str, TrajectoryResult] = {}
    tilt_fields = np.zeros((len(recipe.tilt.angles_deg), 12, 14, 2), np.float32)
    shake_fields = np.zeros((recipe.shake.frames, 12, 14, 2), np.float32)
    final, outcome = float("nan"), "grasp_failed"
    held = grasp.run(backend, g)
    stages["grasp"] = held.measured
    if held.in_hand:
        t = tilt.run(backend, recipe.tilt, grip_w, force)
        s = shake.run(backend, recipe.shake, grip_w, force)
        stages["tilt"], stages["shake"] = t.measured, s.measured
        tilt_fields, shake_fields = t.fields, s.fields
        outcome = "dropped_in_exploration"
        if t.measured.in_hand and s.measured.in_hand:
            sw = swing.run(backend, recipe.swing, trial.width_mm, grip_w, force)
            stages["swing"] = sw.measured
            final, outcome = sw.final_angle_deg, sw.outcome
    reset.run(backend)
    state = backend.trial_state()
    row = {
        "trial_id": trial.trial_id,
        "object_id": obj.object_id,
        "seed": trial.seed,
        "friction": obj.material,
        "mu": obj.mu,
        "mass_kg": obj.mass_kg,
        "com_m": obj.com_m,
        "moi_kgm2": obj.moi_kgm2,
        "width_mm": trial.width_mm,
        "final_angle_deg": final,
        "outcome": outcome,
        "grasp_offset_mm": float(state.grasp_offset_mm),
        "contact_mu": float(state.contact_mu),
        "steps": state.steps,
        "tilt": tilt_fields,
        "shake": shake_fields,
    }
    return TrialResult(row, stages)
