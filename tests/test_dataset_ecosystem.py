"""A collected dataset as the ecosystem opens it: Hugging Face `datasets`, Polars, DuckDB
(tensors bit for bit against pyarrow's), its card, `dataset info` against a hand count, an
old (schema 2) dataset, and bad input."""

from __future__ import annotations

import json
import os
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from swingctl.data import dataset
from tests.conftest import run_cli

os.environ.setdefault("HF_HUB_OFFLINE", "1")  # `datasets` reads local files; never the Hub
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")


def bits(x: np.ndarray) -> np.ndarray:
    """float32 values as their bit patterns: equal means bit for bit (NaN included)."""
    return np.ascontiguousarray(x, np.float32).view(np.uint32)


def pyarrow_tensors(root: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    t = pq.read_table(root / "shards").sort_by("trial_id")
    return t.column("trial_id").to_numpy(), {
        n: dataset.tensor_numpy(t.column(n)) for n in ("tilt", "shake")
    }


def nested_lists_numpy(column: pa.ChunkedArray, shape: tuple[int, ...]) -> np.ndarray:
    """DuckDB hands nested variable-size lists back: flatten them by hand."""
    arr = column.combine_chunks()
    for _ in shape:
        arr = arr.flatten()
    return arr.to_numpy(zero_copy_only=False).reshape(len(column), *shape)


def load_hf(root: Path, cache: Path):
    import datasets

    return datasets.load_dataset(
        "parquet",
        data_files=str(root / "shards" / "*.parquet"),
        split="train",
        cache_dir=str(cache),
    )


def test_datasets_polars_duckdb_read_the_tensors_bit_for_bit(tiny_dataset, tmp_path):
    import duckdb
    import polars as pl

    root, _ = tiny_dataset
    ids, expected = pyarrow_tensors(root)
    assert expected["tilt"].shape == (16, 3, 12, 14, 2)
    assert expected["shake"].shape == (16, 65, 12, 14, 2)
    assert np.abs(expected["tilt"]).max() > 0 and np.abs(expected["shake"]).max() > 0

    ds = load_hf(root, tmp_path / "hf").sort("trial_id")
    assert ds.num_rows == 16 and list(ds["trial_id"]) == list(ids)
    assert set(ds.column_names) == set(pq.read_schema(next((root / "shards").iterdir())).names)
    hf = ds.with_format("numpy")
    for name in ("tilt", "shake"):
        got = np.asarray(hf[name][:])
        assert got.dtype == np.float32 and got.shape == expected[name].shape
        assert np.array_equal(bits(got), bits(expected[name])), name

    df = pl.read_parquet(str(root / "shards" / "*.parquet")).sort("trial_id")
    assert df.schema["tilt"] == pl.Array(pl.Float32, (3, 12, 14, 2))
    for name in ("tilt", "shake"):
        assert np.array_equal(bits(df[name].to_numpy()), bits(expected[name])), name

    glob = str(root / "shards" / "*.parquet")
    rel = duckdb.sql(f"select trial_id, tilt, shake from read_parquet('{glob}') order by trial_id")
    table = rel.to_arrow_table()
    assert table.column("trial_id").to_pylist() == list(ids)
    for name in ("tilt", "shake"):
        got = nested_lists_numpy(table.column(name), expected[name].shape[1:])
        assert np.array_equal(bits(got), bits(expected[name])), name
    # and DuckDB computes over the columns, not only hands them back
    n_ok = duckdb.sql(f"select count(*) from read_parquet('{glob}') where outcome = 'ok'")
    outcomes = pq.read_table(root / "shards", columns=["outcome"])["outcome"].to_pylist()
    assert n_ok.fetchall()[0][0] == outcomes.count("ok")


def card(root: Path) -> tuple[dict, str]:
    import yaml

    text = (root / "README.md").read_text()
    assert text.startswith("---\n")
    header, body = text[4:].split("\n---\n", 1)
    return yaml.safe_load(header), body


def test_the_card_parses_names_every_column_and_matches_what_datasets_loads(tiny_dataset, tmp_path):
    import datasets

    root, _ = tiny_dataset
    meta, body = card(root)
    columns = pq.read_schema(next((root / "shards").iterdir())).names
    features = meta["dataset_info"]["features"]
    assert [f["name"] for f in features] == columns
    assert datasets.Features._from_yaml_list(features) == load_hf(root, tmp_path / "hf").features
    (split,) = meta["dataset_info"]["splits"]
    assert split["name"] == "train" and split["num_examples"] == 16
    (config,) = meta["configs"]
    (files,) = config["data_files"]
    assert files == {"split": "train", "path": "shards/*.parquet"}
    assert meta["dataset_info"]["download_size"] == sum(
        p.stat().st_size for p in (root / "shards").iterdir()
    )
    for name in columns:  # each column is explained in the body's table
        assert f"| `{name}` |" in body, name
    manifest = json.loads((root / "manifest.json").read_text())
    assert f"| sim physics version | {manifest['sim_physics']} |" in body
    from importlib.metadata import version

    assert f"| MuJoCo | {version('mujoco')} |" in body
    assert f"`{manifest['recipe_hash']}`" in body and '"trials_per_object": 4' in body


def test_dataset_info_numbers_match_a_hand_count(tiny_dataset, home):
    root, _ = tiny_dataset
    res = run_cli(["dataset", "info", root, "--json"], home)
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    names = ["object_id", "friction", "width_mm", "final_angle_deg", "outcome"]
    t = pq.read_table(root / "shards", columns=names).to_pydict()
    assert info["trials"] == len(t["object_id"]) == 16
    assert info["schema_version"] == dataset.SCHEMA_VERSION == 5
    assert info["shard_schema_versions"] == [5]
    assert info["outcomes"] == dict(Counter(t["outcome"]))
    assert {o: v["trials"] for o, v in info["objects"].items()} == dict(Counter(t["object_id"]))
    assert info["width_mm"] == [min(t["width_mm"]), max(t["width_mm"])]
    ok_angles = [a for a, o in zip(t["final_angle_deg"], t["outcome"], strict=True) if o == "ok"]
    assert info["final_angle_deg"] == [min(ok_angles), max(ok_angles)]
    for material, m in info["materials"].items():
        rows = [i for i, f in enumerate(t["friction"]) if f == material]
        ok = [t["final_angle_deg"][i] for i in rows if t["outcome"][i] == "ok"]
        assert m["trials"] == len(rows) and m["ok"] == len(ok)
        assert m["mean_final_angle_deg"] == pytest.approx(sum(ok) / len(ok))
        assert m["objects"] == len({t["object_id"][i] for i in rows})
    assert info["tensor_shapes"] == {"tilt": [3, 12, 14, 2], "shake": [65, 12, 14, 2]}
    table = run_cli(["dataset", "info", root], home)  # the tables for people
    assert table.returncode == 0 and "Per material" in table.stdout and "foam" in table.stdout


def as_schema_2(src: Path, dst: Path) -> None:
    """The dataset as swingctl 0.1 wrote it: fixed-shape tensor extensions, schema 2."""
    shutil.copytree(src, dst)
    (dst / "README.md").unlink()
    for path in sorted((dst / "shards").glob("*.parquet")):
        t = pq.read_table(path).drop_columns(list(dataset.SPECIMEN_COLUMNS))  # came in schema 4
        t = t.drop_columns(list(dataset.SWING_COLUMNS))  # came in schema 5
        for name in ("tilt", "shake"):
            values = dataset.tensor_numpy(t.column(name))
            t = t.set_column(
                t.column_names.index(name),
                name,
                pa.FixedShapeTensorArray.from_numpy_ndarray(np.ascontiguousarray(values)),
            )
        pq.write_table(t.replace_schema_metadata({"swingctl.schema_version": "2"}), path)
    manifest = json.loads((dst / "manifest.json").read_text())
    manifest["schema_version"] = 2
    (dst / "manifest.json").write_text(json.dumps(manifest))


def test_a_schema_2_dataset_loads_as_it_is_migrates_and_is_migrated_on_resume(
    tiny_dataset, tmp_path, home
):
    root, _ = tiny_dataset
    old = tmp_path / "old"
    as_schema_2(root, old)
    assert {dataset.shard_schema_version(p) for p in dataset.shard_files(old)} == {2}
    new, was = dataset.load(root), dataset.load(old)
    assert np.array_equal(bits(was.tilt), bits(new.tilt))
    assert np.array_equal(bits(was.shake), bits(new.shake))
    res = run_cli(["dataset", "info", old, "--json"], home)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["shard_schema_versions"] == [2]

    # a resumed collect adds a shard: the old ones are rewritten first, so all share a schema
    resumed = tmp_path / "resumed"
    shutil.copytree(old, resumed)
    first = dataset.shard_files(resumed)[0]
    extra = pq.read_table(first).slice(0, 1).to_pylist()[0]
    extra.update(trial_id=999, tilt=was.tilt[0], shake=was.shake[0])
    extra.update({name: float("nan") for name in dataset.SPECIMEN_COLUMNS})  # a new row has them
    dataset.write_shard(resumed, 999, [extra], shake_frames=65)
    assert {dataset.shard_schema_version(p) for p in dataset.shard_files(resumed)} == {5}
    assert len(dataset.load(resumed)) == 17

    res = run_cli(["dataset", "migrate", old, "--json"], home)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["shards_rewritten"] == len(dataset.shard_files(old))
    assert json.loads((old / "manifest.json").read_text())["schema_version"] == 5
    migrated = dataset.load(old)
    assert np.array_equal(bits(migrated.tilt), bits(new.tilt))
    assert np.array_equal(bits(migrated.shake), bits(new.shake))
    for k, v in new.columns.items():
        if k in dataset.SPECIMEN_COLUMNS:  # not known to the old schema: NaN, never made up
            assert np.isnan(migrated[k]).all(), k
        else:
            assert np.array_equal(migrated[k], v, equal_nan=v.dtype.kind == "f"), k
    assert load_hf(old, tmp_path / "hf").num_rows == 16
    meta, _ = card(old)
    assert meta["dataset_info"]["splits"][0]["num_examples"] == 16


@pytest.mark.parametrize("command", [["dataset", "info"], ["view", "--save", "x.rrd"]])
def test_not_a_dataset_and_an_unknown_schema_version_get_one_line_and_exit_2(
    command, tmp_path, home
):
    plain = tmp_path / "plain"
    plain.mkdir()
    (plain / "notes.txt").write_text("hello")
    future = tmp_path / "future"
    future.mkdir()
    (future / "manifest.json").write_text(json.dumps({"schema_version": 99}))
    for folder, says in ((plain, "not a swingctl dataset"), (future, "schema version 99")):
        res = run_cli([*command, folder], home, cwd=tmp_path)
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2, res.stderr
        assert len(lines) == 1 and lines[0].startswith("swingctl: error: "), res.stderr
        assert says in lines[0]
    assert not (tmp_path / "x.rrd").exists()
