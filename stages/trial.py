"""The trial, composed once: prepare -> grasp -> tilt -> shake -> swing -> reset.

Every caller runs a trial through `run`: collection (a random width per trial), deployment
(the width chosen from what the exploration felt) and `swingctl stage` (one stage alone after
the grasp it needs: `only`). An object that leaves the hand is an outcome, not a crash: a failed
grasp skips the rest but the reset, an object dropped in the exploration is not swung.
The result is a typed `TrialRecord`; `swingctl.data.dataset.trial_row` makes the dataset row of it.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from backends.base import (
    FIELD_COLS,
    FIELD_ROWS,
    Backend,
    ObjectSpec,
    Trajectory,
    TrajectoryResult,
    TrialState,
)
from stages import grasp, reset, shake, swing, tilt
from stages.feedback import FeedbackLog

STAGES = ("grasp", "tilt", "shake", "swing", "reset")


class TrialSettings(Protocol):
    """The stages' settings (a recipe has them all)."""

    @property
    def grasp(self) -> grasp.GraspSettings: ...
    @property
    def tilt(self) -> tilt.TiltSettings: ...
    @property
    def shake(self) -> shake.ShakeSettings: ...
    @property
    def swing(self) -> swing.SwingSettings: ...


@dataclass
class Exploration:
    """What the tilt and the shake felt (zeros for a stage that did not run)."""

    tilt: np.ndarray  # float32 (len(tilt.angles_deg), FIELD_ROWS, FIELD_COLS, 2)
    shake: np.ndarray  # float32 (shake.frames, FIELD_ROWS, FIELD_COLS, 2)
    in_hand: bool  # the object is still held after the exploration


@dataclass
class TrialRecord:
    """One trial: what it was, what it felt, where it ended."""

    trial_id: int
    object: ObjectSpec
    seed: int
    width_mm: float  # the swing's width (NaN where it was to be chosen and was not)
    final_angle_deg: float  # NaN unless the swing ran
    # ok | dropped (in the swing) | dropped_in_exploration | grasp_failed; a trial run `only`
    # up to a stage other than the swing: that stage's name
    outcome: str
    exploration: Exploration
    state: TrialState
    reached_box: bool | None = None  # None: the reset did not run
    stages: dict[str, TrajectoryResult] = field(default_factory=dict)
    feedback: FeedbackLog | None = None  # the closed loop's log, where the swing had one
    # what the robot was told, per stage that keeps it (the swing: what a fit replays)
    commands: dict[str, Trajectory] = field(default_factory=dict)


WidthChoice = Callable[[Exploration], float]


def empty_exploration(settings: TrialSettings) -> Exploration:
    shape = (FIELD_ROWS, FIELD_COLS, 2)
    return Exploration(
        tilt=np.zeros((len(settings.tilt.angles_deg), *shape), np.float32),
        shake=np.zeros((settings.shake.frames, *shape), np.float32),
        in_hand=False,
    )


def run(
    backend: Backend,
    settings: TrialSettings,
    obj: ObjectSpec,
    seed: int,
    width: float | WidthChoice,
    *,
    trial_id: int = 0,
    only: Collection[str] = STAGES,
    closed_loop_target_deg: float | None = None,
) -> TrialRecord:
    """One trial on `obj` with `seed`. `width`: the swing's width in mm, or a function that
    chooses it from the exploration (called once the object is explored, held or not).
    `only`: the stages to run besides prepare and the grasp (default: all of them).
    `closed_loop_target_deg`: swing with the recipe's feedback loop, for this target."""
    g = settings.grasp
    grip_w, force = g.width_mm / 1000.0, g.force_n
    backend.prepare(obj, seed)
    stages: dict[str, TrajectoryResult] = {}
    commands: dict[str, Trajectory] = {}
    explored = empty_exploration(settings)
    width_mm = float("nan") if callable(width) else width
    final = float("nan")
    outcome = "grasp_failed"
    log = None
    held = grasp.run(backend, g)
    stages["grasp"] = held.measured
    if held.in_hand:
        explored.in_hand = True
        if "tilt" in only:
            t = tilt.run(backend, settings.tilt, grip_w, force)
            stages["tilt"], explored.tilt = t.measured, t.fields
            explored.in_hand &= t.measured.in_hand
        if "shake" in only:
            s = shake.run(backend, settings.shake, grip_w, force)
            stages["shake"], explored.shake = s.measured, s.fields
            explored.in_hand &= s.measured.in_hand
        width_mm = width(explored) if callable(width) else width
        outcome = "dropped_in_exploration" if "swing" in only else _last(only)
        if explored.in_hand and "swing" in only:
            sw = swing.run(backend, settings.swing, width_mm, grip_w, force, closed_loop_target_deg)
            stages["swing"], log = sw.measured, sw.feedback
            if sw.command is not None:
                commands["swing"] = sw.command
            final, outcome = sw.final_angle_deg, sw.outcome
    reached = reset.run(backend) if "reset" in only else None
    return TrialRecord(
        trial_id=trial_id,
        object=obj,
        seed=seed,
        width_mm=width_mm,
        final_angle_deg=final,
        outcome=outcome,
        exploration=explored,
        state=backend.trial_state(),
        reached_box=reached,
        stages=stages,
        feedback=log,
        commands=commands,
    )


def _last(only: Collection[str]) -> str:
    """The last stage of the trial that `only` runs (the outcome of a partial trial)."""
    return [s for s in STAGES if s in only or s == "grasp"][-1]
