"""Sweeps on the embedded SQLite storage: the space, the objective, the CLI and its results."""

from __future__ import annotations

import json
import subprocess
import tomllib
from pathlib import Path

import numpy as np
import optuna
import pytest
import torch

from stages.deploy import DeploySettings
from swingctl.common.errors import UserError
from swingctl.config import recipe as recipes
from swingctl.learn.train import load_dataset
from swingctl.sweep import study as sw
from swingctl.sweep.objective import CrossValidation, Oracle, excluded_objects
from swingctl.sweep.space import search_space, to_toml
from tests.conftest import rerun_cli
from tests.sweep_support import UNSEEN, make_dataset, recipe_text, run_sweep_cli

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("sweep")
    recipe = root / "tiny.toml"
    recipe.write_text(recipe_text())
    return make_dataset(root / "data"), recipe


# --- space and recipe -------------------------------------------------------------------------


def test_default_space_and_best_recipe_round_trip(tmp_path):
    paper = recipes.load(ROOT / "recipes" / "paper.toml")
    space = search_space(paper.sweep, "both")
    assert {"model.lr", "model.epochs", "sampling.candidates", "sampling.strategy"} <= set(space)
    assert isinstance(space["model.epochs"], optuna.distributions.IntDistribution)
    assert space["model.lr"].log
    best = optuna.trial.create_trial(
        params={
            "model.lr": 0.004,
            "model.epochs": 12,
            "model.tilt_dim": 24,
            "sampling.candidates": 77,
            "sampling.strategy": "closest",
            "sampling.width_trim_low": 0.1,
            "sampling.width_trim_high": 0.0,
        },
        distributions={
            k: space[k]
            for k in (
                "model.lr",
                "model.epochs",
                "model.tilt_dim",
                "sampling.candidates",
                "sampling.strategy",
                "sampling.width_trim_low",
                "sampling.width_trim_high",
            )
        },
        value=12.5,
    )
    tuned = sw.best_recipe(paper, "both", best)
    sw.write_best(tmp_path / "best.toml", tuned, "s", best, "the lowest CV error")
    back = recipes.load(tmp_path / "best.toml")
    assert back == tuned
    assert (back.train.lr, back.train.epochs, back.train.tilt_dim) == (0.004, 12, 24)
    assert back.deploy.candidates == 77
    assert back.deploy.width_range_mm == pytest.approx((5.0 + 0.1 * 4.7, 9.7))
    # everything else is the paper recipe's
    assert back.model_copy(update={"train": paper.train, "deploy": paper.deploy}) == paper
    assert tomllib.loads(to_toml(paper.as_dict())) is not None


def test_empty_space_is_refused():
    fixed = recipes.from_dict(
        {
            **tomllib.loads(recipe_text()),
            "sweep": {
                "sampling": {
                    "candidates": 100,
                    "sampling": "uniform",
                    "strategy": "closest",
                    "risk": 1.0,
                    "width_trim_low": 0.0,
                    "width_trim_high": 0.0,
                }
            },
        }
    )
    with pytest.raises(UserError, match="search space is empty"):
        search_space(fixed.sweep, "sampling")
    assert search_space(fixed.sweep, "model")  # the model space is still the default one


# --- the objective ----------------------------------------------------------------------------


def test_oracle_follows_a_noisy_curve():
    rng = np.random.default_rng(1)
    w = rng.uniform(5, 9.7, 50)
    true = lambda x: 20 + 170 / (1 + np.exp(-(x - 7) / 0.5))  # noqa: E731
    oracle = Oracle.fit(w, true(w) + rng.normal(0, 6, 50))
    grid = np.linspace(5.5, 9.2, 30)
    assert np.mean(np.abs(oracle(grid) - true(grid))) < 5.0  # well under the 6 deg noise


def _finished_trial(value: float, per_object: dict[str, float], baseline: bool = False):
    attrs = {sw.OBJECT_ERRORS: per_object, **({sw.BASELINE: True} if baseline else {})}
    dist = {"model.lr": optuna.distributions.FloatDistribution(1e-4, 1e-2, log=True)}
    return optuna.trial.create_trial(
        params={"model.lr": 1e-3}, distributions=dist, value=value, user_attrs=attrs
    )


@pytest.mark.parametrize(
    ("offsets", "adopted"),
    [
        ([-3.0, -2.5, -3.5, -2.8, -3.1, -2.9], True),  # better on every object: adopted
        ([-9.0, 4.0, -6.0, 5.0, -4.0, 3.0], False),  # better on average, within 1 SE: not
        ([1.0, 0.5, 1.2, 0.8, 1.1, 0.9], False),  # the recipe's own is the lowest
    ],
)
def test_best_toml_keeps_the_recipe_unless_a_trial_is_clearly_better(offsets, adopted):
    objects = [f"obj{i}" for i in range(len(offsets))]
    base = {o: 20.0 + i for i, o in enumerate(objects)}
    other = {o: base[o] + d for o, d in zip(objects, offsets, strict=True)}
    study = optuna.create_study()
    study.add_trial(_finished_trial(float(np.mean(list(base.values()))), base, baseline=True))
    study.add_trial(_finished_trial(float(np.mean(list(other.values()))), other))
    chosen, why = sw.choose(study)
    assert chosen.number == (1 if adopted else 0), why
    assert ("SE" in why) == (chosen.number != study.best_trial.number or adopted)


