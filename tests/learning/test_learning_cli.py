"""`train` and `eval` through the CLI: outputs, refusals, and bad input as one line, exit 2."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import typer
from typer.testing import CliRunner

from swingctl.commands.learn import register
from swingctl.learn.metrics import mae
from swingctl.learn.train import train_all
from tests.learning.conftest import make_dataset

runner = CliRunner()


@pytest.fixture(scope="module")
def app() -> typer.Typer:
    a = typer.Typer()
    register(a)
    return a


def train(app: typer.Typer, dataset: Path, variant: str, split: str, out: Path, *extra: str):
    return runner.invoke(
        app,
        [
            "train",
            str(dataset),
            "--variant",
            variant,
            "--split",
            split,
            "--out",
            str(out),
            "--epochs",
            "3",
            *extra,
        ],
    )


def one_line_error(result, fragment: str) -> None:
    assert result.exit_code == 2, (result.exit_code, result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], result.stderr
    assert "Traceback" not in result.stdout + result.stderr


def test_train_writes_a_run_folder_json_and_recording(app, small_dataset: Path, tmp_path) -> None:
    rec = tmp_path / "train.rrd"
    r = train(
        app, small_dataset, "tilt", "seen", tmp_path / "run", "--recording", str(rec), "--json"
    )
    assert r.exit_code == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["variant"] == "tilt" and summary["epochs"] == 3
    assert {"val_loss", "train_loss", "seconds", "val_mae_deg"} <= set(summary)
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert config["variant"] == "tilt" and config["split"] == "seen"
    assert config["settings"]["epochs"] == 3
    curves = pd.read_csv(tmp_path / "run" / "curves.csv")
    assert list(curves["epoch"]) == [1, 2, 3]
    assert rec.is_file() and rec.stat().st_size > 0
    # retraining the same run in place is allowed and reproduces it
    weights = (tmp_path / "run" / "model.pt").read_bytes()
    assert train(app, small_dataset, "tilt", "seen", tmp_path / "run", "--no-record").exit_code == 0
    assert (tmp_path / "run" / "model.pt").read_bytes() == weights


def test_train_refuses_to_overwrite_another_run(app, small_dataset: Path, tmp_path) -> None:
    run = tmp_path / "run"
    assert train(app, small_dataset, "none", "seen", run, "--no-record").exit_code == 0
    r = train(app, small_dataset, "pp", "seen", run, "--no-record")
    one_line_error(r, "holds a different run")
    assert json.loads((run / "config.json").read_text())["variant"] == "none"
    r = train(app, small_dataset, "pp", "seen", run, "--no-record", "--force")
    assert r.exit_code == 0 and json.loads((run / "config.json").read_text())["variant"] == "pp"


def test_bad_input_is_one_line_and_exit_2(app, small_dataset: Path, tmp_path) -> None:
    one_line_error(
        train(app, tmp_path / "nope", "tilt", "seen", tmp_path / "r1", "--no-record"),
        "no such dataset folder",
    )
    corrupt = tmp_path / "corrupt"
    shutil.copytree(small_dataset, corrupt)
    (corrupt / "shards" / "shard-00000.parquet").write_bytes(b"garbage")
    one_line_error(
        train(app, corrupt, "tilt", "seen", tmp_path / "r2", "--no-record"), "corrupt shard"
    )
    # a variant or split outside the choices is typer's usage error: one line through the real
    # CLI (tests/test_cli_errors.py); here, on a bare app, exit 2 and the value named
    for args, bad in ((("lidar", "seen"), "'lidar'"), (("tilt", "half"), "'half'")):
        r = train(app, small_dataset, *args, tmp_path / "r3", "--no-record")
        assert r.exit_code == 2 and bad in r.stderr, r.stderr
    missing = make_dataset(tmp_path / "missing", unseen=["tape-1.0g@1mm"])
    one_line_error(
        train(app, missing, "tilt", "unseen", tmp_path / "r5", "--no-record"), "tape-1.0g@1mm"
    )
    bad_settings = make_dataset(tmp_path / "bad-settings", train={"epochz": 3})
    one_line_error(
        train(app, bad_settings, "tilt", "seen", tmp_path / "r6", "--no-record"), "epochz"
    )
    assert not any((tmp_path / f"r{k}").exists() for k in range(1, 7))


@pytest.fixture(scope="module")
def evaluated(app, small_dataset: Path, tmp_path_factory: pytest.TempPathFactory):
    runs = tmp_path_factory.mktemp("runs")
    variants = ("none", "pp", "tilt", "shake", "combined", "end-to-end", "random")
    from swingctl.learn.train import load_dataset, settings_for

    settings = settings_for(load_dataset(small_dataset), epochs=4)
    summaries = train_all(small_dataset, runs, variants, ("seen", "unseen"), settings)
    assert len(summaries) == 12  # random is a baseline: nothing to train
    report = tmp_path_factory.mktemp("report")
    r = runner.invoke(
        app, ["eval", str(small_dataset), "--runs", str(runs), "--out", str(report), "--json"]
    )
    assert r.exit_code == 0, r.stderr
    return runs, report, json.loads(r.stdout)


def test_eval_writes_the_report(evaluated) -> None:
    _, report, payload = evaluated
    names = {p.name for p in report.iterdir()}
    assert {
        "report.md",
        "report.json",
        "table1.csv",
        "table2.csv",
        "fig6.png",
        "predictions.parquet",
    } <= names
    assert (report / "fig6.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    t1 = payload["table1"]
    for split in ("seen", "unseen"):
        assert set(t1[split]) == {
            "random",
            "none",
            "pp",
            "tilt",
            "shake",
            "combined",
            "noise-floor",
        }
        assert set(payload["table2"][split]) == {
            "random",
            "tilt",
            "shake",
            "combined",
            "end-to-end",
        }
    assert len(payload["findings"]) == 9
    assert {f["verdict"] for f in payload["findings"]} <= {
        "holds",
        "fails",
        "unresolved at this size",
        "not tested",
    }
    assert payload["findings_basis"]["test_objects"] == 2
    assert "resamples" not in payload  # the resamples stay out of report.json
    md = (report / "report.md").read_text()
    assert "Table I" in md and "Table II" in md and "(12.9)" in md and "Findings" in md
    assert "Resting on 2 unseen test objects" in md


def table1_from_predictions(preds: pd.DataFrame) -> dict[tuple[str, str], tuple]:
    """Table I recomputed from predictions.parquet alone, per (variant, split): the cell (the
    error of the mean of the seeds' predictions), its interval (the same bootstrap over the
    split's test objects, their trials together, and the seeds drawn with replacement, in
    ascending order), and each seed's MAE."""
    from swingctl.data.splits import SPLITS
    from swingctl.learn import intervals as iv

    out = {}
    for (variant, split), g in preds.groupby(["variant", "split"]):
        g = g.assign(seed=g["seed"].fillna(-1).astype(int))
        wide = g.pivot(index="seed", columns="trial_id", values="predicted_angle_deg")
        wide = wide.sort_index()
        trials = g.drop_duplicates("trial_id").set_index("trial_id").loc[wide.columns]
        truth = trials["final_angle_deg"].to_numpy()
        codes, n = iv.object_codes(trials["object_id"].to_numpy())
        draws = iv.draw(n, stream=SPLITS.index(split))
        samples = iv.resampled_ensemble_means(wide.to_numpy(), truth, codes, draws)
        got = iv.interval(samples, n, iv.ERROR)
        cell = float(np.abs(wide.to_numpy().mean(0) - truth).mean())
        per_seed = {
            int(k): float(np.abs(row.to_numpy() - truth).mean()) for k, row in wide.iterrows()
        }
        out[(variant, split)] = (cell, got, per_seed)
    return out


