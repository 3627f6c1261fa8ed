"""A dataset's trials replayed in the sim under a candidate [sim.physics].

Each trial is run again as the rig was told to run it: the same object, the same stages, the
same swing width. The replay draws its own actuation noise and grasp (a seed of its own per
trial, fixed for the whole fit: common random numbers, so that the residual is a deterministic
function of the parameters): a rig's own noise draws are unknown to a fit, and so are a
simulated dataset's here. `same_seeds` replays a sim dataset with its trials' own seeds, which
reproduces it bit for bit at its own physics (the check that a replay is faithful).
"""

from __future__ import annotations

import hashlib
import multiprocessing as mp
import signal
from dataclasses import dataclass, replace
from multiprocessing.pool import Pool
from pathlib import Path
from typing import Any

import numpy as np

from backends.sim.backend import SimBackend
from stages import trial
from swingctl.common.errors import UserError
from swingctl.config.recipe import PhysicsSettings, Recipe
from swingctl.data import dataset
from swingctl.rig.factory import sim_config

MOTION = frozenset({"grasp", "tilt", "shake", "swing"})  # the reset shows nothing a fit reads
EXPLORATION = frozenset({"grasp", "tilt", "shake"})


@dataclass
class Trials:
    """The trials a fit reads: swung and still in hand, with the swing's series (schema 5)."""

    trial_id: np.ndarray
    object_id: np.ndarray
    material: np.ndarray
    seed: np.ndarray
    width_mm: np.ndarray
    final_deg: np.ndarray
    time_s: list[np.ndarray]
    angle_deg: list[np.ndarray]
    wrist_deg: list[np.ndarray]  # the measured wrist angle per swing sample
    tilt: np.ndarray  # (N, 3, H, W, 2) the measured fields
    shake: np.ndarray  # (N, T, H, W, 2)

    def __len__(self) -> int:
        return len(self.trial_id)

    def take(self, idx: np.ndarray) -> Trials:
        pick = [int(i) for i in idx]
        return Trials(
            self.trial_id[idx],
            self.object_id[idx],
            self.material[idx],
            self.seed[idx],
            self.width_mm[idx],
            self.final_deg[idx],
            [self.time_s[i] for i in pick],
            [self.angle_deg[i] for i in pick],
            [self.wrist_deg[i] for i in pick],
            self.tilt[idx],
            self.shake[idx],
        )


def load_trials(root: Path, recipe: Recipe) -> Trials:
    """The dataset's `ok` trials with a swing series, of objects the recipe knows."""
    swings = dataset.read_swings(root)
    full = dataset.load(root)
    known = {s.object_id for s in recipe.object_specs()}
    keep = np.array(
        [
            o == "ok" and len(t) > 1 and oid in known
            for o, t, oid in zip(
                swings["outcome"], swings["swing_time_s"], swings["object_id"], strict=True
            )
        ],
        dtype=bool,
    )
    if not keep.any():
        if all(len(t) == 0 for t in swings["swing_time_s"]):
            raise UserError(
                f"{root}: its trials keep no swing series (schema 5: collect it again, or "
                "with a swingctl that writes them)"
            )
        raise UserError(f"{root}: no trial in hand after its swing, of an object the recipe knows")
    idx = np.flatnonzero(keep)
    order = np.argsort(swings["trial_id"])
    assert np.array_equal(swings["trial_id"][order], full["trial_id"]), "sorted alike"
    return Trials(
        trial_id=swings["trial_id"][idx],
        object_id=swings["object_id"][idx],
        material=swings["friction"][idx],
        seed=swings["seed"][idx],
        width_mm=swings["width_mm"][idx],
        final_deg=swings["final_angle_deg"][idx],
        time_s=[swings["swing_time_s"][i].astype(float) for i in idx],
        angle_deg=[swings["swing_angle_deg"][i].astype(float) for i in idx],
        wrist_deg=[np.rad2deg(swings["swing_measured"][i][:, 1].astype(float)) for i in idx],
        tilt=full.tilt[idx],
        shake=full.shake[idx],
    )