def test_folds_hold_out_every_training_object_once_and_never_a_test_object(tiny):
    data_dir, recipe_path = tiny
    r = recipes.load(recipe_path)
    data = load_dataset(data_dir)
    cv = CrossValidation(data, excluded_objects(data, UNSEEN), 3, 0.1, 0)
    held = [o for f in cv.folds for o in f.held_objects]
    assert sorted(held) == sorted(set(data["object_id"].tolist()) - set(UNSEEN))
    assert not set(cv.data["object_id"].tolist()) & set(UNSEEN)
    for f in cv.folds:
        trained = set(cv.objects[f.train]) | set(cv.objects[f.val])
        assert not trained & set(f.held_objects)
        assert set(cv.objects[f.val]) and not set(cv.objects[f.val]) & set(cv.objects[f.train])
    # The selection error sees the width rule: a range that only reaches the top angles
    # (9.2-9.7 mm swings to about 190 deg) costs far more than the full range.
    settings = r.train.model_copy(update={"epochs": 20, "patience": 20, "lr": 0.01})
    fits = [cv.fit(f, "combined", settings, None) for f in cv.folds]

    def error(rule: DeploySettings) -> float:
        return float(
            np.concatenate(
                [
                    cv.selection_errors(f, [m], rule, (5.0, 9.7), [45, 90, 135])
                    for f, m in zip(cv.folds, fits, strict=True)
                ]
            ).mean()
        )

    full = error(DeploySettings(candidates=100))
    high = error(DeploySettings(width_range_mm=(9.2, 9.7)))
    assert full < 50 and high > full + 30, (full, high)
    held_mae = np.concatenate([cv.angle_errors(f, m) for f, m in zip(cv.folds, fits, strict=True)])
    assert held_mae.mean() < 45  # 20 epochs learn the width and the object (spread: 20-190 deg)


def test_sweep_values_do_not_depend_on_the_test_objects(tmp_path, tiny):
    """The same sweep on a dataset whose test objects are scrambled gives identical values."""
    _, recipe_path = tiny
    seeded = tmp_path / "seeded.toml"
    seeded.write_text(recipe_text().replace("[sweep]\n", "[sweep]\nseed = 3\n"))
    values = []
    for k, scramble in enumerate((set(), set(UNSEEN))):
        data = make_dataset(tmp_path / f"data{k}", scramble=scramble)
        req = sw.SweepRequest(
            seeded, "s", 2, dataset=data, space="both", out=tmp_path / f"out{k}", record=False
        )
        res = sw.run(req)
        values.append([(t["number"], t["value"], t["params"]) for t in res["top"]])
        assert res["excluded_objects"] == sorted(UNSEEN)
    assert values[0] == values[1] and len(values[0]) == 2


# --- the command ------------------------------------------------------------------------------


def test_cli_sqlite_sweep_results_and_resume(tmp_path, tiny, home):
    data_dir, recipe_path = tiny
    out = tmp_path / "out"
    args = [
        "sweep",
        recipe_path,
        "--study",
        "laptop",
        "--dataset",
        data_dir,
        "--out",
        out,
        "--space",
        "both",
    ]
    res = run_sweep_cli(*args, "--trials", 3, "--json", home=home)
    assert res.returncode == 0, res.stderr
    first = json.loads(res.stdout)
    assert first["states"]["complete"] + first["states"]["pruned"] == 3
    assert first["trials_run_here"] == 3 and first["states"]["running"] == 0
    for name in ("history", "importance"):
        assert Path(first["files"][name]).read_bytes()[:4] == b"\x89PNG"
    assert (out / "sweep.db").is_file() and (out / "sweep.rrd").stat().st_size > 0
    printed = subprocess.run(
        [*rerun_cli(), "rrd", "print", out / "sweep.rrd"], capture_output=True, text=True
    ).stdout
    for t in first["top"]:  # a complete trial has the curves of every fold, under its number
        for part in ("train", "val"):
            assert f"sweep/trial-{t['number']:03d}/fold-2/{part}/loss" in printed
    best = recipes.load(out / "best.toml")
    p = first["best"]["params"]
    assert best.train.lr == pytest.approx(p["model.lr"])
    assert best.train.tilt_dim == p["model.tilt_dim"]
    assert best.deploy.candidates == p["sampling.candidates"]
    assert best.deploy.strategy == p["sampling.strategy"]
    lowest = min(first["top"], key=lambda t: t["value"])
    chosen = first["best"]
    assert chosen["number"] == lowest["number"] or "the recipe's own" in chosen["why"]
    study = optuna.load_study(study_name="laptop", storage=f"sqlite:///{out / 'sweep.db'}")
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    cv_objects = set(load_dataset(data_dir)["object_id"].tolist()) - set(UNSEEN)
    for t in done:  # the per-object errors that `choose` compares average to the objective
        per_object = t.user_attrs[sw.OBJECT_ERRORS]
        assert set(per_object) <= cv_objects and len(per_object) >= 2
    assert sum(t.user_attrs.get(sw.BASELINE, False) for t in study.trials) == 1

    # The same study asked for 4 runs only the missing one; the first recording is kept.
    res = run_sweep_cli(*args, "--trials", 4, "--json", home=home)
    assert res.returncode == 0, res.stderr
    second = json.loads(res.stdout)
    assert second["trials_run_here"] == 1
    assert second["states"]["complete"] + second["states"]["pruned"] == 4
    assert (out / "sweep-1.rrd").is_file()
    # a table, not JSON, without --json
    res = run_sweep_cli(*args, "--trials", 4, "--no-record", home=home)
    assert res.returncode == 0 and "best trials" in res.stdout, res.stderr


