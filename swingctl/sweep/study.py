"""Optuna sweeps over the model and the width sampling, on one laptop or many machines.

A study lives in an RDB storage: by default the SQLite file OUT/sweep.db (no setup), or any
`postgresql://` URL that every worker can reach. Workers are independent `swingctl sweep`
processes; the study is the only thing they share:
- a worker runs trials until the STUDY holds `trials` finished (complete + pruned) trials,
  counting the trials other workers are running, so N asked of any number of workers gives N;
- a heartbeat marks a trial whose worker died (SIGKILL, a lost machine) FAIL after the grace
  period, and a retry callback queues a WAITING copy with the same parameters, which the next
  free worker runs; a worker with nothing left to start waits for the running trials and so
  also picks such retries up;
- the search space, the objective and the dataset are stored on the study (a user attribute)
  and a worker with another one is refused, so one study never mixes incomparable values.
What a trial is scored on: see `swingctl.sweep.objective`.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import optuna
from optuna.distributions import IntDistribution
from optuna.storages import RDBStorage, RetryHeartbeatStaleTrialCallback
from optuna.trial import FrozenTrial, TrialState

from swingctl.common.errors import UserError
from swingctl.config import recipe as recipes
from swingctl.config.recipe import Recipe
from swingctl.learn import runs as checkpoint
from swingctl.learn.train import load_dataset
from swingctl.record.recording import Recorder, fresh_path
from swingctl.sweep.objective import CrossValidation, excluded_objects
from swingctl.sweep.space import (
    apply,
    baseline,
    fixed_values,
    search_space,
    space_signature,
    suggest,
)
from swingctl.sweep.space import to_toml as to_toml

SPACE_ATTR = "swingctl_sweep"
BASELINE = "recipe_baseline"  # user attr of the enqueued trial that runs the recipe's settings
OBJECT_ERRORS = "object_errors"  # user attr: held-out object -> its mean error (deg)
HEARTBEAT_ENV = "SWINGCTL_SWEEP_HEARTBEAT"  # "interval,grace" in seconds
DEFAULT_HEARTBEAT = (30, 120)
SCHEMA_LOCK = 0x5317_6C7C  # PostgreSQL advisory-lock key (any fixed 64-bit number)
FINISHED = (TrialState.COMPLETE, TrialState.PRUNED)


@dataclass
class SweepRequest:
    recipe_path: Path
    study: str
    trials: int
    dataset: Path | None = None
    storage: str | None = None
    space: str = "model"
    out: Path = Path("runs/sweep")
    record: bool = True
    heartbeat: str | None = None  # "interval,grace"; default: $SWINGCTL_SWEEP_HEARTBEAT or 30,120


@dataclass
class Hooks:
    """What the command shows while the sweep runs (all optional)."""

    on_progress: Callable[[int, int], None] = lambda done, total: None
    on_epoch: Callable[[str, int, int], None] = lambda label, epoch, total: None
    log: Callable[[str], None] = lambda msg: None


# --- storage ----------------------------------------------------------------------------------


def redact(url: str) -> str:
    try:
        import sqlalchemy

        return sqlalchemy.engine.make_url(url).render_as_string(hide_password=True)
    except Exception:  # a malformed URL: show only its scheme
        return url.split("://", 1)[0] + "://..."


def heartbeat_of(text: str | None) -> tuple[int, int]:
    text = text or os.environ.get(HEARTBEAT_ENV) or ""
    if not text:
        return DEFAULT_HEARTBEAT
    try:
        interval, grace = (int(x) for x in text.split(","))
        if interval < 1 or grace <= interval:
            raise ValueError
    except ValueError:
        msg = f"heartbeat {text!r}: want 'INTERVAL,GRACE' seconds, GRACE > INTERVAL"
        raise UserError(msg) from None
    return interval, grace


def with_driver(url: str) -> str:
    """A plain postgresql:// URL with the driver that is installed (SQLAlchemy 2.1 defaults to
    psycopg 3; the project's `postgres` extra installs psycopg2)."""
    import importlib.util

    if importlib.util.find_spec("psycopg") is None and importlib.util.find_spec("psycopg2"):
        return "postgresql+psycopg2://" + url.split("://", 1)[1]
    return url