def replay_seed(seed: int) -> int:
    """The replay's own seed for a trial of `seed`: fixed, and unrelated to the trial's draws."""
    digest = hashlib.sha256(f"sysid-replay:{int(seed)}".encode()).digest()
    return int.from_bytes(digest[:8], "little") >> 1


def with_physics(recipe: Recipe, physics: PhysicsSettings) -> Recipe:
    return recipe.model_copy(update={"sim": recipe.sim.model_copy(update={"physics": physics})})


def physics_at(start: PhysicsSettings, values: dict[str, float]) -> PhysicsSettings:
    """`start` with some keys replaced (clipped into their bounds by the caller)."""
    return PhysicsSettings.model_validate({**start.model_dump(), **values})


@dataclass
class Replayed:
    final_deg: np.ndarray  # (N,) NaN where the replay dropped the object
    angle_deg: list[np.ndarray]  # the simulated angle at the measured sample times
    wrist_deg: list[np.ndarray]
    held: np.ndarray  # (N,) bool: still in hand after the swing
    tilt: np.ndarray | None = None  # with fields: (N, 3, H, W, 2)
    shake: np.ndarray | None = None


@dataclass
class _Raw:
    """One replay's motion as the sim saw it, before the angle camera (latency 0)."""

    time_s: list[np.ndarray | None]  # None: no swing (dropped in the exploration)
    angle_deg: list[np.ndarray | None]
    wrist_deg: list[np.ndarray | None]
    held: list[bool]
    tilt: np.ndarray | None
    shake: np.ndarray | None


def _observe(raw: _Raw, trials: Trials, latency_s: float) -> Replayed:
    """The replay as the rig's sensors report it: the angle camera `latency_s` late (each
    sample shows the angle that long before: the backend's own rule), at the measured times."""
    finals, angles, wrists = [], [], []
    for i in range(len(trials)):
        t = trials.time_s[i]
        ts, a, w = raw.time_s[i], raw.angle_deg[i], raw.wrist_deg[i]
        if ts is None or a is None or w is None:
            finals.append(np.nan)
            angles.append(np.full(len(t), np.nan))
            wrists.append(np.full(len(t), np.nan))
            continue
        seen = a if latency_s <= 0 else np.interp(ts - latency_s, ts, a)
        finals.append(float(seen[-1]))
        angles.append(np.interp(t, ts, seen))
        wrists.append(np.interp(t, ts, w))
    return Replayed(
        final_deg=np.array(finals, float),
        angle_deg=angles,
        wrist_deg=wrists,
        held=np.array(raw.held, bool),
        tilt=raw.tilt,
        shake=raw.shake,
    )


Cache = dict[str, _Raw]


class Processes:
    """The replay's worker processes, started at the first replay that can use them and kept
    for the fit (spawn, not fork: the parent may hold Rerun's threads). A replay splits its
    trials into one contiguous chunk per worker; each trial's draws are its own seed's, so the
    result is the same as one process's. Ctrl-C reaches the parent alone (the workers ignore
    it), which terminates them."""

    def __init__(self, workers: int = 1) -> None:
        self.workers = workers
        self._pool: Pool | None = None

    def map(self, jobs: list[_Job]) -> list[_Raw]:
        if self.workers <= 1 or len(jobs) <= 1:
            return [_run(job) for job in jobs]
        if self._pool is None:
            self._pool = mp.get_context("spawn").Pool(self.workers, initializer=_ignore_sigint)
        return self._pool.map(_run, jobs)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None

    def __enter__(self) -> Processes:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def replay(
    recipe: Recipe,
    physics: PhysicsSettings,
    trials: Trials,
    *,
    fields: bool = False,
    motion: bool = True,
    same_seeds: bool = False,
    cache: Cache | None = None,
    processes: Processes | None = None,
) -> Replayed:
    """Every trial of `trials` under `physics`: the motion (grasp to swing) and, with
    `fields`, the tactile fields (`motion` False: the exploration alone). The sim runs with
    the camera's latency at 0 and the latency is applied to what it saw (a signal, not
    physics), so `cache` (physics without the latency -> the sim's motion) lets a fit change
    the latency without simulating again."""
    latency = physics.angle_latency_s
    sim_physics = physics.model_copy(update={"angle_latency_s": 0.0})
    key = f"{fields}:{motion}:{same_seeds}:{sim_physics.model_dump_json()}"
    raw = None if cache is None else cache.get(key)
    if raw is None:
        raw = _simulate(
            recipe, sim_physics, trials, fields, motion, same_seeds, processes or Processes()
        )
        if cache is not None:
            cache.clear()  # the last point only: a Jacobian's latency column reuses its base
            cache[key] = raw
    return _observe(raw, trials, latency)


