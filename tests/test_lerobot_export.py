"""`swingctl dataset export DIR --format lerobot --out OUT`: a LeRobotDataset v3.0.

Without LeRobot: the layout, info.json, the features' shapes and dtypes, contiguous indices,
the episodes table, the stats' shapes and values, the tasks (read by pandas as LeRobot reads
them), the frames equal to the dataset's fields bit for bit, bad input, atomicity and resume.
With LeRobot (its own environment, .venv-lerobot from scripts/lerobot-env.sh): the export
opened by `LeRobotDataset`, every frame read, one episode compared with the dataset, the stats
recomputed by LeRobot's own functions (tests/lerobot_reader.py). Schema 5's swing: its control
samples are frames after the exploration's, their state, angle and command the dataset's
columns; a dataset without them exports with none. That one skips without the
environment, and fails instead under SWINGCTL_REQUIRE_SERVICES=1 (CI).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from tests.conftest import ROOT, run_cli

LEROBOT_PY = ROOT / ".venv-lerobot" / "bin" / "python"
F = 3 + 65  # exploration frames per episode of the smoke recipe: 3 tilt fields, 65 shake frames
N_FEATURES = 11  # numeric features, each with 10 stats
EPISODE_KEYS = ("trial_id", "width_mm", "final_angle_deg", "mass_kg", "actual_mass_kg")
EPISODE_KEYS += ("object_id", "outcome")


@pytest.fixture(scope="module")
def exported(tiny_dataset, tmp_path_factory) -> tuple[Path, Path, dict]:
    ds, _ = tiny_dataset
    out = tmp_path_factory.mktemp("lerobot") / "tiny-lerobot"
    home = tmp_path_factory.mktemp("home-export")
    res = run_cli(["dataset", "export", ds, "--format", "lerobot", "--out", out, "--json"], home)
    assert res.returncode == 0, res.stderr
    return ds, out, json.loads(res.stdout)


def _source(ds: Path):
    from swingctl.data import dataset

    return dataset.load(ds)


def _swings(ds: Path) -> dict:
    """The explored trials' swing series (schema 5), in trial order, and each episode's
    length (F + its swing's control samples)."""
    from swingctl.data import dataset

    s = dataset.read_swings(ds, ["trial_id", "outcome"])
    keep = [i for i, o in enumerate(s["outcome"]) if o != "grasp_failed"]
    out = {k: [s[k][i] for i in keep] for k in dataset.SWING_COLUMNS}
    out["lengths"] = np.array([F + len(t) for t in out["swing_time_s"]])
    return out


def _expected_frames(src, sw: dict, e: int) -> dict[str, np.ndarray]:
    """Episode e's frames as the export should write them, from the dataset's columns."""
    s = len(sw["swing_time_s"][e])
    zeros = np.zeros((s, 12, 14, 2), np.float32)
    return {
        "tactile": np.concatenate([src.tilt[e], src.shake[e], zeros]),
        "tactile_valid": np.arange(F + s) < F,
        "state": np.concatenate([np.zeros((F, 3), np.float32), sw["swing_measured"][e]]),
        "object_angle": np.concatenate([np.zeros(F, np.float32), sw["swing_angle_deg"][e]]),
        "state_valid": np.arange(F + s) >= F,
        "stage": np.asarray(["tilt"] * 3 + ["shake"] * 65 + ["swing"] * s),
    }


def test_the_layout_and_info_json(exported) -> None:
    ds, out, summary = exported
    src = _source(ds)
    files = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert files == [
        "README.md",
        "data/chunk-000/file-000.parquet",
        "meta/episodes/chunk-000/file-000.parquet",
        "meta/info.json",
        "meta/stats.json",
        "meta/tasks.parquet",
    ]
    assert not list(out.parent.glob(".*export-partial"))  # the temporary folder is gone
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0"
    assert info["fps"] == 100  # the shake's frame rate
    assert info["robot_type"] == "reactorx150_xm430-w350_mujoco-sim"
    assert info["swingctl"]["servos"]["gripper"] == "XM430-W350-T"
    assert info["total_episodes"] == len(src) == summary["episodes"]
    sw = _swings(ds)
    assert info["total_frames"] == sw["lengths"].sum() == summary["frames"]
    assert summary["exploration_frames_per_episode"] == F
    assert summary["episodes_with_swing"] == int((sw["lengths"] > F).sum()) >= 6
    assert info["swingctl"]["swing_rate_hz"] == 200
    assert info["splits"] == {"train": f"0:{len(src)}"}
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["video_path"] is None  # a swingctl dataset keeps no camera frames
    feats = info["features"]
    assert feats["observation.tactile"] == {
        "dtype": "float32",
        "shape": [12, 14, 2],
        "names": ["marker_row", "marker_col", "displacement_xy"],
    }
    assert feats["action"]["shape"] == [4] and feats["action"]["dtype"] == "float32"
    assert feats["observation.state"] == {
        "dtype": "float32",
        "shape": [3],
        "names": ["wrist_z_m", "wrist_angle_rad", "gripper_width_m"],
    }
    assert feats["observation.object_angle"]["shape"] == [1]
    for key in ("observation.tactile_valid", "observation.state_valid"):
        assert feats[key] == {"dtype": "bool", "shape": [1], "names": None}
    assert feats["stage"]["dtype"] == "string"
    defaults = {"timestamp": "float32", "frame_index": "int64", "episode_index": "int64"}
    defaults |= {"index": "int64", "task_index": "int64"}
    for key, dtype in defaults.items():
        assert feats[key] == {"dtype": dtype, "shape": [1], "names": None}
    card = (out / "README.md").read_text()
    assert card.startswith("---\n") and '- "LeRobot"' in card and "data/*/*.parquet" in card
    assert "The source dataset's card" in card and "## Columns" in card  # carried over


def test_the_frames_are_the_datasets_fields_with_contiguous_indices(exported) -> None:
    ds, out, _ = exported
    src, sw = _source(ds), _swings(ds)
    data = pq.read_table(out / "data" / "chunk-000" / "file-000.parquet")
    n, lengths = len(src), sw["lengths"]
    total = int(lengths.sum())
    assert data.num_rows == total
    assert lengths.min() >= F and lengths.max() > F  # the swing's frames follow
    assert np.array_equal(data.column("index").to_numpy(), np.arange(total))
    assert np.array_equal(data.column("episode_index").to_numpy(), np.repeat(np.arange(n), lengths))
    frame_index = np.concatenate([np.arange(k) for k in lengths])
    assert np.array_equal(data.column("frame_index").to_numpy(), frame_index)
    tactile = np.asarray(data.column("observation.tactile").to_pylist(), np.float32)
    state = np.asarray(data.column("observation.state").to_pylist(), np.float32)
    action = np.asarray(data.column("action").to_pylist(), np.float32)
    angle = data.column("observation.object_angle").to_numpy()
    ts = data.column("timestamp").to_numpy()
    stage = np.asarray(data.column("stage").to_pylist())
    starts = np.concatenate([[0], np.cumsum(lengths)])
    for e in range(n):
        sl = slice(starts[e], starts[e + 1])
        want = _expected_frames(src, sw, e)
        assert tactile.dtype == np.float32 and np.array_equal(tactile[sl], want["tactile"])
        assert np.array_equal(state[sl], want["state"]) and state.dtype == np.float32
        assert np.array_equal(angle[sl], want["object_angle"])  # the dataset's, bit for bit
        assert np.array_equal(stage[sl], want["stage"])
        for key in ("tactile_valid", "state_valid"):
            got = data.column(f"observation.{key}").to_numpy(zero_copy_only=False)[sl]
            assert np.array_equal(got, want[key]), key
        assert np.array_equal(action[sl][F:, :3], sw["swing_command"][e])  # what it was told
        assert np.all(action[sl][F:, 3] == action[sl][0, 3])  # the grasp's force throughout
        t = ts[sl]
        assert t.dtype == np.float32 and np.all(np.diff(t) > 0), e
        assert np.allclose(np.diff(t[3:F]), 0.01, atol=1e-6)  # shake frames at 100 Hz
        if lengths[e] > F:
            assert np.allclose(np.diff(t[F:]), 1 / 200, rtol=0.05)  # the swing's own rate
            off = t[F:] - sw["swing_time_s"][e]  # the swing's own times, shifted
            assert np.allclose(off, off[0], atol=1e-5) and off[0] > t[F - 1] - 1e-5
    assert np.allclose(action[:3, 1], np.deg2rad([0.0, 20.0, 45.0]), atol=1e-6)  # tilt angles
    meta = json.loads(data.schema.metadata[b"huggingface"])["info"]["features"]
    assert meta["observation.tactile"]["_type"] == "Array3D"


def test_the_episodes_table_carries_the_trials(exported) -> None:
    ds, out, _ = exported
    src = _source(ds)
    eps = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    n, lengths = len(src), _swings(ds)["lengths"]
    starts = np.concatenate([[0], np.cumsum(lengths)])
    assert eps.column("episode_index").to_pylist() == list(range(n))
    assert eps.column("length").to_pylist() == list(lengths)
    assert eps.column("dataset_from_index").to_pylist() == list(starts[:-1])
    assert eps.column("dataset_to_index").to_pylist() == list(starts[1:])
    assert set(eps.column("data/file_index").to_pylist()) == {0}
    for col in (*EPISODE_KEYS, "com_m", "actual_com_m", "moi_kgm2", "friction", "seed"):
        got, want = eps.column(col).to_numpy(zero_copy_only=False), src[col]
        if got.dtype.kind == "f":
            assert np.array_equal(got, want, equal_nan=True), col
        else:
            assert list(got) == list(want), col
    tasks = {t[0] for t in eps.column("tasks").to_pylist()}
    assert tasks == {"swing-up trial: grasp -> tilt -> shake -> swing -> reset"}


def test_the_tasks_read_as_lerobot_reads_them(exported) -> None:
    import pandas as pd

    _, out, _ = exported
    tasks = pd.read_parquet(out / "meta" / "tasks.parquet")  # LeRobot's load_tasks
    assert list(tasks.columns) == ["task_index"]
    assert tasks.iloc[0].name == "swing-up trial: grasp -> tilt -> shake -> swing -> reset"
    assert int(tasks.loc[tasks.index[0]].task_index) == 0


def test_the_stats_have_lerobots_shapes_and_the_datas_values(exported) -> None:
    ds, out, _ = exported
    src, sw = _source(ds), _swings(ds)
    st = json.loads((out / "meta" / "stats.json").read_text())
    defaults = ("timestamp", "frame_index", "episode_index", "index", "task_index")
    obs = ("tactile", "tactile_valid", "state", "object_angle", "state_valid")
    assert set(st) == {*(f"observation.{k}" for k in obs), "action", *defaults}  # no strings
    assert len(st) == N_FEATURES
    keys = {"min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"}
    for name, s in st.items():
        assert set(s) == keys, name
    n, lengths = len(src), sw["lengths"]
    per_episode = [_expected_frames(src, sw, e) for e in range(n)]
    field = np.concatenate([ep["tactile"].reshape(-1, 2) for ep in per_episode])  # (dx, dy)
    t = st["observation.tactile"]
    assert np.array_equal(t["min"], field.min(axis=0))
    assert np.array_equal(t["max"], field.max(axis=0))
    assert np.allclose(t["mean"], field.astype(np.float64).mean(axis=0), atol=1e-6)
    assert np.allclose(t["std"], field.astype(np.float64).std(axis=0), rtol=1e-3)
    assert t["count"] == [int(lengths.sum())]
    for q in ("q01", "q50", "q99"):  # LeRobot's: the count-weighted mean of each episode's
        # histogram estimate, within a few bins of the exact quantiles
        each = [np.quantile(ep["tactile"].reshape(-1, 2), int(q[1:]) / 100, axis=0)
                for ep in per_episode]  # fmt: skip
        true = (np.stack(each) * lengths[:, None]).sum(axis=0) / lengths.sum()
        assert np.allclose(t[q], true, atol=2e-3), (q, t[q], true)
    measured = np.concatenate([m for m in sw["swing_measured"] if len(m)])
    state = st["observation.state"]
    assert np.array_equal(state["max"], np.maximum(measured.max(axis=0), 0))  # zeros elsewhere
    assert np.isclose(st["observation.state_valid"]["mean"][0], 1 - n * F / lengths.sum())
    assert st["index"]["min"] == [0] and st["index"]["max"] == [lengths.sum() - 1]
    assert np.array(st["action"]["mean"]).shape == (4,)
    assert st["frame_index"]["max"] == [lengths.max() - 1]


def test_bad_input_is_one_line_and_never_overwrites(tiny_dataset, tmp_path, home) -> None:
    ds, _ = tiny_dataset
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    cases = [
        (["dataset", "export", tmp_path / "nope", "--out", tmp_path / "o1"], "no such dataset"),
        (["dataset", "export", ds, "--out", out], "exists and is not empty (--force"),
        (["dataset", "export", ds, "--out", ds / "inside"], "overlap"),
        (["dataset", "export", ds, "--out", ds, "--force"], "overlap"),
        (["dataset", "export", ds, "--format", "rlds", "--out", tmp_path / "o2"], "--format"),
    ]
    for args, says in cases:
        res = run_cli(args, home)
        assert res.returncode == 2, (args, res.stderr)
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("swingctl: error: "), res.stderr
        assert says in lines[0], lines[0]
    assert (out / "keep.txt").read_text() == "mine" and len(list(out.iterdir())) == 1
    assert not (ds / "inside").exists()
    res = run_cli(["dataset", "export", ds, "--out", out, "--force", "--json"], home)
    assert res.returncode == 0, res.stderr
    assert not (out / "keep.txt").exists() and (out / "meta" / "info.json").is_file()
    assert not list(tmp_path.glob(".out.export-*"))


class _Stop(Exception):
    pass


def test_an_interrupted_export_leaves_no_dataset_and_resumes_to_the_same_files(
    tiny_dataset, tmp_path
) -> None:
    from swingctl.export import lerobot

    ds, _ = tiny_dataset
    fresh = tmp_path / "fresh"
    lerobot.export(ds, fresh, episodes_per_file=5)
    out = tmp_path / "out"
    written: list[int] = []

    def stop_after_two_parts(n: int) -> None:
        written.append(n)
        if len(written) == 2:
            raise _Stop

    with pytest.raises(_Stop):
        lerobot.export(ds, out, episodes_per_file=5, on_episodes=stop_after_two_parts)
    assert not out.exists()  # never half a dataset
    partial = tmp_path / ".out.export-partial"
    assert (partial / "meta" / "episodes" / "chunk-000" / "file-001.parquet").is_file()
    summary = lerobot.export(ds, out, episodes_per_file=5, resume=True)
    assert summary["resumed_parts"] == 2 and summary["data_files"] == 4
    assert not partial.exists()
    names = sorted(p.relative_to(fresh) for p in fresh.rglob("*") if p.is_file())
    assert names == sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    for name in names:
        assert (fresh / name).read_bytes() == (out / name).read_bytes(), name
    # without --resume a leftover partial folder is discarded: the export starts over
    with pytest.raises(_Stop):
        written.clear()
        lerobot.export(
            ds, tmp_path / "again", episodes_per_file=5, on_episodes=stop_after_two_parts
        )
    assert lerobot.export(ds, tmp_path / "again", episodes_per_file=5)["resumed_parts"] == 0


def test_the_export_opens_in_lerobot(exported, tmp_path) -> None:
    """LeRobot's own reader (lerobot 0.4.4, in .venv-lerobot): every frame, one episode's
    values, the stats as LeRobot's functions compute them from what it read."""
    if not LEROBOT_PY.exists():
        reason = f"{LEROBOT_PY} is missing (bash scripts/lerobot-env.sh makes it)"
        if os.environ.get("SWINGCTL_REQUIRE_SERVICES") == "1":
            pytest.fail(reason)
        pytest.skip(reason)
    ds, out, _ = exported
    src = _source(ds)
    e = len(src) - 1  # the last episode: its offsets are the largest
    data = pq.read_table(out / "data" / "chunk-000" / "file-000.parquet")
    sw = _swings(ds)
    assert sw["lengths"][e] > F  # the tiny dataset's last trial swung: its frames are checked
    frames = data.filter(data.column("episode_index").to_numpy() == e)
    expected = tmp_path / "expected.npz"
    np.savez(
        expected,
        episodes=len(src),
        frames=sw["lengths"].sum(),
        action=np.asarray(frames.column("action").to_pylist(), np.float32),
        timestamp=frames.column("timestamp").to_numpy(),
        **_expected_frames(src, sw, e),
        **{k: src[k][e] for k in EPISODE_KEYS},
    )
    home = tmp_path / "home"
    env = dict(os.environ, HF_HOME=str(home / "hf"), HF_HUB_OFFLINE="1", HOME=str(home))
    lib = shutil.copytree(out, tmp_path / "copy")  # LeRobot may cache beside root: a copy
    res = subprocess.run(
        [str(LEROBOT_PY), str(ROOT / "tests" / "lerobot_reader.py"), str(lib), str(expected)]
        + [str(e)],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    got = json.loads(res.stdout.strip().splitlines()[-1])
    assert got["lerobot"] == "0.4.4"
    assert got["episodes"] == len(src) and got["frames"] == sw["lengths"].sum()
    assert got["fps"] == 100
    assert got["stats_checked"] == N_FEATURES * 10


def test_a_hardware_dataset_exports_the_same_way(tiny_dataset, tmp_path) -> None:
    """A dataset as the hardware backend writes it (no specimen, no contact friction: NaN; no
    sim steps), made here from the tiny one: the same files, the real arm's robot_type."""
    import pyarrow as pa

    from swingctl.data import schema
    from swingctl.export import lerobot

    ds, _ = tiny_dataset
    hw = tmp_path / "hw"
    shutil.copytree(ds, hw)
    manifest = json.loads((hw / "manifest.json").read_text())
    (hw / "manifest.json").write_text(json.dumps(manifest | {"backend": "hardware"}))
    for path in schema.shard_files(hw):
        table = pq.read_table(path)
        n = table.num_rows
        for name in (*schema.SPECIMEN_COLUMNS, "contact_mu", "grasp_offset_mm", "steps"):
            value = (
                pa.array(np.zeros(n, np.int64)) if name == "steps" else pa.array(np.full(n, np.nan))
            )
            table = table.set_column(table.column_names.index(name), name, value)
        pq.write_table(table, path)
    summary = lerobot.export(hw, tmp_path / "out")
    assert summary["robot_type"] == "reactorx150_xm430-w350"
    out = tmp_path / "out"
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["swingctl"]["backend"] == "hardware"
    eps = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    assert np.isnan(eps.column("actual_mass_kg").to_numpy()).all()
    assert np.isfinite(eps.column("mass_kg").to_numpy()).all()  # the nominal object
    src = _source(ds)
    data = pq.read_table(out / "data" / "chunk-000" / "file-000.parquet")
    tactile = np.asarray(data.column("observation.tactile").to_pylist(), np.float32)
    assert np.array_equal(tactile[:F], np.concatenate([src.tilt[0], src.shake[0]]))


def test_a_dataset_without_swing_series_exports_its_exploration_only(tiny_dataset, tmp_path):
    """Shards older than schema 5 (no swing columns): no swing frame, the features all there."""
    from swingctl.data import dataset
    from swingctl.export import lerobot

    ds, _ = tiny_dataset
    old = tmp_path / "old"
    shutil.copytree(ds, old)
    for path in dataset.shard_files(old):
        t = pq.read_table(path).drop_columns(list(dataset.SWING_COLUMNS))
        pq.write_table(t.replace_schema_metadata(
            {**t.schema.metadata, b"swingctl.schema_version": b"4"}), path)  # fmt: skip
    summary = lerobot.export(old, tmp_path / "out")
    n = len(_source(ds))
    assert summary["frames"] == n * F and summary["swing_frames"] == 0
    data = pq.read_table(tmp_path / "out" / "data" / "chunk-000" / "file-000.parquet")
    assert data.num_rows == n * F and "swing" not in set(data.column("stage").to_pylist())
    assert data.column("observation.tactile_valid").to_numpy(zero_copy_only=False).all()
    info = json.loads((tmp_path / "out" / "meta" / "info.json").read_text())
    assert info["total_frames"] == n * F and "observation.state" in info["features"]
