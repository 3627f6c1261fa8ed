"""`swingctl reproduce`: the whole experiment in one command, on a tiny recipe."""

from __future__ import annotations

import json

import pandas as pd

from tests.conftest import run_cli


def test_reproduce_runs_every_stage_and_reuses_the_dataset(tiny_recipe_file, tmp_path, home):
    recipe = tmp_path / "repro.toml"
    text = (
        tiny_recipe_file.read_text()
        .replace("epochs = 6", "epochs = 1")
        .replace("head_epochs = 60", "head_epochs = 5")
    )
    recipe.write_text(text.replace("candidates = 200", "candidates = 50\nensemble = 2"))
    out = tmp_path / "exp"
    res = run_cli(
        ["reproduce", recipe, "--out", out, "--swing-trials", "1", "--json"], home, timeout=900
    )
    assert res.returncode == 0, res.stderr
    result = json.loads(res.stdout)
    assert not result["reused_dataset"]
    assert set(result["table1"]["unseen"]) >= {"none", "pp", "tilt", "shake", "combined"}
    assert set(result["table3"]) == {
        "combined/closest",
        "none/closest",
        "combined/confident",
        "combined/closest-safe",
        "combined/confident-safe",
    }
    for name in (
        "report.md",
        "report.json",
        "table3.md",
        "table3.json",
        "swings.parquet",
        "predictions.parquet",
    ):
        assert (out / "report" / name).is_file(), name
    # every learned variant's unseen run is trained with the recipe's 2 training seeds (and
    # combined with the ensemble's 2); seed 0 is the recipe's own run, copied, not trained again
    report_json = json.loads((out / "report" / "report.json").read_text())
    preds = pd.read_parquet(out / "report" / "predictions.parquet")
    for variant in ("none", "pp", "tilt", "shake", "combined"):
        members = out / "runs" / f"{variant}-unseen-ensemble"
        assert sorted(p.name for p in members.iterdir()) == ["seed-0", "seed-1"], variant
        sha = [
            json.loads((d / "config.json").read_text())["weights_sha256"]
            for d in (out / "runs" / f"{variant}-unseen", members / "seed-0", members / "seed-1")
        ]
        assert sha[0] == sha[1] != sha[2], variant
        # Table I's unseen cell is the error of its seeds' ensemble (the mean of their
        # predictions), each seed's own error in the report
        by_seed = report_json["seed_mae"][f"unseen/{variant}"]
        assert set(by_seed) == {"0", "1"} and by_seed["0"] != by_seed["1"], variant
        rows = preds[(preds.variant == variant) & (preds.split == "unseen")]
        ensemble = rows.groupby("trial_id")[["predicted_angle_deg", "final_angle_deg"]].mean()
        error = (ensemble["predicted_angle_deg"] - ensemble["final_angle_deg"]).abs().mean()
        assert abs(result["table1"]["unseen"][variant] - error) < 1e-9, variant
        assert error <= (by_seed["0"] + by_seed["1"]) / 2 + 1e-9, variant
    assert set(report_json["seed_mae"]["seen/combined"]) == {"0"}  # the seen split: one seed
    assert "By training seed" in (out / "report" / "report.md").read_text()
    assert (out / "recordings" / "collect.rrd").is_file()
    check_meta(out, result, recipe)
    # a tiny run says at the top of its report that it cannot test the claims, and why
    assert any("unseen test object" in why for why in result["too_small"])
    check_intervals(result)
    assert result["recordings"] == str(out / "recordings")
    check_view_accepts_the_recordings_folder(result, home)
    report_md = (out / "report" / "report.md").read_text()
    assert report_md.splitlines()[2].startswith("> **Too small to test the paper's claims**")
    again = run_cli(
        ["reproduce", recipe, "--out", out, "--swing-trials", "1", "--no-record"],
        home,
        timeout=900,
    )
    assert again.returncode == 0, again.stderr
    assert "Too small to test the paper's claims" in again.stdout  # and its findings, printed
    check_ending(again.stdout, out)
    second = json.loads((out / "reproduce.json").read_text())
    assert second["reused_dataset"] and second["runs_trained"] == 0
    assert second["table1"] == result["table1"]  # same data, same runs, same numbers