def _one_error_line(res) -> str:
    assert res.returncode == 2, (res.stdout, res.stderr)
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("swingctl: error:")]
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    return lines[0]


@pytest.mark.parametrize(
    ("storage", "expect"),
    [
        ("not-a-url", "want sqlite"),
        ("mysql://root@localhost/db", "want sqlite"),
        ("postgresql://postgres@127.0.0.1:1/nowhere", "cannot open the study storage"),
        ("postgresql://user:secret@127.0.0.1:1/x", "user:\\*\\*\\*@"),  # never the password
        ("sqlite:////nonexistent-dir/x/sweep.db", "cannot open the study storage"),
    ],
)
def test_bad_storage_is_refused(storage, expect):
    with pytest.raises(UserError, match=expect) as err:
        sw.open_storage(storage, (1, 3))
    assert "secret" not in str(err.value)


def test_bad_input_gets_one_line_and_exit_2(tmp_path, tiny, home):
    data_dir, recipe_path = tiny
    base = [
        "sweep",
        recipe_path,
        "--study",
        "s",
        "--trials",
        1,
        "--dataset",
        data_dir,
        "--out",
        tmp_path,
        "--no-record",
    ]
    line = _one_error_line(run_sweep_cli(*base, "--storage", "not-a-url", home=home))
    assert "want sqlite" in line
    sw.run(sw.SweepRequest(recipe_path, "s", 1, dataset=data_dir, out=tmp_path, record=False))
    line = _one_error_line(run_sweep_cli(*base, "--space", "sampling", home=home))
    assert "exists with another search space" in line
    empty = tmp_path / "empty.toml"
    empty.write_text(
        recipe_text(
            extra='\n[sweep.sampling]\ncandidates = 100\nsampling = "uniform"\n'
            'strategy = "closest"\nrisk = 1.0\nwidth_trim_low = 0.0\nwidth_trim_high = 0.0\n',
            sweep="",
        )
    )
    line = _one_error_line(
        run_sweep_cli(*base[:1], empty, *base[2:], "--space", "sampling", home=home)
    )
    assert "search space is empty" in line


def test_a_study_refuses_another_space_objective_or_dataset(tmp_path, tiny):
    data_dir, recipe_path = tiny
    sw.run(sw.SweepRequest(recipe_path, "s", 1, dataset=data_dir, out=tmp_path, record=False))
    narrowed = tmp_path / "narrow.toml"
    narrowed.write_text(recipe_text().replace("lr = {low = 0.001", "lr = {low = 0.002"))
    with pytest.raises(UserError, match="another search space.*distributions"):
        sw.run(sw.SweepRequest(narrowed, "s", 1, dataset=data_dir, out=tmp_path))
    with pytest.raises(UserError, match="another search space.*objective"):
        sw.run(sw.SweepRequest(recipe_path, "s", 1, dataset=data_dir, out=tmp_path, space="both"))
    other = make_dataset(tmp_path / "other", seed=5)
    with pytest.raises(UserError, match="another search space.*dataset"):
        sw.run(sw.SweepRequest(recipe_path, "s", 1, dataset=other, out=tmp_path))
    # the same space joins (and has nothing left to do)
    res = sw.run(sw.SweepRequest(recipe_path, "s", 1, dataset=data_dir, out=tmp_path, record=False))
    assert res["trials_run_here"] == 0


def test_sampling_space_trains_each_fold_model_once(tmp_path, tiny, monkeypatch):
    """Only the deploy rule changes between sampling trials: fold models are trained once."""
    import swingctl.sweep.objective as objective

    data_dir, recipe_path = tiny
    calls: list[int] = []
    real_fit = objective.fit
    monkeypatch.setattr(objective, "fit", lambda *a, **k: calls.append(1) or real_fit(*a, **k))
    req = sw.SweepRequest(
        recipe_path, "s", 4, dataset=data_dir, space="sampling", out=tmp_path, record=False
    )
    res = sw.run(req)
    assert res["states"]["complete"] + res["states"]["pruned"] == 4
    assert res["objective"] == "selection_error_deg"
    assert set(res["best"]["params"]) <= {
        f"sampling.{k}"
        for k in ("candidates", "sampling", "strategy", "risk", "width_trim_low", "width_trim_high")
    }
    assert len(calls) <= 3 * 2  # folds x confident seeds, however many trials
    assert 0 < res["best"]["value"] < 90