def _simulate(
    recipe: Recipe,
    physics: PhysicsSettings,
    trials: Trials,
    fields: bool,
    motion: bool,
    same_seeds: bool,
    processes: Processes,
) -> _Raw:
    """`trials` replayed in one contiguous chunk per worker, merged in order."""
    n = max(1, min(processes.workers, len(trials)))
    jobs = [
        _Job(
            recipe,
            physics,
            [str(o) for o in trials.object_id[part]],
            [int(x) for x in trials.seed[part]],
            [float(w) for w in trials.width_mm[part]],
            fields,
            motion,
            same_seeds,
        )
        for part in np.array_split(np.arange(len(trials)), n)
    ]
    parts = processes.map(jobs)

    def stacked(arrays: list[np.ndarray | None]) -> np.ndarray | None:
        present = [a for a in arrays if a is not None]
        return np.concatenate(present) if present else None

    return _Raw(
        time_s=[x for p in parts for x in p.time_s],
        angle_deg=[x for p in parts for x in p.angle_deg],
        wrist_deg=[x for p in parts for x in p.wrist_deg],
        held=[x for p in parts for x in p.held],
        tilt=stacked([p.tilt for p in parts]),
        shake=stacked([p.shake for p in parts]),
    )


@dataclass
class _Job:
    """What a worker replays: trials by object, seed and width, under one physics."""

    recipe: Recipe
    physics: PhysicsSettings
    object_id: list[str]
    seed: list[int]
    width_mm: list[float]
    fields: bool
    motion: bool
    same_seeds: bool


def _run(job: _Job) -> _Raw:
    r = with_physics(job.recipe, job.physics)
    config = replace(sim_config(r), read_fields=job.fields)
    raw = _Raw([], [], [], [], None, None)
    tilts, shakes = [], []
    only = MOTION if job.motion else EXPLORATION
    with SimBackend(config) as backend:
        for oid, trial_seed, width in zip(job.object_id, job.seed, job.width_mm, strict=True):
            seed = trial_seed if job.same_seeds else replay_seed(trial_seed)
            rec = trial.run(backend, r, r.object(oid), seed, width, only=only)
            if job.fields:
                tilts.append(rec.exploration.tilt)
                shakes.append(rec.exploration.shake)
            sw = rec.stages.get("swing")
            if sw is None:  # the exploration alone, or dropped in it: no swing to compare
                raw.time_s.append(None)
                raw.angle_deg.append(None)
                raw.wrist_deg.append(None)
                raw.held.append(False)
                continue
            raw.time_s.append(np.asarray(sw.time_s, float))
            raw.angle_deg.append(np.rad2deg(sw.object_angle))
            raw.wrist_deg.append(np.rad2deg(sw.wrist_angle))
            raw.held.append(rec.outcome == "ok")
    raw.tilt = np.stack(tilts) if tilts else None
    raw.shake = np.stack(shakes) if shakes else None
    return raw