def check_intervals(result: dict) -> None:
    """--json carries the intervals; one unseen object has none, so no claim is decided."""
    assert result["findings_basis"]["test_objects"] == 1
    seeds = result["findings_basis"]["training_seeds"]
    assert seeds == {"none": 2, "pp": 2, "tilt": 2, "shake": 2, "combined": 2}
    assert {f["verdict"] for f in result["findings"]} == {"unresolved at this size"}
    # the family: the 9 findings and Table III's 4 checks, raw and Holm-adjusted, undecided
    verdicts = result["verdicts"]
    assert len(verdicts) == 13 and sum(v["claim"].startswith("Table III") for v in verdicts) == 4
    assert {(v["raw"], v["adjusted"]) for v in verdicts} == {("unresolved at this size",) * 2}
    assert all(f["holds"] is None for f in result["findings"])  # never a bare NO
    assert result["table1_intervals"]["unseen"]["combined"] is None
    seen = result["table1_intervals"]["seen"]  # the seen split tests every object: intervals
    assert all(lo <= result["table1"]["seen"][k] <= hi for k, (lo, hi) in seen.items())
    t3 = result["table3_intervals"]["combined/closest"]
    assert {"error_all_deg", "error_all_deg_interval", "success_rate", "in_hand_error_deg"} <= set(
        t3
    )
    assert 0.0 <= t3["success_rate"] <= 1.0 and t3["swings"] == 4
    assert result["pp_seen_to_unseen"]["statistic"] == "pp unseen - seen"


def check_ending(stdout: str, out) -> None:
    """Without recordings (--no-record) the command ends with the findings and the report's
    path: no list of files, no view command (tests/test_readme_commands.py: with them)."""
    lines = stdout.strip().splitlines()
    assert "Findings (the paper's claims, here)" in stdout and "unresolved at this size" in stdout
    assert lines[-1].startswith("report: ") and str(out / "report" / "report.md") in lines[-1]
    assert ".rrd" not in stdout and "swingctl view" not in stdout


def check_view_accepts_the_recordings_folder(result: dict, home) -> None:
    """The one `swingctl view` command that reproduce prints opens the recordings folder (no
    display here: it is accepted, every recording checked, and the advice is to use --web)."""
    import subprocess

    from tests.conftest import SWINGCTL, clean_env

    folder = result["recordings"]
    env = {k: v for k, v in clean_env(home).items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    view = subprocess.run([*SWINGCTL, "view", folder], env=env, capture_output=True, text=True)
    assert view.returncode == 2 and "Traceback" not in view.stderr
    assert f"use: swingctl view --web {folder}" in view.stderr


def check_meta(out, result, recipe) -> None:
    """meta.json in the experiment, the report and every run folder: what made them."""
    from importlib import metadata

    meta = json.loads((out / "meta.json").read_text())
    assert meta == result["meta"]
    assert meta["command"].startswith("swingctl reproduce ") and str(recipe) in meta["command"]
    assert meta["versions"]["mujoco"] == metadata.version("mujoco")
    assert meta["versions"]["torch"] == metadata.version("torch")
    assert set(meta["versions"]) >= {"mujoco", "torch", "rerun", "optuna", "numpy"}
    assert meta["git_commit"] == "not a checkout" or len(meta["git_commit"]) >= 40
    assert meta["started"] <= meta["ended"] and meta["host"]
    assert str(out / "recordings" / "collect.rrd") in meta["recordings"]
    assert str(out / "recordings" / "train-combined-unseen.rrd") in meta["recordings"]
    report = json.loads((out / "report" / "meta.json").read_text())
    assert report["recordings"] and "eval-swing" in report["recordings"][0]
    assert report["earlier"][-1]["runs"]  # eval's own, kept when eval-swing wrote its own
    for run in (out / "runs").glob("*-*/config.json"):
        run_meta = json.loads((run.parent / "meta.json").read_text())
        assert run_meta["variant"] in run.parent.name and run_meta["versions"]["torch"]
    manifest = json.loads((out / "dataset" / "manifest.json").read_text())
    assert manifest["versions"]["mujoco"] == metadata.version("mujoco")