def assert_table1_recomputes(payload: dict, preds: pd.DataFrame) -> None:
    cells = table1_from_predictions(preds)
    assert {(v, s) for s, row in payload["table1"].items() for v in row} == set(cells)
    for (variant, split), (point, interval, per_seed) in cells.items():
        assert payload["table1"][split][variant] == pytest.approx(point)
        assert interval is not None
        assert payload["table1_intervals"][split][variant] == pytest.approx(list(interval))
        assert interval[0] <= point <= interval[1]
        by_seed = payload["seed_mae"].get(f"{split}/{variant}")
        if by_seed is not None:  # the learned variants: each seed's own error
            assert {int(k): v for k, v in by_seed.items()} == pytest.approx(per_seed)


def test_eval_intervals_resample_the_predictions_files_objects(evaluated) -> None:
    """Each Table I cell and interval, recomputed from predictions.parquet: the same bootstrap
    over the split's test objects (their trials together) gives the same interval."""
    _, report, payload = evaluated
    assert_table1_recomputes(payload, pd.read_parquet(report / "predictions.parquet"))


def test_eval_numbers_match_the_predictions_file(evaluated, small_dataset: Path) -> None:
    _, report, payload = evaluated
    preds = pd.read_parquet(report / "predictions.parquet")
    assert {"trial_id", "variant", "split", "predicted_angle_deg"} <= set(preds.columns)
    for (variant, split), g in preds.groupby(["variant", "split"]):
        ensemble = g.groupby("trial_id")[["predicted_angle_deg", "final_angle_deg"]].mean()
        assert payload["table1"][split][variant] == pytest.approx(
            mae(ensemble["predicted_angle_deg"].to_numpy(), ensemble["final_angle_deg"].to_numpy())
        )
    unseen = preds[(preds.split == "unseen") & (preds.variant == "none")]
    held = set(
        json.loads((small_dataset / "manifest.json").read_text())["recipe"]["splits"][
            "unseen_test_objects"
        ]
    )
    assert set(unseen["object_id"]) == held
    assert np.all(preds[preds.split == "seen"].groupby("variant").size() == 24)


