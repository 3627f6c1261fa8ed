"""Run folders: round trip, one-batch prediction for deploy, and refusals."""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest

from stages.train import fit, predict_angles
from swingctl.common.errors import UserError
from swingctl.data.splits import make_split
from swingctl.learn import runs as checkpoint
from swingctl.learn.train import load_dataset, settings_for, to_arrays


@pytest.fixture(scope="module")
def saved(small_dataset: Path, tmp_path_factory: pytest.TempPathFactory):
    data = load_dataset(small_dataset)
    arrays, split = to_arrays(data), make_split(data, "seen", 0.1)
    s = settings_for(data, epochs=2)
    r = fit("combined", arrays.take(split.train), arrays.take(split.val), s)
    run = tmp_path_factory.mktemp("runs") / "combined-seen"
    config = checkpoint.make_config("combined", "seen", s, data, r, split.as_dict())
    checkpoint.save_run(run, r.model, config, r.history)
    return run, r, arrays.take(split.test), data


def test_round_trip_gives_the_same_predictions(saved) -> None:
    run, r, test, _ = saved
    model, config = checkpoint.load_run(run, variant="combined", split="seen")
    assert config["variant"] == "combined" and config["split"] == "seen"
    again = predict_angles(model, r.stats, test)
    assert np.array_equal(again, predict_angles(r.model, r.stats, test))
    assert {p.name for p in run.iterdir()} == {"config.json", "model.pt", "curves.csv"}


def test_predict_many_widths_in_one_batch(saved) -> None:
    run, r, test, _ = saved
    model, config = checkpoint.load_run(run)
    widths = np.array([12.0, 20.0, 31.5])
    got = checkpoint.predict(model, config, test.tilt[0], test.shake[0], widths)
    assert got.shape == (3,)
    one = test.take(np.zeros(3, dtype=int))
    one.width_mm = widths
    assert got == pytest.approx(predict_angles(r.model, r.stats, one), abs=1e-4)
    with pytest.raises(UserError, match="expects"):
        checkpoint.predict(model, config, test.tilt[0], test.shake[0, :2], widths)


def test_loading_another_variant_or_shape_is_refused(saved, tmp_path: Path) -> None:
    run, *_ = saved
    with pytest.raises(UserError, match="'combined' model, not the 'tilt'"):
        checkpoint.load_run(run, variant="tilt")
    with pytest.raises(UserError, match="shake frames"):
        checkpoint.load_run(run, shake_frames=65)
    # a config that claims another variant than its weights are
    liar = tmp_path / "liar"
    shutil.copytree(run, liar)
    cfg = json.loads((liar / "config.json").read_text())
    (liar / "config.json").write_text(json.dumps({**cfg, "variant": "tilt"}))
    with pytest.raises(UserError, match="weights do not fit a 'tilt' model"):
        checkpoint.load_run(liar)


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_corrupt_or_foreign_weights_are_refused(saved, tmp_path: Path) -> None:
    run, *_ = saved
    bad = tmp_path / "bad"
    shutil.copytree(run, bad)
    (bad / "model.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(UserError, match="weights do not fit"):
        checkpoint.load_run(bad)
    # a pickle that would run code when unpickled is refused by weights_only loading
    (bad / "model.pt").write_bytes(pickle.dumps(Path("/etc/passwd")))
    with pytest.raises(UserError, match="weights do not fit"):
        checkpoint.load_run(bad)
    with pytest.raises(UserError, match="not a swingctl run"):
        checkpoint.load_run(tmp_path)


def test_target_folder_protection(saved, tmp_path: Path) -> None:
    run, *_ = saved
    config = checkpoint.read_config(run)
    checkpoint.check_target(run, config, force=False)  # the same run: allowed
    other = {**config, "variant": "tilt"}
    with pytest.raises(UserError, match="holds a different run"):
        checkpoint.check_target(run, other, force=False)
    checkpoint.check_target(run, other, force=True)
    stuff = tmp_path / "stuff"
    stuff.mkdir()
    (stuff / "notes.txt").write_text("mine")
    with pytest.raises(UserError, match="not this run"):
        checkpoint.check_target(stuff, config, force=False)


def test_ensemble_of_seeds_gives_mean_and_spread(small_dataset: Path, tmp_path: Path) -> None:
    from swingctl.learn.train import train_ensemble

    data = load_dataset(small_dataset)
    out = tmp_path / "ens"
    summaries = train_ensemble(
        small_dataset, out, "tilt", "seen", (0, 1), settings_for(data, epochs=2)
    )
    assert [s["seed"] for s in summaries] == [0, 1]
    runs = checkpoint.load_ensemble(out, variant="tilt")
    assert len(runs) == 2 and len(checkpoint.load_ensemble(out / "seed-0")) == 1
    a = to_arrays(data)
    mean, spread = checkpoint.predict_ensemble(runs, a.tilt[0], a.shake[0], np.array([15.0, 30.0]))
    each = [
        checkpoint.predict(m, c, a.tilt[0], a.shake[0], np.array([15.0, 30.0])) for m, c in runs
    ]
    assert mean == pytest.approx((each[0] + each[1]) / 2)
    assert np.all(spread > 0)  # two seeds, two different models
    with pytest.raises(UserError, match="neither a run folder"):
        checkpoint.load_ensemble(tmp_path / "nothing")