def open_storage(url: str, heartbeat: tuple[int, int]) -> RDBStorage:
    """An RDB storage with heartbeats and retries of stale trials; bad URLs get one line."""
    scheme = url.split("://", 1)[0] if "://" in url else ""
    if not (scheme.startswith("sqlite") or scheme.startswith("postgresql")):
        raise UserError(
            f"storage {redact(url)!r}: want sqlite:///PATH or postgresql://USER@HOST:PORT/DB"
        )
    target = url
    if scheme.startswith("postgresql"):
        kwargs: dict[str, Any] = {"connect_args": {"connect_timeout": 10}, "pool_pre_ping": True}
        if scheme == "postgresql":
            target = with_driver(url)
    else:
        kwargs = {"connect_args": {"timeout": 60}}  # workers sharing one file wait their turn

    def build() -> RDBStorage:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return RDBStorage(
                target,
                engine_kwargs=kwargs,
                heartbeat_interval=heartbeat[0],
                grace_period=heartbeat[1],
                # Optuna 5's name for RetryFailedTrialCallback / failed_trial_callback.
                heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(max_retry=3),
            )

    for attempt in range(5):
        try:
            if scheme.startswith("postgresql"):
                with _schema_lock(target, kwargs):
                    return build()
            return build()
        except Exception as exc:  # sqlalchemy: bad URL, refused connection, auth, no driver
            # Workers that start together on a fresh SQLite file race to create its tables
            # (PostgreSQL's are created under the schema lock).
            racing = "IntegrityError" in type(exc).__name__ or "already exists" in str(exc)
            if racing and attempt < 4:
                time.sleep(0.5 * (attempt + 1))
                continue
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise UserError(f"cannot open the study storage {redact(url)}: {first}") from None
    raise AssertionError("unreachable")


@contextlib.contextmanager
def _schema_lock(target: str, kwargs: dict[str, Any]) -> Iterator[None]:
    """Hold a PostgreSQL advisory lock while Optuna creates its tables: workers that start
    together on a fresh database otherwise race in CREATE TABLE (duplicate pg_type keys,
    "relation already exists"); with the lock one creates them and the rest find them."""
    import sqlalchemy

    engine = sqlalchemy.create_engine(target, **kwargs)
    try:
        with engine.connect() as conn:
            conn.execute(sqlalchemy.text("SELECT pg_advisory_lock(:key)"), {"key": SCHEMA_LOCK})
            try:
                yield
            finally:
                conn.execute(
                    sqlalchemy.text("SELECT pg_advisory_unlock(:key)"), {"key": SCHEMA_LOCK}
                )
    finally:
        engine.dispose()


def open_study(
    storage: RDBStorage, name: str, identity: dict[str, Any], settings: Any
) -> optuna.Study:
    """Create or join the study; refuse one made for another space, objective or dataset."""
    sampler = optuna.samplers.TPESampler(seed=settings.seed, n_startup_trials=5, constant_liar=True)
    pruner = optuna.pruners.MedianPruner(
        n_startup_trials=settings.pruner_startup_trials,
        n_warmup_steps=settings.pruner_warmup_steps,
    )
    try:
        study = optuna.create_study(
            study_name=name,
            storage=storage,
            direction="minimize",
            load_if_exists=True,
            sampler=sampler,
            pruner=pruner,
        )
    except Exception as exc:
        raise UserError(f"study {name!r}: {exc}") from None
    stored = study.user_attrs.get(SPACE_ATTR)
    if stored is None:
        study.set_user_attr(SPACE_ATTR, identity)
    elif stored != identity:
        differ = sorted(k for k in {*stored, *identity} if stored.get(k) != identity.get(k))
        raise UserError(
            f"study {name!r} exists with another search space (differs in: {', '.join(differ)});"
            " use the same recipe, --space and dataset, or another --study"
        )
    return study


# --- one sweep worker -------------------------------------------------------------------------


class _Surplus(Exception):
    """Another worker started the study's last trial at the same moment: give this one up."""