def test_train_all_reuses_identical_runs(evaluated, small_dataset: Path) -> None:
    runs, _, _ = evaluated
    from swingctl.learn.train import load_dataset, settings_for

    settings = settings_for(load_dataset(small_dataset), epochs=4)
    again = train_all(small_dataset, runs, ("tilt",), ("seen",), settings)
    assert again[0].get("cached") is True


def test_eval_refuses_runs_of_another_dataset_or_shape(app, evaluated, tmp_path) -> None:
    runs, _, _ = evaluated
    other = make_dataset(tmp_path / "other", frames=4)
    r = runner.invoke(app, ["eval", str(other), "--runs", str(runs), "--out", str(tmp_path / "o")])
    one_line_error(r, "shake frames")
    same_shape = make_dataset(tmp_path / "same", seed=5)
    r = runner.invoke(
        app, ["eval", str(same_shape), "--runs", str(runs), "--out", str(tmp_path / "o")]
    )
    one_line_error(r, "another dataset")
    r = runner.invoke(
        app, ["eval", str(other), "--runs", str(tmp_path / "none"), "--out", str(tmp_path / "o")]
    )
    one_line_error(r, "no such runs folder")


def test_losses_go_to_the_epoch_timeline(small_dataset: Path) -> None:
    from swingctl.data.splits import make_split
    from swingctl.learn.train import load_dataset, settings_for, train_run

    class Spy:
        def __init__(self) -> None:
            self.calls: list[tuple] = []

        def set_time(self, timeline: str, *, sequence: int) -> None:
            self.calls.append((timeline, sequence))

        def scalar(self, entity: str, value: float) -> None:
            self.calls.append((entity, round(value, 12)))

    data = load_dataset(small_dataset)
    spy = Spy()
    s = train_run(
        data, "none", make_split(data, "seen", 0.1), settings_for(data, epochs=2), recorder=spy
    )
    assert [c[0] for c in spy.calls] == ["epoch", "train/loss", "val/loss"] * 2
    assert [c[1] for c in spy.calls if c[0] == "epoch"] == [1, 2]
    assert s["run"] is None and s["epochs"] == 2


def test_eval_averages_a_runs_training_seeds_and_leaves_out_a_stranger(
    app, evaluated, small_dataset: Path, tmp_path: Path
) -> None:
    """Beside RUNS/tilt-unseen, its seeds folder (as reproduce trains it): Table I's cell is the
    seeds' mean, the interval resamples both, and a member trained with other settings than the
    run is left out with a note rather than mixed in."""
    from swingctl.learn.train import load_dataset, seeds_dir, settings_for, train_seeds

    runs = tmp_path / "runs"
    shutil.copytree(evaluated[0], runs)
    settings = settings_for(load_dataset(small_dataset), epochs=4)
    train_seeds(small_dataset, runs, {"tilt": (0, 1)}, settings=settings)
    members = seeds_dir(runs, "tilt")
    assert sorted(p.name for p in members.iterdir()) == ["seed-0", "seed-1"]
    stranger = settings.model_copy(update={"epochs": 2, "seed": 2})
    train_seeds(small_dataset, tmp_path / "other", {"tilt": (2,)}, settings=stranger)
    shutil.copytree(seeds_dir(tmp_path / "other", "tilt") / "seed-2", members / "seed-2")
    r = runner.invoke(
        app, ["eval", str(small_dataset), "--runs", str(runs), "--out", str(tmp_path / "rep"),
              "--json"],
    )  # fmt: skip
    assert r.exit_code == 0, r.stderr
    payload = json.loads(r.stdout)
    by_seed = payload["seed_mae"]["unseen/tilt"]
    assert set(by_seed) == {"0", "1"} and by_seed["0"] == pytest.approx(
        evaluated[2]["table1"]["unseen"]["tilt"]
    )  # seed 0 is the run itself
    # the ensemble's error: never above the mean of the seeds' (|mean| <= mean of |.|)
    assert payload["table1"]["unseen"]["tilt"] <= sum(by_seed.values()) / 2 + 1e-9
    assert payload["findings_basis"]["training_seeds"]["tilt"] == 2
    assert payload["findings_basis"]["training_seeds"]["none"] == 1
    assert any("tilt-unseen-ensemble: 1 run(s) trained with other" in n for n in payload["notes"])
    # every seed's predictions are in predictions.parquet, and Table I recomputes from it
    preds = pd.read_parquet(tmp_path / "rep" / "predictions.parquet")
    tilt = preds[(preds.variant == "tilt") & (preds.split == "unseen")]
    assert sorted(tilt["seed"].unique()) == [0, 1]
    assert tilt.groupby("seed").size().nunique() == 1  # every test trial, once per seed
    assert preds[preds.variant == "random"]["seed"].isna().all()  # a baseline has no seed
    assert_table1_recomputes(payload, preds)
    # another seed list removes the member it no longer names: it would be read as one
    train_seeds(small_dataset, runs, {"tilt": (0,)}, settings=settings)
    assert sorted(p.name for p in members.iterdir()) == ["seed-0"]
