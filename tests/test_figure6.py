"""Fig. 6 explains itself: a legend per object, tick labels that do not collide, and beside the
measured points of (b) each object's predicted curve, as the paper's Fig. 6b pairs them."""

from __future__ import annotations

import numpy as np

from swingctl.learn.report import figure6


def _overlap(labels) -> bool:
    boxes = [t.get_window_extent() for t in labels if t.get_text()]
    return any(p.overlaps(q) for i, p in enumerate(boxes) for q in boxes[i + 1 :])


def test_figure6_has_legends_readable_ticks_and_predicted_curves(tmp_path) -> None:
    rng = np.random.default_rng(0)
    names = np.array(["foam-7.3g@115mm"] * 20 + ["plastic-14.5g@160mm"] * 20)
    scores = rng.normal(size=(40, 2)) * 1e-3 + 12345.6789  # long, crowded tick values
    widths = rng.uniform(5, 9.7, 40)
    angles = 20 * widths + rng.normal(0, 5, 40)
    grid = np.linspace(5, 9.7, 30)
    curves = {n: (grid, 20 * grid + k) for k, n in enumerate(sorted(set(names)))}
    ev = np.array([0.6, 0.3])
    fig = figure6(tmp_path / "fig6.png", scores, names, widths, angles, ev, curves)
    assert (tmp_path / "fig6.png").stat().st_size > 10_000
    a, b = fig.axes
    assert [t.get_text() for t in a.get_legend().get_texts()] == [
        "1: foam-7.3g@115mm",
        "2: plastic-14.5g@160mm",
    ]
    assert {t.get_text() for t in b.get_legend().get_texts()} == {
        "measured",
        "predicted (combined)",
    }
    lines = [ln for ln in b.get_lines() if len(ln.get_xdata()) == len(grid)]
    assert len(lines) == 2  # one predicted curve per object, in its colour
    fig.canvas.draw()
    for ax in (a, b):
        assert not _overlap(ax.get_xticklabels()), [t.get_text() for t in ax.get_xticklabels()]
        assert not _overlap(ax.get_yticklabels())
    # without curves (no model at hand) the figure still says what its points are
    fig = figure6(tmp_path / "f.png", scores, names, widths, angles, ev)
    assert [t.get_text() for t in fig.axes[1].get_legend().get_texts()] == ["measured"]


def test_the_predicted_curve_is_the_models_own_prediction(tmp_path) -> None:
    """Each object's curve is the mean over its explorations of what the model predicts at each
    width: the same numbers as the deploy path (predict_widths) gives."""
    from stages.train import embed, predict_widths, to_tensors
    from swingctl.data.splits import make_split
    from swingctl.learn.evaluate import _predicted_curves
    from swingctl.learn.runs import load_run
    from swingctl.learn.train import (
        load_dataset,
        settings_for,
        to_arrays,
        train_run,
    )
    from tests.learning.conftest import make_dataset

    root = make_dataset(tmp_path / "data", n_objects=8, trials=10)
    data = load_dataset(root)
    settings = settings_for(data, epochs=1)
    split = make_split(data, "unseen", settings.val_fraction_for("unseen"))
    train_run(data, "combined", split, settings, tmp_path / "run")
    model, config = load_run(tmp_path / "run")
    from stages.train import Stats

    stats = Stats.from_dict(config["stats"])
    test = to_arrays(data).take(split.test)
    objects = np.asarray(data["object_id"])[split.test]
    emb = embed(model, to_tensors(test, stats, "combined"))
    curves = _predicted_curves(model, stats, emb, objects, test.width_mm)
    assert set(curves) == set(objects.tolist())
    name = sorted(curves)[0]
    grid, pred = curves[name]
    assert grid.shape == pred.shape == (60,)
    mine = np.flatnonzero(objects == name)
    direct = np.mean(
        [
            predict_widths(model, stats, test.tilt[i], test.shake[i], grid, int(test.friction[i]))
            for i in mine
        ],
        axis=0,
    )
    np.testing.assert_allclose(pred, direct, rtol=1e-4, atol=1e-3)