@dataclass
class Worker:
    recipe: Recipe
    space: str
    cv: CrossValidation
    dists: dict[str, Any]
    fixed: dict[str, Any]
    recorder: Recorder
    hooks: Hooks
    total: int
    epoch_span: int = 0
    _finished: list[int] = field(default_factory=list)

    def objective(self, trial: optuna.Trial) -> float:
        self._check_surplus(trial)
        params = suggest(trial, self.dists)
        r, s = self.recipe, self.recipe.sweep
        train, dep = apply(r.train, r.deploy, r.swing.width_range_mm, {**self.fixed, **params})
        if self.space == "sampling":
            train = r.train  # the model is the recipe's: fits repeat, and are reused
        seeds = [train.seed]
        if self.space != "model" and dep.strategy == "confident":
            seeds = list(range(s.ensemble or r.deploy.ensemble))
        errors: list[np.ndarray] = []
        tag = f"sweep/trial-{trial.number:03d}"
        for fold in self.cv.folds:
            label = f"trial {trial.number} fold {fold.index + 1}/{len(self.cv.folds)}"
            fits = []
            for j, seed in enumerate(seeds):
                cb = self._epoch_cb(trial, fold.index, f"{tag}/fold-{fold.index}", label, train)
                one = train.model_copy(update={"seed": seed})
                keep = self.space == "sampling"
                fits.append(self.cv.fit(fold, s.variant, one, cb if j == 0 else None, keep))
            if self.space == "model":
                errors.append(self.cv.angle_errors(fold, fits[0]))
            else:
                errors.append(
                    self.cv.selection_errors(
                        fold, fits, dep, r.swing.width_range_mm, list(s.targets_deg)
                    )
                )
            if self.space == "sampling":  # no epochs to report: report the folds
                trial.report(float(np.concatenate(errors).mean()), fold.index)
                if trial.should_prune():
                    raise optuna.TrialPruned(f"fold {fold.index}")
        value = float(np.concatenate(errors).mean())
        trial.set_user_attr(OBJECT_ERRORS, self._per_object(errors, len(s.targets_deg)))
        self.recorder.set_time("trial", sequence=trial.number)
        self.recorder.scalar("sweep/objective", value)
        return value

    def _per_object(self, errors: list[np.ndarray], targets: int) -> dict[str, float]:
        """Each held-out object's mean error: the unit in which trials are compared."""
        per_row = 1 if self.space == "model" else targets
        names = np.concatenate([np.repeat(self.cv.objects[f.held], per_row) for f in self.cv.folds])
        errs = np.concatenate(errors)
        return {str(o): float(errs[names == o].mean()) for o in np.unique(names)}

    def _epoch_cb(self, trial: optuna.Trial, k: int, entity: str, label: str, train: Any):
        span = self.epoch_span or train.epochs

        def cb(epoch: int, train_loss: float, val_loss: float) -> None:
            self.recorder.set_time("epoch", sequence=epoch)
            self.recorder.scalar(f"{entity}/train/loss", train_loss)
            self.recorder.scalar(f"{entity}/val/loss", val_loss)
            self.hooks.on_epoch(label, epoch, train.epochs)
            if self.space != "sampling":
                # One step axis for all folds: fold k's epochs follow fold k-1's.
                trial.report(val_loss, k * span + epoch)
                if trial.should_prune():
                    raise optuna.TrialPruned(f"fold {k} epoch {epoch}")

        return cb

    def _check_surplus(self, trial: optuna.Trial) -> None:
        study = trial.study
        ahead = [
            t
            for t in study.get_trials(deepcopy=False)
            if t.number < trial.number and t.state in (*FINISHED, TrialState.RUNNING)
        ]
        if len(ahead) >= self.total:
            trial.set_user_attr("surplus", True)
            raise _Surplus(f"the study already has {self.total} trials")
        # two workers that open a new study at once may both enqueue the recipe's baseline
        trials = study.get_trials(deepcopy=False)
        mine = next(t for t in trials if t.number == trial.number)
        if mine.user_attrs.get(BASELINE) and any(
            t.user_attrs.get(BASELINE) and t.state != TrialState.FAIL
            for t in trials
            if t.number < trial.number
        ):
            trial.set_user_attr("surplus", True)
            raise _Surplus("the same enqueued parameters are already taken")

    def run(self, study: optuna.Study, poll_s: float) -> int:
        """Run trials until the study holds `total` finished ones; returns how many ran here."""
        ran = 0
        while True:
            trials = study.get_trials(deepcopy=False)
            count = {st: sum(t.state == st for t in trials) for st in TrialState}
            done = count[TrialState.COMPLETE] + count[TrialState.PRUNED]
            self.hooks.on_progress(done, self.total)
            if done >= self.total:
                return ran
            if count[TrialState.WAITING] or done + count[TrialState.RUNNING] < self.total:
                study.optimize(self.objective, n_trials=1, catch=(_Surplus,))
                ran += 1
                continue
            # Everything left is running elsewhere: wait, and retry what a dead worker left.
            time.sleep(poll_s)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                optuna.storages.fail_stale_trials(study)


