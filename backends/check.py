"""A conformance check for backends, in the spirit of Gymnasium's `check_env`.

`check_backend` runs one short trial (prepare, grasp, one trajectory, reset) twice with the
same seed on a backend that `make` builds, and checks what every stage relies on:
- the lifecycle: `with` connects and gives the backend itself, `close()` may be called again,
  and every verb after it (and `connect`) is refused with a BackendError;
- shapes and units of every result: one row per sample, seconds from the trajectory's start,
  metres and radians of plausible size, one tactile reading per `tactile_at` index, each a
  float32 (FIELD_ROWS, FIELD_COLS, 2) field; a typed `TrialState`;
- the in-hand semantics: `in_hand` is a bool, the grasp holds the object, the trajectory
  (which keeps the grip) keeps it, `reset` answers whether the object reached the box;
- the same seed gives the same trial, whatever ran before: exactly (`atol=0`, the sim), or to
  `atol` on the measured motion where the robot is real time (`exact_tactile=False`: a camera's
  frames are not replayed by a seed).

A failed check raises `ConformanceError` naming what failed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from backends.base import (
    FIELD_COLS,
    FIELD_ROWS,
    Backend,
    BackendError,
    ObjectSpec,
    Trajectory,
    TrajectoryResult,
    TrialState,
)

MAX_WRIST_Z_M = 0.5  # a wrist offset beyond this is a unit error (mm for m)
MAX_WIDTH_M = 0.2
MOTION = ("wrist_z", "wrist_angle", "gripper_width")


class ConformanceError(AssertionError):
    """A backend does not behave as `backends.base.Backend` says."""


@dataclass
class TrialRun:
    grasp: TrajectoryResult
    measured: TrajectoryResult
    reached_box: bool
    state: TrialState


def _require(ok: bool, what: str) -> None:
    if not ok:
        raise ConformanceError(what)


def run_trial(
    backend: Backend,
    obj: ObjectSpec,
    seed: int,
    trajectory: Trajectory,
    width_m: float,
    force_n: float,
) -> TrialRun:
    """The short trial the check runs: prepare, grasp, the trajectory, reset."""
    backend.prepare(obj, seed)
    held = backend.grasp(width_m, force_n)
    measured = backend.execute(trajectory)
    reached = backend.reset()
    return TrialRun(held, measured, reached, backend.trial_state())


def check_result(result: TrajectoryResult, trajectory: Trajectory | None, what: str) -> None:
    """Shapes and units of one result (`trajectory`: the one it executed, if any)."""
    _require(isinstance(result, TrajectoryResult), f"{what}: not a TrajectoryResult")
    n = len(result.time_s)
    _require(n > 0, f"{what}: no samples")
    if trajectory is not None:
        _require(n == trajectory.n_samples, f"{what}: {n} samples, not {trajectory.n_samples}")
        _require(
            len(result.tactile) == len(trajectory.tactile_at),
            f"{what}: {len(result.tactile)} tactile readings for "
            f"{len(trajectory.tactile_at)} reads",
        )
    for name in ("time_s", "object_angle", *MOTION):
        a = getattr(result, name)
        _require(isinstance(a, np.ndarray) and a.shape == (n,), f"{what}: {name} is not ({n},)")
    t = result.time_s
    _require(bool(np.all(np.isfinite(t))) and t[0] >= 0, f"{what}: time_s not from the start")
    _require(bool(np.all(np.diff(t) >= 0)), f"{what}: time_s goes back")
    for name, limit in (
        ("wrist_z", MAX_WRIST_Z_M),
        ("wrist_angle", 2 * math.pi),
        ("gripper_width", MAX_WIDTH_M),
    ):
        a = getattr(result, name)
        _require(bool(np.all(np.isfinite(a))), f"{what}: {name} is not finite")
        _require(float(np.abs(a).max()) <= limit, f"{what}: {name} beyond {limit} (units?)")
    _require(bool(np.all(result.gripper_width >= 0)), f"{what}: a negative gripper width")
    angle = result.object_angle[np.isfinite(result.object_angle)]  # NaN: not measured
    _require(bool(np.all(np.abs(angle) <= 4 * math.pi)), f"{what}: object_angle not in rad")
    for k, reading in enumerate(result.tactile):
        f = reading.field
        _require(
            f.shape == (FIELD_ROWS, FIELD_COLS, 2) and f.dtype == np.float32,
            f"{what}: tactile {k} is {f.dtype} {f.shape}, not float32 "
            f"({FIELD_ROWS}, {FIELD_COLS}, 2)",
        )
        _require(bool(np.all(np.isfinite(f))), f"{what}: tactile {k} is not finite")
        if reading.frame is not None:
            _require(
                reading.frame.dtype == np.uint8 and reading.frame.ndim == 3,
                f"{what}: tactile frame {k} is not a uint8 image",
            )
    _require(type(result.in_hand) is bool, f"{what}: in_hand is not a bool")


def _same(a: TrialRun, b: TrialRun, atol: float, exact_tactile: bool) -> None:
    for stage in ("grasp", "measured"):
        ra, rb = getattr(a, stage), getattr(b, stage)
        _require(len(ra.time_s) == len(rb.time_s), f"same seed: {stage} sample counts differ")
        _require(ra.in_hand == rb.in_hand, f"same seed: {stage} in_hand differs")
        _require(len(ra.tactile) == len(rb.tactile), f"same seed: {stage} reads differ")
        for name in MOTION + (("time_s", "object_angle") if atol == 0 else ()):
            x, y = getattr(ra, name), getattr(rb, name)
            ok = np.array_equal(x, y, equal_nan=True) if atol == 0 else np.allclose(x, y, 0, atol)
            _require(bool(ok), f"same seed: {stage} {name} differs")
        if exact_tactile:
            for k, (x, y) in enumerate(zip(ra.tactile, rb.tactile, strict=True)):
                _require(np.array_equal(x.field, y.field), f"same seed: {stage} tactile {k}")
    _require(a.reached_box == b.reached_box, "same seed: reset differs")
    if atol == 0:
        _require(a.state == b.state or _nan_equal(a.state, b.state), "same seed: trial state")


def _nan_equal(a: TrialState, b: TrialState) -> bool:
    pairs = zip(a.__dict__.values(), b.__dict__.values(), strict=True)
    return all(x == y or (x != x and y != y) for x, y in pairs)


def _refused_after_close(backend: Backend, obj: ObjectSpec, trajectory: Trajectory) -> None:
    verbs: dict[str, Callable[[], object]] = {
        "connect": backend.connect,
        "prepare": lambda: backend.prepare(obj, 0),
        "grasp": lambda: backend.grasp(float(trajectory.gripper_width[0]), 1.0),
        "execute": lambda: backend.execute(trajectory),
        "reset": backend.reset,
    }
    for name, call in verbs.items():
        try:
            call()
        except BackendError:
            continue
        raise ConformanceError(f"{name} after close() was not refused with a BackendError")


def check_backend(
    make: Callable[[], Backend],
    obj: ObjectSpec,
    trajectory: Trajectory,
    *,
    width_m: float,
    force_n: float,
    seed: int = 0,
    atol: float = 0.0,
    exact_tactile: bool = True,
) -> TrialRun:
    """Run the checks on a backend that `make` builds (not yet connected); returns the first
    trial. `trajectory` must keep the grip (the object stays in hand along it)."""
    backend = make()
    _require(isinstance(backend, Backend), "not a backends.base.Backend")
    with backend as entered:
        _require(entered is backend, "`with` did not give the backend itself")
        first = run_trial(backend, obj, seed, trajectory, width_m, force_n)
        check_result(first.grasp, None, "grasp")
        check_result(first.measured, trajectory, "execute")
        _require(first.grasp.in_hand, "the grasp did not hold the object (in_hand False)")
        _require(first.measured.in_hand, "a trajectory that keeps the grip lost the object")
        _require(type(first.reached_box) is bool, "reset did not answer a bool")
        _require(isinstance(first.state, TrialState), "trial_state is not a TrialState")
        _require(
            isinstance(first.state.steps, int) and first.state.steps >= 0,
            "trial_state.steps is not a count",
        )
        other = run_trial(backend, obj, seed + 1, trajectory, width_m, force_n)
        check_result(other.measured, trajectory, "execute (another seed)")
        again = run_trial(backend, obj, seed, trajectory, width_m, force_n)
        _same(first, again, atol, exact_tactile)
    backend.close()  # a second close is harmless
    _refused_after_close(backend, obj, trajectory)
    return first
