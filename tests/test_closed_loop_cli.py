"""The closed loop as a user runs it: `swingctl swing --closed-loop` and `swingctl eval-swing
--closed-loop --latency-sweep` as subprocesses on a recipe file, their recordings read back
with the Rerun SDK, and their bad input (one line, exit 2, nothing moved or written)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import run_cli
from tests.test_recording import read, scalars


@pytest.fixture(scope="module")
def runs(tiny_dataset, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("runs")
    home = tmp_path_factory.mktemp("home-cl")
    args = ["train", tiny_dataset[0], "--variant", "combined", "--split", "unseen"]
    res = run_cli([*args, "--out", out / "combined-unseen", "--epochs", "2", "--no-record"], home)
    assert res.returncode == 0, res.stderr
    return out


def test_swing_closed_loop_logs_every_estimate_and_the_retightening(runs, home, tmp_path):
    rec = tmp_path / "swing.rrd"
    args = ["swing", "--run", runs / "combined-unseen", "--target", "90", "--closed-loop"]
    res = run_cli([*args, "--recording", rec, "--json"], home)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["closed_loop"] is True and out["sensor_readings"] > 20
    assert out["retighten_reason"] in ("target", "apex", "open loop")
    logged = read(rec)
    estimated = scalars(logged["/deploy/feedback/angle/estimated"], 0)
    true = scalars(logged["/deploy/feedback/angle/true"], 0)
    readings = scalars(logged["/deploy/feedback/angle/reading"], 0)
    assert len(estimated) == len(readings) == out["sensor_readings"]  # 200 Hz, every sample
    assert len(true) == len(estimated)
    # the smoke recipe's sensor (0.5 deg noise): the estimate follows the true angle
    assert np.abs(np.subtract(estimated, true)).max() < 5.0
    assert "/deploy/feedback/predicted_stop" in logged
    assert "/deploy/feedback/retighten" in logged


def test_eval_swing_puts_the_closed_loop_beside_the_open_loop_and_sweeps_latency(
    runs, tiny_recipe_file, home, tmp_path
):
    report = tmp_path / "report"
    args = ["eval-swing", tiny_recipe_file, "--run", runs, "--trials", "1", "--closed-loop"]
    args += ["--latency-sweep", "0,500", "--out", report, "--no-record", "--json"]
    res = run_cli(args, home)
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    methods = summary["methods"]
    assert set(methods) == {"combined/closest", "combined/closest-safe", "combined/closed-loop"}
    assert methods["combined/closed-loop"]["swings"] == 4  # 1 unseen object x 4 targets
    assert "closed-loop <= half of combined/closest" in summary["checks"]
    study = json.loads((report / "latency.json").read_text())
    curve = study["closed_loop_deg"]["200"]
    assert set(curve) == {"0", "500"}
    # 500 ms: no reading arrives inside the swing, so each swing is the open-loop one
    assert curve["500"] == pytest.approx(study["open_loop_deg"], abs=1e-9)
    assert study["helps_up_to_ms"]["200"] in (None, 0.0)
    assert study["worse_than_open_loop"]["200"]["500"]["swings"] == 0  # the open loop itself
    assert (report / "latency.png").stat().st_size > 5_000
    text = (report / "latency.md").read_text()
    assert "Finding: at 200 Hz" in text
    assert "## Where the loop is worse than the open loop" in text


@pytest.mark.parametrize(
    ("edit", "args", "fragment"),
    [
        (lambda t: t.split("[swing.feedback]")[0], ["--closed-loop"], "no [swing.feedback]"),
        (lambda t: t.replace("latency_ms = 0.0", "latency_ms = 2000.0"), [], "latency_ms"),
    ],
)
def test_a_closed_loop_without_a_usable_sensor_is_refused(
    edit, args, fragment, runs, tiny_recipe_file, home, tmp_path
):
    recipe = tmp_path / "r.toml"
    recipe.write_text(edit(tiny_recipe_file.read_text()))
    rec = tmp_path / "never.rrd"
    swing = ["swing", "--run", runs / "combined-unseen", "--target", "90", "--recipe", recipe]
    res = run_cli([*swing, *args, "--recording", rec], home)
    lines = res.stderr.splitlines()
    assert res.returncode == 2 and len(lines) == 1, res.stderr
    assert lines[0].startswith("swingctl: error: ") and fragment in lines[0], res.stderr
    assert not rec.exists()


def test_eval_swing_interrupted_then_resumed_gives_the_uninterrupted_table(
    runs, tiny_recipe_file, home, tmp_path
):
    """Hours on a real rig: each swing is journalled as it finishes; Ctrl-C keeps them, a
    rerun without --resume refuses to overwrite them, --resume runs only what is missing."""
    import signal
    import subprocess
    import time

    from tests.conftest import SWINGCTL, as_in_a_terminal, clean_env

    def args(out: Path) -> list[str]:
        return ["eval-swing", str(tiny_recipe_file), "--run", str(runs), "--trials", "3"] + [
            "--closed-loop", "--out", str(out), "--no-record", "--json"
        ]  # fmt: skip

    whole = tmp_path / "whole"
    assert run_cli(args(whole), home).returncode == 0
    report = tmp_path / "cut"
    journal = report / "swings.partial.jsonl"
    proc = subprocess.Popen([*SWINGCTL, *args(report)], env=clean_env(home), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=as_in_a_terminal)  # fmt: skip
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (
        not journal.exists() or len(journal.read_text().splitlines()) < 3
    ):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr  # what an exit other than Ctrl-C's said
    done = len(journal.read_text().splitlines())
    assert 3 <= done < 36
    again = run_cli(args(report), home)
    assert again.returncode == 2 and "--resume continues it" in again.stderr
    assert len(journal.read_text().splitlines()) == done  # nothing lost
    resumed = run_cli([*args(report), "--resume"], home)
    assert resumed.returncode == 0, resumed.stderr
    assert not journal.exists()
    import pyarrow.parquet as pq

    a = pq.read_table(whole / "swings.parquet").to_pylist()
    b = pq.read_table(report / "swings.parquet").to_pylist()
    assert len(a) == len(b) == 36  # 3 methods (the paper's, the safe one, closed) x 4 x 3
    assert [x["achieved_angle_deg"] for x in a] == [x["achieved_angle_deg"] for x in b]
