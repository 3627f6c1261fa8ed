"""Schema 5: every trial keeps its swing as a fit needs it (the in-hand angle per control
sample, the commanded and the measured wrist and gripper), and an older dataset reads and
migrates with those series empty, never made up."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pyarrow.parquet as pq

from stages import swing
from swingctl.config import recipe as recipes
from swingctl.data import dataset
from tests.conftest import run_cli


def test_the_swing_series_are_the_command_and_what_the_rig_did(tiny_dataset, tiny_recipe_file):
    root, _ = tiny_dataset
    r = recipes.load(tiny_recipe_file)
    s = dataset.read_swings(root)
    grip = r.grasp.width_mm / 1000.0
    swung = 0
    for i, outcome in enumerate(s["outcome"]):
        series = [s[name][i] for name in dataset.SWING_COLUMNS]
        if outcome not in ("ok", "dropped"):
            assert all(len(x) == 0 for x in series)
            continue
        swung += 1
        t, angle, command, measured = series
        plan = swing.trajectory(r.swing, s["width_mm"][i], grip, r.grasp.force_n)
        assert len(t) == len(angle) == plan.n_samples and command.shape == measured.shape
        want = np.stack([plan.wrist_z, plan.wrist_angle, plan.gripper_width], 1)
        assert np.array_equal(command, want.astype(np.float32))  # what the robot was told
        assert np.allclose(np.diff(t), 1 / r.swing.rate_hz, rtol=0.05)
        assert abs(angle[-1] - s["final_angle_deg"][i]) < 1e-3  # float32 of the label
        # the servos follow the command, within the actuation noise
        assert np.abs(measured[:, 1] - command[:, 1]).max() < np.deg2rad(25)
        assert np.abs(measured[:, 0] - command[:, 0]).max() < 0.02
    assert swung >= 6


def test_a_schema_4_dataset_reads_with_empty_swings_and_migrates(tiny_dataset, tmp_path, home):
    root, _ = tiny_dataset
    old = tmp_path / "old"
    shutil.copytree(root, old)
    for path in dataset.shard_files(old):
        t = pq.read_table(path).drop_columns(list(dataset.SWING_COLUMNS))
        meta = {**t.schema.metadata, b"swingctl.schema_version": b"4"}
        pq.write_table(t.replace_schema_metadata(meta), path)
    manifest = json.loads((old / "manifest.json").read_text())
    manifest["schema_version"] = 4
    (old / "manifest.json").write_text(json.dumps(manifest))
    s = dataset.read_swings(old, ["trial_id"])
    assert all(len(x) == 0 for name in dataset.SWING_COLUMNS for x in s[name])
    assert len(dataset.load(old)) == len(dataset.load(root))
    res = run_cli(["dataset", "migrate", old, "--json"], home)
    assert res.returncode == 0, res.stderr
    assert {dataset.shard_schema_version(p) for p in dataset.shard_files(old)} == {5}
    migrated, new = dataset.load(old), dataset.load(root)
    assert np.array_equal(migrated.tilt, new.tilt) and np.array_equal(migrated.shake, new.shake)
    s = dataset.read_swings(old, ["trial_id"])
    assert all(len(x) == 0 for name in dataset.SWING_COLUMNS for x in s[name])