# --- results ----------------------------------------------------------------------------------


def choose(study: optuna.Study) -> tuple[optuna.trial.FrozenTrial, str]:
    """The trial whose settings go into best.toml, and why.

    A few trials on a few object folds rank settings noisily: the lowest CV error is often luck
    (measured on the paper recipe: a best trial 2.4 deg better in CV was 4.8 deg worse on the
    unseen objects). So the recipe's own settings (the study's enqueued baseline) stay unless
    the best trial beats them by more than one standard error of the paired per-object
    difference, the one-standard-error rule of model selection (Hastie et al., ESL 7.10)."""
    best = study.best_trial
    base = next(
        (
            t
            for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
            if t.user_attrs.get(BASELINE)
        ),
        None,
    )
    if base is None or base.number == best.number:
        return best, "the lowest CV error" + ("" if base is None else " (the recipe's own)")
    a, b = best.user_attrs.get(OBJECT_ERRORS, {}), base.user_attrs.get(OBJECT_ERRORS, {})
    common = sorted(set(a) & set(b))
    if len(common) < 2:
        return best, "the lowest CV error (no per-object errors to compare)"
    diff = np.array([a[o] - b[o] for o in common])
    se = float(diff.std(ddof=1) / np.sqrt(len(diff)))
    gain = -float(diff.mean())
    if gain > se:
        return best, f"beats the recipe's settings by {gain:.2f} > 1 SE ({se:.2f}) per object"
    return base, (
        f"the recipe's own: trial {best.number} is better by {gain:.2f}, within 1 SE "
        f"({se:.2f}) of the paired per-object difference"
    )


def best_recipe(recipe: Recipe, space: str, best: optuna.trial.FrozenTrial) -> Recipe:
    """The recipe with the best trial's (and the fixed) values in [train] and [deploy]."""
    values = {**fixed_values(recipe.sweep, space), **best.params}
    train, dep = apply(recipe.train, recipe.deploy, recipe.swing.width_range_mm, values)
    d = recipe.as_dict()
    d["train"], d["deploy"] = train.model_dump(mode="json"), dep.model_dump(mode="json")
    return recipes.from_dict(d, "best recipe")


def write_best(
    path: Path, recipe: Recipe, study: str, best: optuna.trial.FrozenTrial, why: str
) -> None:
    header = (
        f"{recipe.name}, tuned by `swingctl sweep --study {study}`: trial {best.number}, "
        f"objective {best.value:.4g}, chosen as {why}"
    )
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(to_toml(recipe.as_dict(), header))
    recipes.load(tmp)  # what we write must load back
    tmp.replace(path)


def write_plots(study: optuna.Study, out: Path) -> dict[str, str]:
    """Optimisation history and parameter importances as PNGs (those that can be drawn)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.visualization import matplotlib as ovm

    files: dict[str, str] = {}
    plots: dict[str, Callable[[optuna.Study], Any]] = {
        "history": ovm.plot_optimization_history,
        "importance": ovm.plot_param_importances,
    }
    for name, plot in plots.items():
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ax = plot(study)
            fig = ax.figure
            fig.set_size_inches(8, 5)
            fig.tight_layout()
            path = out / f"{name}.png"
            fig.savefig(path, dpi=100)
            plt.close(fig)
            files[name] = str(path)
        except Exception:  # too few finished trials, or one value everywhere: no plot
            plt.close("all")
    return files


def _objective(t: FrozenTrial) -> float:
    """A complete trial's value (the study has one objective, so a complete trial has it)."""
    if t.value is None:
        raise ValueError(f"trial {t.number} is complete but has no value")
    return t.value


def summarise(study: optuna.Study, top: int = 5) -> dict[str, Any]:
    trials = study.get_trials(deepcopy=False)
    complete = sorted((t for t in trials if t.state == TrialState.COMPLETE), key=_objective)
    return {
        "states": {st.name.lower(): sum(t.state == st for t in trials) for st in TrialState},
        "top": [{"number": t.number, "value": t.value, "params": t.params} for t in complete[:top]],
    }


