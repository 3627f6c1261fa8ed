"""meta.json (what made a folder), and datasets that record and check the engine's version."""

from __future__ import annotations

import json
import shutil
from importlib import metadata

from swingctl.common.run_meta import NOT_A_CHECKOUT, make_meta, now, write_meta
from tests.conftest import ROOT, run_cli


def test_meta_says_what_made_it(tmp_path) -> None:
    started = now()
    path = write_meta(tmp_path, started, [tmp_path / "x.rrd", None], variant="tilt")
    meta = json.loads(path.read_text())
    assert meta["versions"]["mujoco"] == metadata.version("mujoco")
    assert meta["versions"]["numpy"] == metadata.version("numpy")
    assert meta["recordings"] == [str(tmp_path / "x.rrd")] and meta["variant"] == "tilt"
    assert meta["started"] == started <= meta["ended"]
    if (ROOT / ".git").exists():
        assert len(meta["git_commit"].removesuffix("+dirty")) == 40
    else:
        assert meta["git_commit"] == NOT_A_CHECKOUT
    # a second writer keeps the first one's record
    write_meta(tmp_path, now(), [], what="second")
    again = json.loads(path.read_text())
    assert again["what"] == "second" and again["earlier"][0]["variant"] == "tilt"
    assert set(make_meta(now())) >= {"command", "swingctl_version", "host", "started", "ended"}


def test_a_dataset_of_another_mujoco_is_not_resumed(
    tiny_dataset, tiny_recipe_file, tmp_path, home
) -> None:
    out = tmp_path / "old"
    shutil.copytree(tiny_dataset[0], out)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["versions"]["mujoco"] == metadata.version("mujoco")
    manifest["versions"]["mujoco"] = "3.3.0"
    (out / "manifest.json").write_text(json.dumps(manifest))
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    res = run_cli(["collect", tiny_recipe_file, "--out", out, "--resume"], home, timeout=60)
    assert res.returncode == 2, res.stderr
    assert "another MuJoCo version (3.3.0 there" in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.splitlines()) == 1
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == before
