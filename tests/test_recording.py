"""Recordings read back: what every command logs equals what it measured (README, "Recordings").

Files are read with `rerun.chunk.RrdReader`; `rerun rrd verify` must accept each of them.
"""

from __future__ import annotations

import json
import re
import socket
import subprocess
import threading
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest
import typer
from typer.testing import CliRunner

from backends.sim.specimens import Tolerances
from stages import tilt as tilt_stage
from swingctl.commands import learn, rig, view
from swingctl.commands import swing as deploy_commands
from swingctl.commands.options import open_recorder
from swingctl.common.errors import UserError
from swingctl.config import recipe as recipes
from swingctl.record.recording import (
    MARKER_PITCH_PX,
    TRIAL_SLOT_S,
    frame_grid_px,
    log_embeddings,
)
from swingctl.view import viewer
from tests.conftest import clean_env, rerun_cli, run_cli

runner = CliRunner()
SHAKE_FRAMES = 65


@pytest.fixture(scope="module")
def app() -> typer.Typer:
    a = typer.Typer()
    for module in (rig, learn, deploy_commands, view):
        module.register(a)
    return a


@pytest.fixture
def quiet_home(home: Path, monkeypatch) -> Path:
    """In-process commands: the same temporary HOME and no analytics as a subprocess gets."""
    for k, v in clean_env(home).items():
        monkeypatch.setenv(k, v)
    return home


def invoke(app: typer.Typer, args: list) -> dict:
    res = runner.invoke(app, [str(a) for a in args])
    assert res.exit_code == 0, (res.exception, res.stdout, res.stderr)
    return res


