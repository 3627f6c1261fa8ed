"""Issue 34: a drop model beside the angle model, and a deploy rule that keeps the object."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from stages.deploy import DeploySettings, choose
from stages.drop import DropModel, fit_drop, reliability
from tests.conftest import run_cli


def synthetic(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Objects whose grip lets go past a width threshold that moves with their properties:
    embeddings that carry two physical directions (most of their variance) and noise."""
    rng = np.random.default_rng(seed)
    props = rng.normal(size=(n, 2))
    mixing = np.random.default_rng(99).normal(size=(2, 40))  # the same embedding map
    emb = props @ mixing + 0.1 * rng.normal(size=(n, 40))
    width = rng.uniform(-1.7, 1.7, n)
    p = 1 / (1 + np.exp(-4 * (width - (0.6 * props[:, 0] + 0.4))))
    return emb, width, rng.uniform(size=n) < p, p


def test_the_drop_model_recovers_the_probability_and_is_calibrated_on_new_objects() -> None:
    emb, width, dropped, _ = synthetic(2000, 0)
    model = fit_drop(emb, width, dropped)
    new_emb, new_width, new_dropped, truth = synthetic(4000, 1)
    p = model.probability(new_emb, new_width)
    assert np.abs(p - truth).mean() < 0.03  # the width threshold found, object by object
    width_only = fit_drop(np.zeros((2000, 0)), width, dropped).probability(np.zeros(0), new_width)
    assert np.abs(width_only - truth).mean() > 0.1  # the embedding is what tells them apart
    for row in reliability(p, new_dropped):
        if row["trials"] >= 200:  # within three binomial sds of what the bin observed
            sd = np.sqrt(row["predicted"] * (1 - row["predicted"]) / row["trials"])
            assert abs(row["predicted"] - row["observed"]) < 3 * sd + 0.02, row


def test_the_drop_model_is_the_same_bits_every_time_and_survives_json() -> None:
    emb, width, dropped, _ = synthetic(500, 2)
    a, b = fit_drop(emb, width, dropped), fit_drop(emb, width, dropped)
    assert a == b
    again = DropModel.from_dict(json.loads(json.dumps(a.to_dict())))
    assert np.array_equal(again.probability(emb, width), a.probability(emb, width))


def test_the_safe_rule_keeps_only_widths_under_max_drop_and_says_when_none_reach() -> None:
    widths = np.linspace(5.0, 10.0, 11)
    predictions = np.linspace(40.0, 190.0, 11)  # wider: further
    drop = np.linspace(0.0, 0.5, 11)  # wider: likelier to let go
    paper = choose(widths, predictions, 180.0, DeploySettings(max_drop=1.0), drop=drop)
    assert paper.width_mm == pytest.approx(9.5) and paper.reachable  # the paper's rule
    safe = choose(widths, predictions, 180.0, DeploySettings(max_drop=0.2), drop=drop)
    assert safe.drop_probability < 0.2 and safe.width_mm == pytest.approx(6.5)
    assert not safe.reachable and safe.safe_widths == 4  # 85 deg at best: reported
    low = choose(widths, predictions, 70.0, DeploySettings(max_drop=0.2), drop=drop)
    assert low.reachable and low.width_mm == pytest.approx(6.0)  # a safe width reaches it
    none_safe = choose(widths, predictions, 180.0, DeploySettings(max_drop=0.01), drop=drop + 0.1)
    assert none_safe.width_mm == 5.0 and none_safe.safe_widths == 0  # the least risky


@pytest.fixture(scope="module")
def runs(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    home = tmp_path_factory.mktemp("home-drop")
    for variant in ("combined", "none"):
        args = ["train", tiny_dataset[0], "--variant", variant, "--split", "unseen"]
        res = run_cli([*args, "--out", out / f"{variant}-unseen", "--epochs", "2", "--no-record"],
                      home)  # fmt: skip
        assert res.returncode == 0, res.stderr
    return out


def test_eval_swing_puts_the_safe_rules_beside_the_papers_with_the_drop_models_calibration(
    runs, tiny_recipe_file, home, tmp_path
) -> None:
    report = tmp_path / "report"
    args = ["eval-swing", tiny_recipe_file, "--run", runs, "--trials", "1", "--out", report]
    res = run_cli([*args, "--no-record", "--json"], home)
    assert res.returncode == 0, res.stderr
    rows = pq.read_table(report / "swings.parquet").to_pylist()
    methods = {r["method"] for r in rows}
    assert {"combined/closest", "combined/closest-safe", "none/closest"} <= methods
    for r in rows:
        if r["method"] == "combined/closest-safe":
            assert r["drop_probability"] < 0.05 or r["safe_widths"] == 0, r
        if r["method"] == "combined/closest":
            assert r["safe_widths"] is None  # the paper's rule: no drop model asked
    table = (report / "table3.md").read_text()
    assert "combined/closest: the paper's" in table
    assert "combined/closest-safe: only the widths whose predicted P(drop) < 0.05" in table
    assert "The drop model's calibration (combined)" in table
    saved = json.loads((runs / "combined-unseen" / "drop.json").read_text())
    assert saved["variant"] == "combined" and saved["model"]["trials"] > 0
    assert "closest-safe beats closest" in json.loads(res.stdout)["checks"]


def test_few_drops_close_to_separable_still_give_a_finite_fit() -> None:
    """12 drops in 540 trials, all at the widest widths (as the quick recipe's training
    objects have them): a full Newton step overshot here without bound (a bias of -1e11, every
    P(drop) 0); the backtracking steps keep the fit finite and the widest widths risky."""
    emb, width, _, _ = synthetic(540, 3)  # an embedding of two physical directions
    dropped = width > np.sort(width)[-13]
    model = fit_drop(emb, width, dropped)
    assert abs(model.bias) < 100 and np.all(np.isfinite(model.coef))
    p = model.probability(emb, width)
    assert p[dropped].min() > 0.05 > np.median(p[~dropped])