# --- the whole command ------------------------------------------------------------------------


def _dataset_path(req: SweepRequest, recipe: Recipe) -> Path:
    if req.dataset is not None:
        return req.dataset
    guess = Path("data") / recipe.name
    if (guess / "manifest.json").is_file():
        return guess
    raise UserError(
        f"no dataset for recipe {recipe.name!r}: pass --dataset DIR "
        f"(`swingctl collect {req.recipe_path} --out DIR` makes one)"
    )


@contextlib.contextmanager
def _quiet_optuna() -> Iterator[None]:
    was = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            warnings.simplefilter("ignore", FutureWarning)
            yield
    finally:
        optuna.logging.set_verbosity(was)


def run(req: SweepRequest, hooks: Hooks | None = None) -> dict[str, Any]:
    """Join (or create) the study, run trials until it holds `trials`, write the results."""
    hooks = hooks or Hooks()
    if req.trials < 1:
        raise UserError("--trials must be at least 1")
    recipe = recipes.load(req.recipe_path)
    s = recipe.sweep
    dists = search_space(s, req.space)  # refuses an empty space before anything is opened
    fixed = fixed_values(s, req.space)
    heartbeat = heartbeat_of(req.heartbeat)
    req.out.mkdir(parents=True, exist_ok=True)
    url = req.storage or f"sqlite:///{(req.out / 'sweep.db').resolve()}"
    storage = open_storage(url, heartbeat)
    data = load_dataset(_dataset_path(req, recipe))
    exclude = excluded_objects(data, list(recipe.splits.unseen_test_objects))
    cv = CrossValidation(data, exclude, s.folds, recipe.train.val_objects_fraction, recipe.seed)
    identity = json.loads(
        space_signature(
            dists,
            space=req.space,
            fixed=fixed,
            objective="angle_mae_deg" if req.space == "model" else "selection_error_deg",
            sweep={k: v for k, v in s.model_dump(mode="json").items() if k not in SKIP_ID},
            base={
                "train": recipe.train.model_dump(mode="json"),
                "deploy": recipe.deploy.model_dump(mode="json"),
                "swing_range_mm": list(recipe.swing.width_range_mm),
            },
            dataset=checkpoint.dataset_fingerprint(cv.data),
        )
    )
    start = time.perf_counter()
    rec_path = fresh_path(req.out / "sweep.rrd") if req.record else None
    epochs = dists.get("model.epochs")
    with _quiet_optuna():
        study = open_study(storage, req.study, identity, s)
        if not study.trials:  # a new study starts from the recipe's own settings
            study.enqueue_trial(
                baseline(dists, recipe.train, recipe.deploy),
                user_attrs={BASELINE: True},
                skip_if_exists=True,
            )
        recorder = Recorder(
            "sweep", path=rec_path, recipe_name=recipe.name, recipe_text=req.recipe_path.read_text()
        )
        with recorder:
            worker = Worker(
                recipe,
                req.space,
                cv,
                dists,
                fixed,
                recorder,
                hooks,
                req.trials,
                epoch_span=int(epochs.high) if isinstance(epochs, IntDistribution) else 0,
            )
            ran = worker.run(study, poll_s=min(2.0, heartbeat[0]))
        summary = summarise(study)
        files: dict[str, str] = {"recording": str(rec_path) if rec_path else ""}
        files |= write_plots(study, req.out)
        best = None
        if summary["top"]:
            bt, why = choose(study)
            best_path = req.out / "best.toml"
            write_best(best_path, best_recipe(recipe, req.space, bt), req.study, bt, why)
            files["best_recipe"] = str(best_path)
            best = {"number": bt.number, "value": bt.value, "params": bt.params, "why": why}
    if req.storage is None:
        files["storage"] = str(req.out / "sweep.db")
    return {
        "study": req.study,
        "storage": redact(url),
        "space": req.space,
        "objective": identity["objective"],
        "trials_asked": req.trials,
        "trials_run_here": ran,
        "folds": [list(f.held_objects) for f in cv.folds],
        "excluded_objects": sorted(exclude),
        **summary,
        "best": best,
        "files": files,
        "seconds": round(time.perf_counter() - start, 1),
    }


SKIP_ID = {"model", "sampling", "seed", "pruner_startup_trials", "pruner_warmup_steps"}