# --- reading recordings back ----------------------------------------------------------------
def verify(home: Path, *paths: Path) -> None:
    res = subprocess.run(
        [*rerun_cli(), "rrd", "verify", *map(str, paths)],
        env=clean_env(home),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stdout + res.stderr


def read(path: Path, footer: bool = True) -> dict[str, list]:
    """Entity path -> record batches of the (only) recording in `path`."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    chunks = reader.store().stream() if footer else reader.stream()
    out: dict[str, list] = defaultdict(list)
    for chunk in chunks:
        out[chunk.entity_path].append(chunk.to_record_batch())
    return out


def column(batches: list, name: str, *, by: str | None = None) -> list:
    """Rows of one component (or index) column over every batch, sorted by index `by`."""
    rows = []
    for rb in batches:
        if name not in rb.schema.names:
            continue
        keys = rb.column(by).to_pylist() if by else [0] * rb.num_rows
        rows += [(k, v) for k, v in zip(keys, rb.column(name).to_pylist(), strict=True)]
    return [v for _, v in sorted(rows, key=lambda kv: kv[0])] if by else [v for _, v in rows]


def tensors(batches: list, trial: int | None = None) -> np.ndarray:
    """The tactile/field tensors, in time order: shape and names from the struct, the values
    from the F32 child of the buffer's dense union."""
    rows = []
    for rb in batches:
        trials = rb.column("trial").to_pylist()
        times = rb.column("sim_time").cast("int64").to_pylist()
        for k, t, cell in zip(trials, times, rb.column("Tensor:data").to_pylist(), strict=True):
            if trial is not None and k != trial:
                continue
            (tensor,) = cell
            assert tensor["names"] == ["row", "col", "xy"]
            rows.append((t, np.asarray(tensor["buffer"], np.float32).reshape(tensor["shape"])))
    return np.stack([v for _, v in sorted(rows, key=lambda kv: kv[0])])


def of_trial(batches: list, name: str, trial: int) -> list:
    """The rows of component `name` logged for `trial` (static styling rows have no trial)."""
    out = []
    for rb in batches:
        if "trial" in rb.schema.names and name in rb.schema.names:
            pairs = zip(rb.column("trial").to_pylist(), rb.column(name).to_pylist(), strict=True)
            out += [v for k, v in pairs if k == trial]
    return out


def scalars(batches: list, trial: int) -> list[float]:
    return [x for v in of_trial(batches, "Scalars:scalars", trial) for x in v]


def stores(path: Path) -> tuple[list, list]:
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    return reader.recordings(), reader.blueprints()


def blueprint_text(path: Path) -> str:
    """Every string the recording's blueprint holds (view names among them)."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    text = []
    for chunk in reader.store(store=reader.blueprints()[0]).stream():
        for col in chunk.to_record_batch().columns:
            if "string" in str(col.type) or "utf8" in str(col.type):
                text.append(json.dumps(col.to_pylist()))
    return " ".join(text)


# --- collect ---------------------------------------------------------------------------------
def test_collect_recording_equals_the_dataset(tiny_dataset, tiny_recipe_file, home) -> None:
    data, rec = tiny_dataset
    verify(home, rec)
    table = pq.read_table(sorted((data / "shards").glob("*.parquet"))[-1]).to_pylist()
    logged = read(rec)
    per_angle = tilt_stage.frames_per_angle(recipes.load(tiny_recipe_file).tilt)
    for row in (table[0], table[-1]):
        tid = row["trial_id"]
        fields = tensors(logged["/tactile/field"], tid)
        tilt = np.asarray(row["tilt"], np.float32).reshape(-1, 12, 14, 2)
        shake = np.asarray(row["shake"], np.float32).reshape(-1, 12, 14, 2)
        reads = len(tilt) * per_angle  # every read is logged; the dataset keeps each hold's mean
        assert fields.shape == (reads + SHAKE_FRAMES, 12, 14, 2)
        holds = fields[:reads].reshape(len(tilt), per_angle, 12, 14, 2)
        np.testing.assert_array_equal(holds.mean(1, dtype=np.float64).astype(np.float32), tilt)
        np.testing.assert_array_equal(fields[reads:], shake)
        assert scalars(logged["/trial/final_angle"], tid) == [row["final_angle_deg"]]
        assert scalars(logged["/trial/width"], tid) == [row["width_mm"]]
        # the arrows are the same field, drawn x8 from the marker grid
        vectors = of_trial(logged["/tactile/markers"], "Arrows2D:vectors", tid)
        assert len(vectors) == len(fields)
        np.testing.assert_allclose(
            np.array(vectors[-1]), fields[-1].reshape(-1, 2) * MARKER_PITCH_PX * 8, rtol=1e-6
        )
    # the trial's series sit inside its slot of the time axis
    times = [t for rb in logged["/robot/wrist/z"] for t in rb.column("sim_time").cast("int64")]
    trials = [k for rb in logged["/robot/wrist/z"] for k in rb.column("trial").to_pylist()]
    slot = np.array([t.as_py() for t in times]) / 1e9 / TRIAL_SLOT_S
    assert np.all(np.floor(slot) == np.array(trials))
    # ids and the recipe say what made it; level frames has no scene and no images
    (recording,), (bp,) = stores(rec)
    assert recording.application_id == bp.application_id == "swingctl-collect"
    assert re.fullmatch(r"collect-tiny-seed0-[0-9a-f]{8}", recording.recording_id)
    doc = column(logged["/recipe"], "TextDocument:text")
    assert doc == [[tiny_recipe_file.read_text()]]
    assert not any(e.startswith(("/scene", "/tactile/frame")) for e in logged)
    assert "Per trial: final angle (deg)" in blueprint_text(rec)


def test_levels_record_what_the_readme_says(
    app, tiny_recipe_file: Path, tmp_path: Path, quiet_home: Path
) -> None:
    sizes, rows = {}, {}
    tilt_reads = 3 * tilt_stage.frames_per_angle(recipes.load(tiny_recipe_file).tilt)
    for level in ("summary", "frames", "full"):
        out, rec = tmp_path / level, tmp_path / f"{level}.rrd"
        args = ["collect", tiny_recipe_file, "--out", out, "--recording", rec, "--json"]
        invoke(app, [*args, "--objects", "foam-7.3g@115mm", "--record-level", level])
        sizes[level] = rec.stat().st_size
        rows[level] = pq.read_table(out / "shards").to_pylist()
        logged = read(rec)
        n_fields = len(tensors(logged["/tactile/field"]))
        series = "/robot/wrist/angle" in logged
        scene = [e for e in logged if e.startswith("/scene/")]
        frames = logged.get("/tactile/frame", [])
        if level == "summary":
            # the dataset's three tilt fields per trial (each hold's mean), nothing else
            assert n_fields == 4 * 3 and not series and not scene and not frames
        elif level == "frames":
            every = 4 * (tilt_reads + SHAKE_FRAMES)
            assert n_fields == every and series and not scene and not frames
        else:
            assert n_fields == 4 * (tilt_reads + SHAKE_FRAMES) and series
            check_scene(logged)
            check_frames(logged)
            assert "Tactile frame + markers" in blueprint_text(rec)
    verify(quiet_home, *(tmp_path / f"{lv}.rrd" for lv in ("summary", "frames", "full")))
    assert sizes["summary"] < sizes["frames"] < sizes["full"]
    # rendering frames and keeping poses never changes what the robot felt
    assert rows["full"] == rows["summary"] == rows["frames"]


def check_scene(logged: dict) -> None:
    """3D: the rig's primitives, and the hand's pose follows the wrist's measured height."""
    for entity in ("/scene/hand/palm", "/scene/gel_body/gel_pad", "/scene/box/box_floor"):
        assert column(logged[entity], "Boxes3D:half_sizes"), entity
    assert column(logged["/scene/object/rack"], "Capsules3D:lengths")
    centers = column(logged["/scene/object/disk"], "Cylinders3D:centers")
    # this specimen's disk, on its seat within the print's band of the nominal 115 mm
    band = Tolerances().disk_pos_m
    assert len(centers) == 4 and all(c == centers[0] for c in centers)
    assert centers[0][0][2] == pytest.approx(-0.115, abs=band) and centers[0][0][2] != -0.115
    z = np.array(column(logged["/scene/hand"], "Transform3D:translation", by="sim_time"))
    wrist = column(logged["/robot/wrist/z"], "Scalars:scalars", by="sim_time")
    assert len(z) == len(wrist) > 1000
    # MuJoCo's body poses trail qpos by one physics step (1 ms): close, and aligned sample
    # for sample (a shift by one sample either way fits worse)
    hand, slide = z[:, 0, 2], 0.35 + np.ravel(wrist) / 1000.0
    err = [np.abs(hand[1:-1] - slide[1 + k : len(slide) - 1 + k]).mean() for k in (-1, 0, 1)]
    assert err[1] < min(err[0], err[2]) and np.abs(hand - slide).max() < 1e-3
    quat = np.array(column(logged["/scene/object"], "Transform3D:quaternion", by="sim_time"))
    np.testing.assert_allclose(np.linalg.norm(quat[:, 0], axis=1), 1.0, atol=1e-6)


def check_frames(logged: dict) -> None:
    """The images are dots on the gel where the field says; the overlay arrows point there."""
    blobs = column(logged["/tactile/frame"], "EncodedImage:blob", by="sim_time")
    fields = tensors(logged["/tactile/field"])
    assert len(blobs) == len(fields)
    vectors = column(logged["/tactile/frame/markers"], "Arrows2D:vectors", by="sim_time")
    for k in (2, len(blobs) - 1):  # the last tilt frame; the last shake frame
        img = cv2.imdecode(np.frombuffer(bytes(blobs[k][0]), np.uint8), cv2.IMREAD_GRAYSCALE)
        assert img.shape == (240, 280)
        grid, pitch = frame_grid_px(*img.shape)
        assert pitch.tolist() == [MARKER_PITCH_PX, MARKER_PITCH_PX]
        tips = grid + fields[k].reshape(-1, 2) * pitch
        np.testing.assert_allclose(np.array(vectors[k]), fields[k].reshape(-1, 2) * pitch, 1e-5)
        x, y = np.clip(np.round(tips).astype(int), 0, [279, 239]).T
        between = np.clip(np.round(tips + pitch / 2).astype(int), 0, [279, 239]).T
        # dots are dark (about 25 grey levels), the gel between them is lit (about 150)
        assert np.median(img[y, x]) < 80 < np.median(img[between[1], between[0]])


# --- stage, live --------------------------------------------------------------------------
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_stage_streams_live_to_a_grpc_server(tiny_recipe_file: Path, tmp_path: Path, home) -> None:
    """--connect against a real `rerun` gRPC server (which saves what it receives), with the
    file written as well: both hold the same tilt fields."""
    port, saved, local = free_port(), tmp_path / "server.rrd", tmp_path / "stage.rrd"
    server = subprocess.Popen(
        [*rerun_cli(), "--bind", "127.0.0.1", "--port", str(port), "--save", str(saved)],
        env=clean_env(home),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    listening = threading.Event()

    def watch() -> None:
        for line in server.stdout:
            if "Listening for gRPC" in line:
                listening.set()

    threading.Thread(target=watch, daemon=True).start()
    try:
        assert listening.wait(30), "the rerun gRPC server did not start"
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        res = run_cli(
            ["stage", "tilt", "--recipe", tiny_recipe_file, "--object", "tape-7.3g@115mm"]
            + ["--seed", "3", "--connect", url, "--recording", local, "--json"],
            home,
        )
        assert res.returncode == 0, res.stderr
    finally:
        viewer.stop_group(server)  # SIGTERM to the group: the server closes its file
    verify(home, local)
    (recording,), _ = stores(local)
    assert recording.application_id == "swingctl-stage-tilt"
    got = read(saved, footer=False)  # a server's save has no footer: read it as a stream
    np.testing.assert_array_equal(
        tensors(got["/tactile/field"]), tensors(read(local)["/tactile/field"])
    )
    reads = 3 * tilt_stage.frames_per_angle(recipes.load(tiny_recipe_file).tilt)
    assert len(tensors(got["/tactile/field"])) == reads  # every read, streamed and saved
    assert json.loads(res.stdout)["frames"] == 3  # the stage's result: one field per angle


# --- train, swing, eval-swing -------------------------------------------------------------
def test_train_swing_and_eval_swing_recordings(
    app, tiny_dataset, tiny_recipe_file: Path, tmp_path: Path, quiet_home: Path
) -> None:
    data, _ = tiny_dataset
    runs = tmp_path / "runs"
    files = {k: tmp_path / f"{k}.rrd" for k in ("train", "swing", "eval-swing")}
    invoke(
        app,
        ["train", data, "--variant", "combined", "--split", "unseen", "--epochs", "2"]
        + ["--out", runs / "combined-unseen", "--recording", files["train"], "--json"],
    )
    res = invoke(
        app,
        ["swing", "--run", runs / "combined-unseen", "--target", "90", "--json"]
        + ["--recording", files["swing"]],
    )
    swing = json.loads(res.stdout)
    invoke(
        app,
        ["eval-swing", tiny_recipe_file, "--run", runs, "--trials", "1", "--json"]
        + ["--out", tmp_path / "report", "--recording", files["eval-swing"]],
    )
    verify(quiet_home, *files.values())
    trained = read(files["train"])
    epochs = column(trained["/train/loss"], "epoch", by="epoch")
    assert epochs == sorted(epochs) and len(epochs) >= 1
    assert stores(files["train"])[0][0].application_id == "swingctl-train"
    swung = read(files["swing"])
    assert scalars(swung["/trial/final_angle"], 0) == pytest.approx(
        [swing["achieved_angle_deg"]], abs=1e-3
    )
    chosen = column(swung["/deploy/chosen_width"], "Scalars:scalars")
    assert chosen == [[pytest.approx(swing["width_mm"], abs=1e-4)]]
    labels = column(swung["/deploy/plot/chosen"], "Points2D:labels")
    assert f"{swing['width_mm']:.2f} mm" in labels[0][0]
    assert "Predicted angle over width" in blueprint_text(files["swing"])
    table3 = read(files["eval-swing"])
    achieved = pq.read_table(tmp_path / "report" / "swings.parquet")["achieved_angle_deg"]
    # 4 targets x 1 swing, for combined's paper rule and its safe rule
    logged = [scalars(table3["/trial/final_angle"], k) for k in range(len(achieved))]
    assert len(achieved) == 8 and [len(v) for v in logged] == [1] * 8
    assert [v[0] for v in logged] == pytest.approx(achieved.to_pylist(), abs=1e-3)


# --- learning helpers, options, view ------------------------------------------------------
def test_log_embeddings_colours_the_pca_points_by_object(tmp_path: Path, home) -> None:
    rng = np.random.default_rng(0)
    objects = np.array(["foam-a", "tape-b", "foam-a", "plastic-c", "tape-b"])
    emb, pca = rng.normal(size=(5, 80)), rng.normal(size=(5, 2))
    path = tmp_path / "eval.rrd"
    log_embeddings(path, emb, objects, pca)
    verify(home, path)
    logged = read(path)
    (tensor,) = column(logged["/train/embedding"], "Tensor:data")[0]
    assert tensor["shape"] == [5, 80]
    np.testing.assert_allclose(np.reshape(tensor["buffer"], (5, 80)), emb, rtol=1e-6)
    points = np.array(column(logged["/train/pca"], "Points2D:positions")[0])
    # scaled, and y flipped (image y grows down), never reshuffled
    ratio = points / pca
    np.testing.assert_allclose(ratio[:, 0], ratio[0, 0])
    np.testing.assert_allclose(ratio[:, 1], -ratio[0, 0])
    colors = column(logged["/train/pca"], "Points2D:colors")[0]
    same = [colors[0] == colors[2], colors[1] == colors[4]]
    assert all(same) and len({colors[0], colors[1], colors[3]}) == 3
    assert column(logged["/train/pca"], "Points2D:labels")[0] == list(objects)
    assert stores(path)[0][0].application_id == "swingctl-eval"


def test_open_recorder_refuses_bad_options(tmp_path: Path) -> None:
    common = dict(recording=None, no_record=False, connect=None)
    with pytest.raises(UserError, match="--record-level"):
        open_recorder("collect", "x", **common, level="everything")
    with pytest.raises(UserError, match="--connect"):
        open_recorder("collect", "x", **(common | {"connect": "http://127.0.0.1:9876"}))
    with pytest.raises(UserError, match="contradict"):
        open_recorder("collect", "x", recording=tmp_path / "a.rrd", no_record=True, connect=None)
    rec = open_recorder("collect", "x", recording=None, no_record=True, connect=None)
    assert not rec.enabled  # --no-record: every call is accepted and does nothing
    hw = open_recorder(
        "collect", "x", recording=tmp_path / "hw.rrd", no_record=False, connect=None,
        backend="hardware",
    )  # fmt: skip
    assert hw.time_name == "hw_time"
    hw.close()


def test_view_says_what_is_wrong(app, tmp_path: Path, monkeypatch) -> None:
    res = runner.invoke(app, ["view", str(tmp_path / "missing.rrd")])
    assert isinstance(res.exception, UserError) and "no such recording" in str(res.exception)
    path = tmp_path / "x.rrd"
    path.write_bytes(b"RRF2" + bytes(12))  # a recording's header: past the format check
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    res = runner.invoke(app, ["view", str(path)])
    assert isinstance(res.exception, UserError), res.stdout
    assert "no display" in str(res.exception) and "--web" in str(res.exception)
