"""`swingctl collect`: the dataset's shape and schema, workers, resume after SIGKILL, bad input."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import time

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from swingctl.data import dataset, schema
from tests.conftest import SWINGCTL, clean_env, run_cli

COLUMNS = {
    "trial_id",
    "object_id",
    "seed",
    "friction",
    "mu",
    "mass_kg",
    "com_m",
    "moi_kgm2",
    "width_mm",
    "final_angle_deg",
    "outcome",
    "tilt",
    "shake",
}


def nested(x):
    return np.stack([nested(v) for v in x]) if x.dtype == object else x


def table(root):
    return dataset.read_table(root)


def assert_same_dataset(a, b):
    ta, tb = table(a), table(b)
    assert ta.num_rows == tb.num_rows
    assert ta.column("trial_id").to_pylist() == tb.column("trial_id").to_pylist()
    for name in ta.column_names:
        if name in ("tilt", "shake"):
            xa = dataset.tensor_numpy(ta.column(name))
            xb = dataset.tensor_numpy(tb.column(name))
            assert np.array_equal(xa, xb), name
        else:
            assert (
                ta.column(name).to_pylist() == tb.column(name).to_pylist()
                or name == "final_angle_deg"
                and np.allclose(
                    ta.column(name).to_numpy(),
                    tb.column(name).to_numpy(),
                    equal_nan=True,
                    rtol=0,
                    atol=0,
                )
            ), name


def test_dataset_has_the_schema_and_loads_with_plain_pyarrow_and_pandas(
    tiny_dataset, tiny_recipe_file
):
    out, _ = tiny_dataset
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["schema_version"] == dataset.SCHEMA_VERSION
    assert manifest["backend"] == "sim" and manifest["status"] == "complete"
    assert manifest["trials_written"] == manifest["trials_planned"] == 16
    assert manifest["total_steps"] > 16 * 2000
    assert len(manifest["recipe_hash"]) == 16 and manifest["recipe"]["name"] == "tiny"
    files = sorted((out / "shards").glob("*.parquet"))
    t = pq.read_table(files[0])
    assert set(t.column_names) >= COLUMNS
    assert schema.tensor_shape(t.schema.field("tilt").type) == (3, 12, 14, 2)
    assert schema.tensor_shape(t.schema.field("shake").type) == (65, 12, 14, 2)
    df = pd.concat([pd.read_parquet(f) for f in files])
    assert len(df) == 16 and set(df["friction"]) == {"foam", "tape"}
    assert nested(df["tilt"].iloc[0]).shape == (3, 12, 14, 2)  # pandas: arrays of arrays
    ok = df[df["outcome"] == "ok"]
    assert ((ok["final_angle_deg"] > -20) & (ok["final_angle_deg"] < 260)).all()
    lo, hi = (5.0, 9.7)
    assert df["width_mm"].between(lo, hi).all()


def test_workers_give_the_same_dataset_as_one(tiny_dataset, tiny_recipe_file, tmp_path, home):
    out, _ = tiny_dataset
    res = run_cli(
        ["collect", tiny_recipe_file, "--out", tmp_path / "w2", "--workers", "2", "--no-record"],
        home,
    )
    assert res.returncode == 0, res.stderr
    assert_same_dataset(out, tmp_path / "w2")


def test_sigkill_then_resume_equals_an_uninterrupted_run(
    tiny_dataset, tiny_recipe_file, tmp_path, home
):
    out, _ = tiny_dataset
    part = tmp_path / "part"
    # trials_per_object 4 and chunks of 25 give one shard per object: kill after the first
    proc = subprocess.Popen(
        [*SWINGCTL, "collect", str(tiny_recipe_file), "--out", str(part), "--no-record"],
        env=clean_env(home),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 120
    while time.time() < deadline and not list((part / "shards").glob("*.parquet")):
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    shards = list((part / "shards").glob("*.parquet"))
    assert 1 <= len(shards) < 2, "killed too late to test resume"
    assert json.loads((part / "manifest.json").read_text())["status"] == "incomplete"
    again = run_cli(
        ["collect", tiny_recipe_file, "--out", part, "--resume", "--no-record", "--json"], home
    )
    assert again.returncode == 0, again.stderr
    summary = json.loads(again.stdout)
    assert summary["trials_skipped"] == 4 and summary["trials_run"] == 12
    assert_same_dataset(out, part)
    assert json.loads((part / "manifest.json").read_text())["status"] == "complete"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["collect", "no/such.toml", "--out", "{tmp}/x"], "no such recipe file"),
        (["collect", "{bad_field}", "--out", "{tmp}/x"], "swing.wobble: unknown field"),
        (
            ["collect", "{tiny}", "--out", "{tmp}/x", "--objects", "cardboard-1g@1mm"],
            "unknown object",
        ),
        (
            [
                "stage",
                "swing",
                "--recipe",
                "{tiny}",
                "--object",
                "foam-7.3g@115mm",
                "--width",
                "20",
            ],
            "outside the recipe's range",
        ),
        (["stage", "swing", "--recipe", "{tiny}", "--object", "nope"], "unknown object"),
        (["collect", "{tiny}", "--out", "{dataset}"], "holds a dataset already"),
        (["collect", "{other}", "--out", "{dataset}", "--resume"], "another recipe"),
    ],
)
def test_bad_input_is_one_clear_line_and_touches_nothing(
    args, message, tiny_dataset, tiny_recipe_file, tmp_path, home
):
    out, _ = tiny_dataset
    bad = tmp_path / "bad.toml"
    bad.write_text(tiny_recipe_file.read_text() + "\n[swing]\nwobble = 3\n")
    other = tmp_path / "other.toml"
    other.write_text(tiny_recipe_file.read_text().replace("seed = 0", "seed = 5"))
    subs = {
        "{tmp}": str(tmp_path),
        "{bad_field}": str(bad),
        "{tiny}": str(tiny_recipe_file),
        "{dataset}": str(out),
        "{other}": str(other),
    }
    argv = [next((a.replace(k, v) for k, v in subs.items() if k in a), a) for a in args]
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    res = run_cli(argv, home)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.stderr
    assert "Traceback" not in res.stderr
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == before
    assert not (tmp_path / "x").exists()


def test_stage_commands_run_alone(tiny_recipe_file, home, tmp_path):
    res = run_cli(
        [
            "stage",
            "swing",
            "--recipe",
            tiny_recipe_file,
            "--object",
            "foam-7.3g@115mm",
            "--width",
            "8",
            "--no-record",
            "--json",
        ],
        home,
    )
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["outcome"] == "ok" and 20 < out["final_angle_deg"] < 200
    res = run_cli(
        [
            "stage",
            "tilt",
            "--recipe",
            tiny_recipe_file,
            "--object",
            "foam-7.3g@115mm",
            "--no-record",
            "--json",
        ],
        home,
    )
    assert res.returncode == 0 and json.loads(res.stdout)["frames"] == 3
    scene = tmp_path / "scene.xml"
    res = run_cli(
        [
            "stage",
            "scene",
            "--recipe",
            tiny_recipe_file,
            "--object",
            "foam-7.3g@115mm",
            "--out",
            scene,
        ],
        home,
    )
    assert res.returncode == 0, res.stderr
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(scene))
    assert model.nu == 4 and model.nsensor == 9  # the gel's and handle's frames, the contacts


def test_a_dataset_of_another_sim_physics_is_not_resumed(
    tiny_dataset, tiny_recipe_file, tmp_path, home
):
    out = tmp_path / "old"
    shutil.copytree(tiny_dataset[0], out)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["sim_physics"] -= 1
    (out / "manifest.json").write_text(json.dumps(manifest))
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    res = run_cli(["collect", tiny_recipe_file, "--out", out, "--resume"], home)
    assert res.returncode == 2
    assert "another simulation version" in res.stderr and "Traceback" not in res.stderr
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == before


def test_objects_may_be_comma_separated_and_repeated(tiny_recipe_file, tmp_path, home):
    out = tmp_path / "some"
    picks = ["--objects", "foam-7.3g@115mm,tape-7.3g@115mm", "--objects", "tape-14.5g@160mm"]
    args = ["collect", tiny_recipe_file, "--out", out, *picks, "--trials-per-object", "1"]
    res = run_cli([*args, "--no-record", "--json"], home)
    assert res.returncode == 0, res.stderr
    got = pq.read_table(out / "shards").column("object_id").to_pylist()
    assert sorted(got) == ["foam-7.3g@115mm", "tape-14.5g@160mm", "tape-7.3g@115mm"]
