"""The fit: [sim.physics] estimated from a dataset's trials, with intervals, on held-out objects.

Two stages, each where its parameters live:
1. What the MuJoCo model holds (friction, contact time constants, servo gains) and what the
   measurement adds (the angle camera's latency): box-bounded Gauss-Newton least squares
   (`mujoco.sysid.optimize`, MuJoCo's own `minimize.least_squares`, finite-difference
   Jacobians) over the motion residuals of the training trials: the final angle, the in-hand
   angle along the swing and the measured wrist angle, each against its replay.
2. What the gel's marker model holds (modulus, lag), the MuJoCo parameters now fixed: Optuna's
   CMA-ES over the tactile residual (each training object's mean tilt fields and the spread
   of its shake fields), as Rhoban's bam identifies servo models.
Intervals for both come from the Jacobian at the estimate (`mujoco.sysid.calculate_intervals`:
s^2 (J^T J)^-1 with s^2 from the residual, Student t); its singular values and the correlations
are the identifiability check. Trials are held out by object: the fit never sees them, and the
residuals before and after are measured on them.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swingctl.common.errors import UserError
from swingctl.config.recipe import PhysicsSettings, Recipe
from swingctl.data.schema import write_json
from swingctl.sysid.params import FitParam
from swingctl.sysid.replay import Cache, Processes, Replayed, Trials, physics_at, replay

# Residual weights (deg): what a replay's noise leaves on each, so that no channel drowns
# another. The final angle's repeat spread is 5.5 deg (docs/physics.md), the angle along the
# swing is of the same order, the wrist's tracking error wanders by 0.2 deg (SimNoise).
SIGMA_FINAL_DEG = 5.0
SIGMA_ANGLE_DEG = 5.0
SIGMA_WRIST_DEG = 0.5
EVERY = 5  # samples between two compared points of a series (25 ms at 200 Hz)
CLIP_DEG = 60.0  # a residual saturates softly here (an object the replay drops or keeps)
# The finite-difference step in value / scale: 5 % of a parameter's typical size. A replay's
# final angle is rough on a finer scale (stick-slip events come and go: on foam near mu 0.7
# the mean final angle jitters by +-0.5 deg between steps of 0.01 with no trend), and a 1 %
# step measured that jitter as a slope, which made the intervals 10x too narrow.
FD_STEP = 0.05
STATE = "state.json"
EvalHook = Callable[[str, int], None]  # (what, evaluations so far)


def _soft(r: np.ndarray, sigma: float, measured: np.ndarray | None = None) -> np.ndarray:
    """r / sigma, saturating softly at CLIP_DEG; a replay with no value (it lost the object
    before) counts as saturated, a sample the rig did not measure (an angle camera's gap) as 0."""
    c = CLIP_DEG / sigma
    out = c * np.tanh(np.nan_to_num(r / sigma, nan=c * 3) / c)
    if measured is not None:
        out[~np.isfinite(measured)] = 0.0
    return out


def motion_clusters(trials: Trials) -> np.ndarray:
    """The trial (0..N-1) of each entry of `motion_residual`."""
    out = []
    for i in range(len(trials)):
        n = len(trials.angle_deg[i][::EVERY])
        out.append(np.full(1 + n + len(trials.wrist_deg[i][::EVERY]), i))
    return np.concatenate(out)


def tactile_clusters(trials: Trials) -> np.ndarray:
    """The object (0..G-1) of each entry of `tactile_residual`."""
    size = trials.tilt[0].size + trials.shake[0, 0].size
    return np.repeat(np.arange(len(set(trials.object_id))), size)


def motion_residual(rep: Replayed, trials: Trials) -> np.ndarray:
    """Per trial: the final angle's error, then the angle's and the wrist's along the swing
    (every EVERY-th sample), each over its sigma and the series over sqrt(its points), so
    that a series weighs as much as one final angle."""
    out = []
    for i in range(len(trials)):
        final = np.array([trials.final_deg[i]])
        out.append(_soft(rep.final_deg[i] - final, SIGMA_FINAL_DEG, final))
        seen = trials.angle_deg[i][::EVERY]
        a = rep.angle_deg[i][::EVERY] - seen
        out.append(_soft(a, SIGMA_ANGLE_DEG, seen) / math.sqrt(len(a)))
        joint = trials.wrist_deg[i][::EVERY]
        w = rep.wrist_deg[i][::EVERY] - joint
        out.append(_soft(w, SIGMA_WRIST_DEG, joint) / math.sqrt(len(w)))
    return np.concatenate(out).astype(np.float64)


def tactile_residual(rep: Replayed, trials: Trials) -> np.ndarray:
    """Per object: its mean tilt fields and the spread (sd over frames, mean over trials) of
    its shake fields, replay against measured (marker pitches)."""
    assert rep.tilt is not None and rep.shake is not None
    out = []
    for oid in sorted(set(trials.object_id)):
        m = trials.object_id == oid
        out.append((rep.tilt[m].mean(0) - trials.tilt[m].mean(0)).ravel())
        out.append((rep.shake[m].std(1).mean(0) - trials.shake[m].std(1).mean(0)).ravel())
    return np.concatenate(out).astype(np.float64)


@dataclass
class Residuals:
    """What a physics leaves on held-out trials."""

    final_mae_deg: float
    angle_rmse_deg: float
    tactile_rmse: float | None  # marker pitches, per trial field (None: not computed)
    trials: int
    dropped: int  # replays that lost an object the rig held

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: a mean over nothing (every replay lost its object) is None."""
        return {
            k: None if isinstance(v, float) and not math.isfinite(v) else v
            for k, v in self.__dict__.items()
        }


def residuals(
    recipe: Recipe,
    physics: PhysicsSettings,
    trials: Trials,
    *,
    fields: bool = True,
    same_seeds: bool = False,
    processes: Processes | None = None,
) -> tuple[Residuals, Replayed]:
    rep = replay(recipe, physics, trials, fields=fields, same_seeds=same_seeds, processes=processes)
    err = rep.final_deg - trials.final_deg
    angle = np.concatenate([a - b for a, b in zip(rep.angle_deg, trials.angle_deg, strict=True)])
    tactile = None
    if fields and rep.tilt is not None and rep.shake is not None:
        d = np.concatenate(
            [(rep.tilt - trials.tilt).reshape(len(trials), -1),
             (rep.shake - trials.shake).reshape(len(trials), -1)], axis=1
        )  # fmt: skip
        tactile = float(np.sqrt(np.mean(d.astype(np.float64) ** 2)))

    def nanmean(x: np.ndarray) -> float:
        return float(np.nanmean(x)) if np.isfinite(x).any() else math.nan

    out = Residuals(
        final_mae_deg=nanmean(np.abs(err)),
        angle_rmse_deg=math.sqrt(nanmean(angle**2)),
        tactile_rmse=tactile,
        trials=len(trials),
        dropped=int((~rep.held).sum()),
    )
    return out, rep


@dataclass
class Estimate:
    name: str
    where: str
    start: float
    value: float
    half_width: float  # the 95 % interval's half width (inf: not identifiable)
    lo: float
    hi: float
    iid_half_width: float = math.nan  # mujoco.sysid.calculate_intervals' (residuals iid)
    scale: float = math.nan  # the parameter's typical size (params.FitParam.scale)

    @property
    def at_bound(self) -> bool:
        span = self.hi - self.lo
        return min(self.value - self.lo, self.hi - self.value) <= 1e-3 * span

    @property
    def identifiable(self) -> bool:
        """The data pin it down: a finite 95 % interval within +-50 % of its typical size."""
        size = self.scale if math.isfinite(self.scale) else (self.hi - self.lo)
        return math.isfinite(self.half_width) and self.half_width < 0.5 * size

    def __post_init__(self) -> None:
        for k in ("start", "value", "half_width", "lo", "hi", "iid_half_width", "scale"):
            setattr(self, k, float(getattr(self, k)))

    def as_dict(self) -> dict[str, Any]:
        finite = math.isfinite(self.half_width)
        return {
            "name": self.name,
            "where": self.where,
            "start": self.start,
            "estimate": self.value,
            # None: no finite interval (the data cannot pin the parameter down)
            "interval95": [self.value - self.half_width, self.value + self.half_width]
            if finite
            else None,
            "iid_half_width95": self.iid_half_width if math.isfinite(self.iid_half_width) else None,
            "at_bound": bool(self.at_bound),
            "identifiable": bool(self.identifiable),
        }

    def state(self) -> dict[str, Any]:
        """For the journal (JSON: an infinite half width as None)."""
        d = dict(self.__dict__)
        for k in ("half_width", "iid_half_width"):
            d[k] = d[k] if math.isfinite(d[k]) else None
        return d

    @classmethod
    def from_state(cls, d: dict[str, Any]) -> Estimate:
        fixed = {"half_width": math.inf, "iid_half_width": math.nan}
        return cls(**{**d, **{k: v for k, v in fixed.items() if d.get(k) is None}})


@dataclass
class Identifiability:
    """From the Jacobian at the estimate, in value / scale: its singular values over the
    largest, and the parameters' correlations."""

    names: list[str]
    singular_values: list[float]
    correlation: list[list[float]]

    def confounded(self, threshold: float = 0.9) -> list[tuple[str, str, float]]:
        out = []
        for i, a in enumerate(self.names):
            for j in range(i + 1, len(self.names)):
                r = self.correlation[i][j]
                if math.isfinite(r) and abs(r) >= threshold:
                    out.append((a, self.names[j], r))
        return out

    def as_dict(self) -> dict[str, Any]:
        return {
            "names": self.names,
            "singular_values_relative": self.singular_values,
            "correlation": self.correlation,
            "confounded": [list(c) for c in self.confounded()],
        }


def intervals(
    r_star: np.ndarray, jac: np.ndarray, names: list[str], clusters: np.ndarray
) -> tuple[np.ndarray, np.ndarray, Identifiability]:
    """The 95 % half widths (value / scale): clustered by trial (or object), and as
    `mujoco.sysid.calculate_intervals` gives them; and the identifiability check.

    `calculate_intervals` takes the residuals as independent, with one variance. A trial's
    residuals are not: its final angle and every point of its series share its noise draw, so
    its iid interval is several times too narrow (measured: docs/sysid.md). The interval
    reported is the cluster-robust sandwich (J'J)^-1 (sum_c J_c' r_c r_c' J_c) (J'J)^-1 over the
    clusters c (trials), scaled by G/(G-1), with Student's t at G-1 degrees of freedom; a
    direction J'J cannot see (eigenvalue below 1e-10 of the largest) makes every parameter
    that loads on it unbounded, as calculate_intervals does."""
    sysid = _mujoco("sysid")
    with np.errstate(invalid="ignore", divide="ignore"):  # a zero Jacobian: unbounded, below
        _, iid = sysid.calculate_intervals([r_star], jac)
    h = jac.T @ jac
    lam, vec = np.linalg.eigh(h)
    keep = lam > 1e-10 * max(lam.max(), 1e-300)
    h_inv = (vec[:, keep] / lam[keep]) @ vec[:, keep].T
    groups = np.unique(clusters)
    meat = np.zeros_like(h)
    for c in groups:
        g = jac[clusters == c].T @ r_star[clusters == c]
        meat += np.outer(g, g)
    n_g = len(groups)
    cov = h_inv @ meat @ h_inv * (n_g / max(n_g - 1, 1))
    blind = np.zeros(len(h), bool)
    if (~keep).any():
        blind = (np.abs(vec[:, ~keep]) > 1e-8).any(axis=1)
    t = _student_t(max(n_g - 1, 1))
    half = np.where(blind, np.inf, t * np.sqrt(np.clip(np.diag(cov), 0.0, None)))
    sv = np.linalg.svd(jac, compute_uv=False) if jac.size else np.zeros(0)
    rel = (sv / sv[0]).tolist() if len(sv) and sv[0] > 0 else [0.0] * len(sv)
    d = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
    with np.errstate(invalid="ignore"):
        corr = cov / np.outer(d, d)
    corr = np.where(np.outer(blind, blind) | ~np.isfinite(corr), np.nan, corr)
    ident = Identifiability(names, rel, [[float(v) for v in row] for row in corr.round(4)])
    return half, np.asarray(iid, float), ident


def _student_t(df: int) -> float:
    from scipy import stats

    return float(stats.t.ppf(0.975, df))


@dataclass
class FitResult:
    estimates: list[Estimate]
    physics: PhysicsSettings  # the start with the estimates
    identifiability: dict[str, Identifiability]  # per stage: "mujoco", "gel"
    before: Residuals
    after: Residuals
    train_objects: list[str]
    heldout_objects: list[str]
    evaluations: dict[str, int]
    seconds: dict[str, float]
    held_replay: tuple[Replayed, Replayed] | None = field(default=None, repr=False)
    held: Trials | None = field(default=None, repr=False)

    def as_dict(self) -> dict[str, Any]:
        return {
            "parameters": [e.as_dict() for e in self.estimates],
            "identifiability": {k: v.as_dict() for k, v in self.identifiability.items()},
            "heldout_before": self.before.as_dict(),
            "heldout_after": self.after.as_dict(),
            "train_objects": self.train_objects,
            "heldout_objects": self.heldout_objects,
            "evaluations": self.evaluations,
            "seconds": self.seconds,
        }


def split_objects(objects: list[str], heldout: list[str] | None) -> tuple[list[str], list[str]]:
    """(training, held-out) objects: `heldout` as given, else every third object in sorted
    order from the second (a third of them, at least one where there are two or more)."""
    objs = sorted(set(objects))
    if heldout is None:
        held = objs[1::3] if len(objs) > 1 else []
    else:
        unknown = [o for o in heldout if o not in objs]
        if unknown:
            raise UserError(f"--heldout names objects the dataset does not hold: {unknown}")
        held = sorted(set(heldout))
    train = [o for o in objs if o not in held]
    if not train:
        raise UserError("every object is held out: nothing is left to fit on")
    return train, held


def _mujoco(name: str) -> Any:
    """mujoco.sysid or mujoco.minimize (the `mujoco[sysid]` extra: absl, scipy, tabulate...),
    imported where a fit runs; a missing extra is one line, not a traceback."""
    import importlib

    module = importlib.import_module(f"mujoco.{name}")
    if name == "sysid" and not hasattr(module, "optimize"):
        raise UserError(
            "mujoco.sysid needs the mujoco[sysid] extra: pip install -c constraints.txt "
            "'mujoco[sysid]' (scripts/setup.sh installs it)"
        )
    return module


def _quiet_absl() -> None:
    """mujoco.sysid logs through absl (a warning for a start at a bound, e.g. a latency of 0):
    the command reports what matters itself."""
    from absl import logging as absl_logging

    absl_logging.set_verbosity(absl_logging.ERROR)


def _digest(payload: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


class Journal:
    """The fit's progress in FIT/.sysid/: the least squares' last accepted iterate and its
    result once done, and the CMA-ES study (SQLite). `--resume` continues from them when the
    inputs (dataset, recipe, parameters, split, settings) are the same."""

    def __init__(self, folder: Path, inputs: dict[str, Any], resume: bool) -> None:
        self.folder = folder
        self.folder.mkdir(parents=True, exist_ok=True)
        self.key = _digest(inputs)
        path = folder / STATE
        self.state: dict[str, Any] = {}
        if resume and path.is_file():
            state = json.loads(path.read_text())
            if state.get("key") != self.key:
                raise UserError(
                    f"{folder.parent}: --resume of a fit with other inputs (dataset, recipe, "
                    "--params, --heldout or settings); use another --out"
                )
            self.state = state
        self.state["key"] = self.key

    def save(self, **values: Any) -> None:
        self.state.update(values)
        write_json(self.folder / STATE, self.state)

    @property
    def gel_storage(self) -> str:
        return f"sqlite:///{self.folder / 'gel-study.db'}"


def _columns(x: np.ndarray) -> tuple[np.ndarray, bool]:
    x = np.asarray(x, float)
    return (x, False) if x.ndim == 2 else (x[:, None], True)


def fit(
    recipe: Recipe,
    trials: Trials,
    params: list[FitParam],
    out: Path,
    *,
    heldout: list[str] | None = None,
    max_iters: int = 12,
    gel_trials: int = 24,
    same_seeds: bool = False,
    resume: bool = False,
    on_eval: EvalHook | None = None,
    inputs: dict[str, Any] | None = None,
    processes: Processes | None = None,
) -> FitResult:
    """Fit `params` to `trials` from the recipe's [sim.physics]; journal into `out`/.sysid;
    each replay on `processes` (None: this one)."""
    processes = processes or Processes()
    sysid = _mujoco("sysid")
    start = recipe.sim.physics
    train_objs, held_objs = split_objects(list(trials.object_id), heldout)
    train = trials.take(np.flatnonzero(np.isin(trials.object_id, train_objs)))
    held = trials.take(np.flatnonzero(np.isin(trials.object_id, held_objs)))
    if not len(held):
        held = train  # one object: the residuals are the fit's own (the report says so)
    key = {
        **(inputs or {}),
        "params": [p.name for p in params],
        "train": train_objs,
        "max_iters": max_iters,
        "gel_trials": gel_trials,
        "same_seeds": same_seeds,
    }
    journal = Journal(out / ".sysid", key, resume)
    counts = {"mujoco": 0, "gel": 0, "heldout": 0}
    seconds = {"mujoco": 0.0, "gel": 0.0, "heldout": 0.0}
    values = {p.name: float(getattr(start, p.name)) for p in params}
    estimates: dict[str, Estimate] = {}
    ident: dict[str, Identifiability] = {}

    def clipped(p: FitParam, v: float) -> float:
        lo, hi = p.bounds
        return float(min(max(v, lo), hi))

    # --- 1. the MuJoCo model and the signal: least squares ---------------------------------
    ls = [p for p in params if p.where != "gel"]
    t0 = time.perf_counter()
    if ls and "mujoco_done" in journal.state:
        for e in journal.state["mujoco_done"]["estimates"]:
            estimates[e["name"]] = Estimate.from_state(e)
            values[e["name"]] = e["value"]
        ident["mujoco"] = Identifiability(**journal.state["mujoco_done"]["identifiability"])
    elif ls:

        def physics_of(col: np.ndarray) -> PhysicsSettings:
            vals = {p.name: clipped(p, float(v) * p.scale) for p, v in zip(ls, col, strict=True)}
            return physics_at(start, {**values, **vals})

        def residual_fn(x: np.ndarray, _params: Any = None) -> Any:
            cols, single = _columns(x)
            rs = []
            for k in range(cols.shape[1]):
                rep = replay(
                    recipe,
                    physics_of(cols[:, k]),
                    train,
                    same_seeds=same_seeds,
                    cache=cache,
                    processes=processes,
                )
                rs.append(motion_residual(rep, train))
                counts["mujoco"] += 1
                if on_eval is not None:
                    on_eval("mujoco", counts["mujoco"])
            r = np.stack(rs, axis=1)
            return [r[:, 0] if single else r], None, None

        cache: Cache = {}
        pdict = sysid.ParameterDict()
        x_start = journal.state.get("mujoco_x")
        for i, p in enumerate(ls):
            lo, hi = p.bounds
            nominal = values[p.name] / p.scale if x_start is None else x_start[i]
            pdict.add(sysid.Parameter(p.name, nominal, lo / p.scale, hi / p.scale))

        def iterate(log: list[Any]) -> None:
            journal.save(mujoco_x=[float(v) for v in log[-1].candidate.ravel()])

        _quiet_absl()
        _, result = sysid.optimize(
            pdict,
            residual_fn,
            optimizer="mujoco",
            verbose=False,
            max_iters=max_iters,
            eps=np.float64(FD_STEP),
            iter_callback=iterate,
            # a rejected step multiplies the damping by this: MuJoCo's default (10^0.1) takes 60
            # rejections from 1e-6 to 1, each a replay of every training trial
            mu_factor=10.0,
            output=io.StringIO(),  # its per-iteration lines: not on a --json stdout
        )
        x = np.asarray(result.x, float).ravel()
        r_star = residual_fn(x)[0][0]
        # the Jacobian at the estimate itself (the last iteration's is at its candidate,
        # which a rejected step leaves behind)
        mm = _mujoco("minimize")
        lo_b, hi_b = pdict.get_bounds()
        jac = mm.jacobian_fd(
            lambda z: residual_fn(z)[0][0],
            x[:, None],
            r_star[:, None],
            np.float64(FD_STEP),
            0,
            [lo_b[:, None], hi_b[:, None]],
        )[0]
        half, iid, ident["mujoco"] = intervals(
            r_star, jac, [p.name for p in ls], motion_clusters(train)
        )
        for p, v, h, h_iid in zip(ls, x, half, iid, strict=True):
            lo, hi = p.bounds
            estimates[p.name] = Estimate(
                p.name, p.where, values[p.name], clipped(p, v * p.scale), h * p.scale, lo, hi,
                h_iid * p.scale, p.scale,
            )  # fmt: skip
            values[p.name] = estimates[p.name].value
        journal.save(
            mujoco_done={
                "estimates": [e.state() for e in estimates.values()],
                "identifiability": ident["mujoco"].__dict__,
            }
        )
    seconds["mujoco"] = time.perf_counter() - t0

    # --- 2. the gel model: CMA-ES ------------------------------------------------------------
    gel = [p for p in params if p.where == "gel"]
    t0 = time.perf_counter()
    if gel and "gel_done" in journal.state:
        for e in journal.state["gel_done"]["estimates"]:
            estimates[e["name"]] = Estimate.from_state(e)
            values[e["name"]] = e["value"]
        ident["gel"] = Identifiability(**journal.state["gel_done"]["identifiability"])
    elif gel:
        estimates.update(
            _fit_gel(recipe, start, values, gel, train, gel_trials, same_seeds, journal, counts,
                     on_eval, ident, processes)
        )  # fmt: skip
        for p in gel:
            values[p.name] = estimates[p.name].value
        journal.save(
            gel_done={
                "estimates": [estimates[p.name].state() for p in gel],
                "identifiability": ident["gel"].__dict__,
            }
        )
    seconds["gel"] = time.perf_counter() - t0

    # --- held-out residuals, before and after ------------------------------------------------
    t0 = time.perf_counter()
    fitted = physics_at(start, values)
    before, rep_before = residuals(recipe, start, held, same_seeds=same_seeds, processes=processes)
    after, rep_after = residuals(recipe, fitted, held, same_seeds=same_seeds, processes=processes)
    counts["heldout"] = 2
    seconds["heldout"] = time.perf_counter() - t0
    return FitResult(
        estimates=[estimates[p.name] for p in params],
        physics=fitted,
        identifiability=ident,
        before=before,
        after=after,
        train_objects=train_objs,
        heldout_objects=held_objs,
        evaluations=counts,
        seconds=seconds,
        held_replay=(rep_before, rep_after),
        held=held,
    )


def _fit_gel(
    recipe: Recipe,
    start: PhysicsSettings,
    values: dict[str, float],
    gel: list[FitParam],
    train: Trials,
    n_trials: int,
    same_seeds: bool,
    journal: Journal,
    counts: dict[str, int],
    on_eval: EvalHook | None,
    ident: dict[str, Identifiability],
    processes: Processes,
) -> dict[str, Estimate]:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)

    def physics_of(col: np.ndarray) -> PhysicsSettings:
        vals = {}
        for p, v in zip(gel, col, strict=True):
            lo, hi = p.bounds
            vals[p.name] = float(min(max(float(v) * p.scale, lo), hi))
        return physics_at(start, {**values, **vals})

    def gel_residual(col: np.ndarray) -> np.ndarray:
        rep = replay(
            recipe,
            physics_of(col),
            train,
            fields=True,
            motion=False,
            same_seeds=same_seeds,
            processes=processes,
        )
        counts["gel"] += 1
        if on_eval is not None:
            on_eval("gel", counts["gel"])
        return tactile_residual(rep, train)

    x0 = {p.name: values[p.name] / p.scale for p in gel}
    with warnings.catch_warnings():  # x0 and sigma0: deprecated in Optuna 4.9, still honoured
        warnings.simplefilter("ignore", FutureWarning)
        sampler = optuna.samplers.CmaEsSampler(x0=x0, sigma0=0.3, seed=0, n_startup_trials=0)
    study = optuna.create_study(
        study_name="gel",
        storage=journal.gel_storage,
        sampler=sampler,
        load_if_exists=True,
        direction="minimize",
    )
    if not study.trials:  # the start itself first: the fit never ends worse than it began
        study.enqueue_trial(x0)

    def objective(t: optuna.Trial) -> float:
        col = np.array(
            [t.suggest_float(p.name, p.bounds[0] / p.scale, p.bounds[1] / p.scale) for p in gel]
        )
        r = gel_residual(col)
        return float(r @ r)

    done = sum(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)
    if n_trials > done:
        study.optimize(objective, n_trials=n_trials - done)
    best = np.array([study.best_params[p.name] for p in gel])
    r_star = gel_residual(best)
    cols = best[:, None] + np.diag([FD_STEP * max(1.0, abs(b)) for b in best])
    jac = np.stack([(gel_residual(cols[:, k]) - r_star) / (cols[k, k] - best[k])
                    for k in range(len(gel))], axis=1)  # fmt: skip
    half, iid, ident["gel"] = intervals(r_star, jac, [p.name for p in gel], tactile_clusters(train))
    out = {}
    for p, v, h, h_iid in zip(gel, best, half, iid, strict=True):
        lo, hi = p.bounds
        value = float(min(max(v * p.scale, lo), hi))
        out[p.name] = Estimate(
            p.name, p.where, values[p.name], value, h * p.scale, lo, hi, h_iid * p.scale, p.scale
        )
    return out
