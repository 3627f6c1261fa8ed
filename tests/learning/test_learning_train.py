"""The training loop: determinism, early stopping, the callback, and that it learns."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from stages.train import Arrays, TrainSettings, compute_stats, fit, predict_angles
from swingctl.data.splits import make_split
from swingctl.learn.metrics import mae
from swingctl.learn.train import load_dataset, settings_for, to_arrays


@pytest.fixture(scope="module")
def seen(small_dataset: Path) -> tuple[Arrays, object, TrainSettings]:
    data = load_dataset(small_dataset)
    return to_arrays(data), make_split(data, "seen", 0.1), settings_for(data)


def test_same_seed_same_weights_and_predictions(seen) -> None:
    arrays, split, s = seen
    s = s.model_copy(update={"epochs": 3, "dropout": 0.2})
    tr, va = arrays.take(split.train), arrays.take(split.val)
    a, b = fit("combined", tr, va, s), fit("combined", tr, va, s)
    wa, wb = a.model.state_dict(), b.model.state_dict()
    assert wa.keys() == wb.keys()
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    test = arrays.take(split.test)
    pred_a = predict_angles(a.model, a.stats, test)
    assert np.array_equal(pred_a, predict_angles(b.model, b.stats, test))
    c = fit("combined", tr, va, s.model_copy(update={"seed": 1}))
    assert not np.array_equal(
        predict_angles(a.model, a.stats, test), predict_angles(c.model, c.stats, test)
    )


def test_learns_the_mass_from_touch(seen) -> None:
    """The angle's width midpoint moves with mass, visible only in the tilt fields."""
    arrays, split, s = seen
    tr, va, te = arrays.take(split.train), arrays.take(split.val), arrays.take(split.test)
    err = {}
    for variant in ("none", "tilt"):
        r = fit(variant, tr, va, s)
        err[variant] = mae(predict_angles(r.model, r.stats, te), te.angle_deg)
    assert err["none"] > 20  # width alone cannot know where the rise is
    assert err["tilt"] < 0.4 * err["none"], err


def test_early_stopping_keeps_the_best_epoch(seen) -> None:
    arrays, split, s = seen
    s = s.model_copy(update={"epochs": 60, "patience": 2, "lr": 0.05})  # too hot: it plateaus
    r = fit("none", arrays.take(split.train), arrays.take(split.val), s)
    assert r.stopped_early and len(r.history) == r.best_epoch + 2
    assert r.best_val_loss == min(h["val_loss"] for h in r.history)


def test_callback_sees_every_epoch_and_may_stop_the_run(seen) -> None:
    arrays, split, s = seen
    seen_epochs: list[tuple[int, float, float]] = []

    class Pruned(Exception):
        pass

    def cb(epoch: int, train_loss: float, val_loss: float) -> None:
        seen_epochs.append((epoch, train_loss, val_loss))
        if epoch == 3:
            raise Pruned

    with pytest.raises(Pruned):
        fit("pp", arrays.take(split.train), arrays.take(split.val), s, on_epoch=cb)
    assert [e for e, _, _ in seen_epochs] == [1, 2, 3]
    assert all(np.isfinite(t) and np.isfinite(v) for _, t, v in seen_epochs)
    assert not torch.are_deterministic_algorithms_enabled()  # the flag is restored


def test_normalisation_comes_from_training_trials_only(seen) -> None:
    arrays, split, s = seen
    tr = arrays.take(split.train)
    r = fit("pp", tr, arrays.take(split.val), s.model_copy(update={"epochs": 1}))
    assert r.stats == compute_stats(tr)
    assert r.stats.angle_mean == pytest.approx(tr.angle_deg.mean())
    assert r.stats.angle_mean != pytest.approx(arrays.angle_deg.mean())


def test_settings_forbid_unknown_keys() -> None:
    with pytest.raises(ValueError):
        TrainSettings(learning_rate=0.1)
