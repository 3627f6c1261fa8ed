"""Issue 17, training: the fast path trains what today's did, side-by-side runs match
sequential ones, and --device is checked before anything runs (tests on the CPU)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from stages.train import TrainSettings, fit, resolve_device, set_default_threads
from swingctl.data.splits import make_split
from swingctl.learn.train import load_dataset, to_arrays, train_all
from tests.learning.conftest import TINY_TRAIN

ROOT = Path(__file__).resolve().parents[2]
SWINGCTL = Path(sys.executable).with_name("swingctl")


def _bench():
    spec = importlib.util.spec_from_file_location("bench_train", ROOT / "benchmarks/bench_train.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _arrays(small_dataset: Path):
    data = load_dataset(small_dataset)
    split = make_split(data, "seen", 0.1)
    a = to_arrays(data)
    return a.take(split.train), a.take(split.val)


def test_fast_fit_trains_the_same_model_as_todays_loop(small_dataset: Path) -> None:
    tr, va = _arrays(small_dataset)
    s = TrainSettings(**{**TINY_TRAIN, "epochs": 4, "patience": 4})
    variant = "combined"
    old = _bench().fit_today(variant, tr, va, s)
    new = fit(variant, tr, va, s, num_threads=1)
    assert [h["val_loss"] for h in new.history] == pytest.approx(
        [h["val_loss"] for h in old.history], rel=1e-5
    )
    for k, v in old.model.state_dict().items():
        torch.testing.assert_close(new.model.state_dict()[k], v, rtol=1e-4, atol=1e-6)


def test_fit_returns_a_cpu_model_and_restores_the_thread_count(small_dataset: Path) -> None:
    tr, va = _arrays(small_dataset)
    before = torch.get_num_threads()
    r = fit("tilt", tr, va, TrainSettings(**{**TINY_TRAIN, "epochs": 2}), num_threads=2)
    assert {p.device.type for p in r.model.parameters()} == {"cpu"}
    assert torch.get_num_threads() == before
    assert not torch.are_deterministic_algorithms_enabled()


def test_runs_side_by_side_match_runs_in_turn(small_dataset: Path, tmp_path: Path) -> None:
    kw = {"variants": ("none", "tilt"), "splits": ("seen",), "reuse": False}
    # at the side-by-side runs' one thread each: a run's last bits depend on its thread count
    set_default_threads(1)
    try:
        seq = train_all(small_dataset, tmp_path / "seq", **kw)
    finally:
        set_default_threads(None)
    par = train_all(small_dataset, tmp_path / "par", parallel=2, **kw)
    assert [(s["variant"], s["split"]) for s in par] == [(s["variant"], s["split"]) for s in seq]
    for a, b in zip(seq, par, strict=True):
        assert b["val_loss"] == pytest.approx(a["val_loss"], rel=1e-4), (a, b)
        assert Path(b["run"], "config.json").is_file()


def test_resolve_device() -> None:
    assert resolve_device("cpu") == "cpu"
    assert resolve_device("auto") == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(ValueError, match="unknown device"):
        resolve_device("tpu")


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a GPU")
@pytest.mark.parametrize(
    "argv",
    [
        ["train", "DS", "--variant", "tilt", "--split", "seen", "--out", "OUT"],
        ["reproduce", "recipes/smoke.toml", "--out", "OUT"],
        ["swing", "--run", "OUT", "--target", "90"],
        ["sweep", "recipes/smoke.toml", "--study", "s", "--trials", "1", "--out", "OUT"],
    ],
    ids=["train", "reproduce", "swing", "sweep"],
)
def test_device_cuda_without_a_gpu_is_one_line_exit_2(
    argv: list[str], small_dataset: Path, tmp_path: Path
) -> None:
    args = [
        str(small_dataset) if a == "DS" else str(tmp_path / "o") if a == "OUT" else a for a in argv
    ]
    for device, words in (("cuda", "sees no CUDA GPU"), ("tpu", "unknown device")):
        r = subprocess.run(
            [str(SWINGCTL), *args, "--device", device, "--no-record"]
            if argv[0] != "swing"
            else [str(SWINGCTL), *args, "--device", device],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2, (r.returncode, r.stderr)
        assert len(lines) == 1 and lines[0].startswith("swingctl: error:"), r.stderr
        assert words in lines[0], lines[0]
    assert not (tmp_path / "o").exists()  # refused before anything was written


def test_checkpoints_load_with_the_model_on_the_device_asked(small_dataset: Path, tmp_path) -> None:
    from swingctl.deploy.swing_up import load_predictor

    train_all(small_dataset, tmp_path / "runs", variants=("tilt",), splits=("seen",))
    p = load_predictor(tmp_path / "runs" / "tilt-seen", device="cpu")
    data = load_dataset(small_dataset)
    angles, _ = p(data.tilt[0], data.shake[0], np.linspace(10, 40, 5))
    assert np.isfinite(angles).all() and angles.shape == (5,)


def test_ensemble_seeds_side_by_side(small_dataset: Path, tmp_path: Path) -> None:
    from swingctl.learn.train import train_ensemble

    s = TrainSettings(**{**TINY_TRAIN, "epochs": 3})
    seq = train_ensemble(small_dataset, tmp_path / "a", "tilt", "seen", (0, 1), s)
    par = train_ensemble(small_dataset, tmp_path / "b", "tilt", "seen", (0, 1), s, parallel=2)
    assert [r["seed"] for r in par] == [0, 1]
    for a, b in zip(seq, par, strict=True):
        assert b["val_loss"] == pytest.approx(a["val_loss"], rel=1e-4)
