"""The real path, end to end: recipe file -> `swingctl` as a subprocess -> dynamixel-sdk ->
Protocol 2.0 packets on a pty -> the servo emulator (in this process), with the real GelSight
Mini video as the tactile camera and rendered ArUco frames as the angle camera.

Nothing here builds a HardwareConfig by hand: every setting comes from the recipe's
[hardware] table (relative paths resolved against the recipe's folder; the CLI runs from
another folder). The emulator's packet count tells whether the servos were touched at all.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest

from backends.hardware import control_table as ct
from backends.hardware.angle import draw_tags
from backends.hardware.backend import SLEEP_POSE
from backends.hardware.calibration import JOINT_IDS, Calibration
from backends.hardware.emulator import ServoBusEmulator, rx150_servos
from tests.conftest import as_in_a_terminal
from tests.hardware.support import LATENCY_MS, RETRIES, ROOT

OBJECT = "foam-7.3g@115mm"
THETA_DEG = 63.0  # the angle camera's object tag turns by this after the rest frames
OBSTACLE_M = 0.034  # the handle stops the closing fingers here
REST_FRAMES = 2  # prepare sees the object, grasp zeroes the angle: both at rest


def angle_video(path: Path, frames: int = 600) -> Path:
    """Two tags, 100 px apart: gripper (id 0) fixed, object (id 1) at rest for REST_FRAMES,
    then turned by THETA_DEG, as a camera looking along the grasp axis would see them."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (320, 240))
    rest = draw_tags([(0, 160, 60, 0.1), (1, 160, 160, 0.1)], (240, 320), tag_px=60)
    turned = draw_tags(
        [(0, 160, 60, 0.1), (1, 160, 160, 0.1 + math.radians(THETA_DEG))], (240, 320), tag_px=60
    )
    for k in range(frames):
        writer.write(cv2.cvtColor(rest if k < REST_FRAMES else turned, cv2.COLOR_GRAY2BGR))
    writer.release()
    return path


def _toml(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


def write_recipe(path: Path, data: dict) -> Path:
    """A recipe dict as TOML: top-level scalars, then tables (one level of subtables)."""
    lines = [f"{k} = {_toml(v)}" for k, v in data.items() if not isinstance(v, dict)]

    def table(name: str, body: dict) -> None:
        lines.append(f"\n[{name}]")
        lines.extend(f"{k} = {_toml(v)}" for k, v in body.items() if not isinstance(v, dict))
        for k, v in body.items():
            if isinstance(v, dict):
                table(f"{name}.{k}", v)

    for k, v in data.items():
        if isinstance(v, dict):
            table(k, v)
    path.write_text("\n".join(lines) + "\n")
    return path


def rig_recipe(folder: Path, port: str, video: Path, **hardware) -> dict:
    """recipes/hardware.toml made small: two objects, 2 trials, a short shake; the rig's
    settings point at the emulator and the cameras (relative paths: this folder)."""
    data = tomllib.loads((ROOT / "recipes" / "hardware.toml").read_text())
    data["trials_per_object"] = 2
    data["objects"] = {"materials": ["foam", "tape"], "disks": [[7.3, 115]]}
    data["splits"] = {"seen_test_fraction": 0.5, "unseen_test_objects": []}
    data["shake"] |= {"frames": 20, "frame_hz": 50.0, "period_s": 0.4}
    data["hardware"] |= {
        "port": port,
        "latency_ms": LATENCY_MS,
        "calibration": "cal.json",
        "camera": str(video),
        "angle_camera": "angle.avi",
        "move_speed_rad_s": 3.0,
        "park_speed_rad_s": 2.0,  # the recipe's 0.5 rad/s folds the arm in 4 s: too slow here
        "park_accel_rad_s2": 20.0,
        "settle_s": 0.05,
        "prepare_timeout_s": 2.0,
        "retries": RETRIES,  # the emulator's stalls: tests/hardware/support.py
        **hardware,
    }
    return data


def lab(tmp_path: Path, emulator: ServoBusEmulator, gelsight_data: Path, **hardware):
    """(recipe path, emulator, folder to run from): a recipe folder with its calibration and
    angle video, and an empty working folder elsewhere."""
    emulator.servos[6].obstacle_tick = Calibration().gripper.width_to_tick(OBSTACLE_M)
    folder = tmp_path / "lab"
    folder.mkdir()
    Calibration().save(folder / "cal.json")
    angle_video(folder / "angle.avi")
    recipe = write_recipe(
        folder / "rig.toml",
        rig_recipe(folder, emulator.port, gelsight_data / "mini_example.avi", **hardware),
    )
    cwd = tmp_path / "elsewhere"
    cwd.mkdir()
    return recipe, emulator, cwd


@pytest.fixture
def rig(tmp_path: Path, emulator: ServoBusEmulator, gelsight_data: Path):
    return lab(tmp_path, emulator, gelsight_data)


def swingctl(*args: str, cwd: Path, timeout: float = 120, stdin: str | None = None):
    env = os.environ | {"COLUMNS": "200", "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "swingctl", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        input=stdin,
    )


def one_error_line(result) -> str:
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert len(lines) == 1 and lines[0].startswith("swingctl: error: "), result.stderr
    assert "Traceback" not in result.stderr
    return lines[0]


def bus_state(emu: ServoBusEmulator) -> str:
    """What a failed run's message adds: was the emulator still serving, and when it last
    heard a packet (tells a stalled host from a stuck emulator)."""
    quiet = time.monotonic() - emu.last_packet_at if emu.packets_seen else float("nan")
    return f"[emulator serving: {emu.serving}, {emu.packets_seen} packets, quiet {quiet:.2f} s]"


def goal_writes(emu: ServoBusEmulator) -> int:
    return emu.sync_writes[116]  # Goal Position


def sleep_ticks() -> dict[int, int]:
    cal = Calibration()
    return {JOINT_IDS[n]: cal.joint(n).to_tick(q) for n, q in SLEEP_POSE.items()}


def assert_parked(emu: ServoBusEmulator) -> None:
    """Every arm joint's torque went off at the sleep pose (give or take its gravity sag),
    and only after it had got there: the emulator's events are in the order they happened."""
    sleep = sleep_ticks()
    last_on = max(t for t, _, what, _ in emu.events if what == "torque on")
    offs = [(t, i, tick) for t, i, what, tick in emu.events if what == "torque off" and t > last_on]
    assert {i for _, i, _ in offs} >= set(sleep), emu.events[-12:]
    for _, i, tick in offs:
        if i in sleep:
            slack = emu.servos[i].sag_ticks + 3
            assert abs(tick - sleep[i]) <= slack, (i, tick, sleep[i], emu.events[-12:])


def interrupt_when(
    proc: subprocess.Popen, ready, timeout: float = 90.0, again_after_s: float | None = None
) -> tuple[int, str]:
    """SIGINT once `ready()` holds (and a second one `again_after_s` later, as an operator
    pressing Ctrl-C twice); the exit code and stderr."""
    deadline = time.monotonic() + timeout
    while not ready() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert proc.poll() is None, proc.communicate(timeout=30)
    proc.send_signal(signal.SIGINT)
    if again_after_s is not None:
        time.sleep(again_after_s)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    return proc.returncode, stderr


def popen_swingctl(*args: str, cwd: Path) -> subprocess.Popen:
    env = os.environ | {"COLUMNS": "200", "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [sys.executable, "-m", "swingctl", *args],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=as_in_a_terminal,
    )


def test_sigint_during_stage_swing_parks_the_arm_then_torque_off(rig):
    """Ctrl-C mid-swing: the arm is held, folded at the slow profile to its sleep pose, and
    only then let go (an RX150 has no brakes: torque off at once drops it on the GelSight)."""
    recipe, emu, cwd = rig
    args = ["stage", "swing", "--recipe", str(recipe), "--object", OBJECT, "--width", "37"]
    proc = popen_swingctl(*args, "--no-record", "--json", cwd=cwd)
    start = goal_writes(emu)
    # grasp and the move to the swing's start are ~100 goal writes; the swing ~120 more; a
    # second Ctrl-C while the arm folds is held back until it is down
    code, stderr = interrupt_when(proc, lambda: goal_writes(emu) > start + 150, again_after_s=0.3)
    assert code == 130, stderr + bus_state(emu)
    assert "Traceback" not in stderr
    assert all(v == 0 for v in emu.torque_enabled().values())
    assert_parked(emu)
    # the park used the servos' own profile (the rig recipe's park_speed_rad_s 2.0)
    assert emu.servos[2].peek(ct.PROFILE_VELOCITY) == ct.velocity_units(2.0)
    # and the rig runs again at once
    r = swingctl(*args, "--no-record", "--json", cwd=cwd)
    assert r.returncode == 0, r.stderr + bus_state(emu)


def test_a_collision_mid_swing_is_one_line_and_parks(rig):
    """The elbow pushes against something: it draws 1.9 A (the limit is 1.5 A) before it lags
    far. The swing stops, the arm parks, the line names the servo."""
    recipe, emu, cwd = rig

    def blocked() -> None:
        emu.servos[3].extra_current = 700

    def freed() -> None:
        emu.servos[3].extra_current = 0  # the obstacle is gone by the time the arm folds

    start = goal_writes(emu)
    args = ["stage", "swing", "--recipe", str(recipe), "--object", OBJECT, "--width", "37"]
    proc = popen_swingctl(*args, "--no-record", cwd=cwd)
    deadline = time.monotonic() + 90
    while goal_writes(emu) < start + 120 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    blocked()
    emu.after_packets(40, freed)
    _, stderr = proc.communicate(timeout=90)
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2 and len(lines) == 1, stderr + bus_state(emu)
    assert "servo ID 3 (elbow) draws" in lines[0] and "pushing against something" in lines[0]
    assert "parked at the sleep pose, then torque off" in lines[0]
    assert_parked(emu)


def test_hw_park_folds_a_held_arm_then_turns_torque_off(emulator, tmp_path):
    """A process killed with the arm up leaves the servos holding: `hw park` brings it down."""
    for i, tick in {2: 2400, 3: 1700, 4: 2300}.items():
        servo = emulator.servos[i]
        servo.position = float(tick)
        servo.poke(ct.GOAL_POSITION, tick)
        servo.table[ct.TORQUE_ENABLE.address] = 1
    lat = ["--latency-ms", str(LATENCY_MS), "--retries", str(RETRIES)]
    r = swingctl("hw", "park", "--port", emulator.port, *lat, cwd=tmp_path)
    assert r.returncode == 0, r.stderr + bus_state(emulator)
    assert "parked at the sleep pose" in r.stdout
    assert all(v == 0 for v in emulator.torque_enabled().values())
    assert_parked(emulator)
    line = one_error_line(swingctl("hw", "park", "--port", "/dev/ttyNOPE4", cwd=tmp_path))
    assert "/dev/ttyNOPE4" in line


def test_factory_servos_are_configured_at_connect_and_a_mirrored_one_is_refused(rig, tmp_path):
    """Return Delay Time 0 written where it is the factory's 500 us (every reply waited that
    long); the velocity limit and current limits written; a servo whose Drive Mode reads the
    other way round is refused, named, with what to do, before anything moves."""
    recipe, emu, cwd = rig
    assert {s.peek(ct.RETURN_DELAY_TIME) for s in emu.servos.values()} == {250}
    common = ["--recipe", str(recipe), "--object", OBJECT, "--no-record"]
    r = swingctl("stage", "grasp", *common, cwd=cwd)
    assert r.returncode == 0, r.stderr + bus_state(emu)
    s = emu.servos
    assert {x.peek(ct.RETURN_DELAY_TIME) for x in s.values()} == {0}
    # headroom over the planner's 4.0 rad/s: a servo at its cap cannot make up a host stall
    assert {x.peek(ct.VELOCITY_LIMIT) for x in s.values()} == {ct.velocity_units(4.0 * 1.25)}
    assert s[2].peek(ct.CURRENT_LIMIT) == round(1.5 / ct.AMP_PER_CURRENT_UNIT)
    assert [x.peek(ct.DRIVE_MODE) for x in s.values()] == [0, 1, 1, 1, 0, 0]
    assert s[4].peek(ct.PROFILE_ACCELERATION) > 0  # no move without a profile

    # a replaced elbow, fresh from the factory (Drive Mode 0): it would move mirrored
    s[3].poke(ct.DRIVE_MODE, 0)
    before = goal_writes(emu)
    line = one_error_line(swingctl("stage", "grasp", *common, cwd=cwd))
    assert "ID 3 (elbow) has Drive Mode 0 (normal), the calibration expects reverse" in line
    assert "swingctl hw calibrate" in line and "ID 2" not in line
    assert goal_writes(emu) == before and s[3].peek(ct.DRIVE_MODE) == 0


def test_the_stock_arm_runs_with_its_xl430_gripper_in_pwm_mode(tmp_path, gelsight_data):
    """`servos = "stock"`: XL430-W250 on IDs 4-6 (no current registers, no mode 5); the
    gripper driven in PWM mode under a PWM limit, its range kept in software (mode 16 has no
    position limits). The paper's recipe on this arm is refused, naming each servo."""
    with ServoBusEmulator(rx150_servos(servos="stock")) as emu:
        recipe, emu, cwd = lab(tmp_path, emu, gelsight_data, servos="stock")
        common = ["--recipe", str(recipe), "--object", OBJECT, "--seed", "1", "--no-record"]
        r = swingctl("stage", "swing", "--width", "37", *common, "--json", cwd=cwd)
        assert r.returncode == 0, r.stderr + bus_state(emu)
        swing = json.loads(r.stdout)
        assert swing["outcome"] == "ok"
        assert swing["final_angle_deg"] == pytest.approx(THETA_DEG, abs=1.0)
        s = emu.servos
        assert s[6].mode == ct.MODE_PWM and s[6].peek(ct.PWM_LIMIT) == round(0.39 * 885)
        assert [s[i].mode for i in range(1, 6)] == [3, 3, 3, 3, 3]
        assert s[2].peek(ct.CURRENT_LIMIT) == round(1.5 / ct.AMP_PER_CURRENT_UNIT)
        assert emu.sync_writes[ct.GOAL_PWM.address] > 0  # the grip is a PWM, not a current
        # the software keeps the gripper inside its calibrated ticks (a sample's travel over)
        g = Calibration().gripper
        assert g.closed_tick - 30 <= s[6].min_seen and s[6].max_seen <= g.open_tick + 30
        assert all(v == 0 for v in emu.torque_enabled().values())

        # the dry run plans the PWM gripper's force against its PWM limit
        r = swingctl("collect", str(recipe), "--dry-run", "--json", cwd=cwd)
        assert r.returncode == 0, r.stderr
        reset = json.loads(r.stdout)["stages"][-1]
        assert reset["closest_limit"].startswith("gripper PWM ")
        assert reset["closest_limit"].endswith(" of 39%")

        # calibrated as the stock arm it is; as the paper's, refused naming the servos
        cal_args = ["hw", "calibrate", "--port", emu.port, "--latency-ms", str(LATENCY_MS)]
        cal_args += ["--retries", str(RETRIES)]
        cal_args += ["--out", str(tmp_path / "stock.json")]
        line = one_error_line(swingctl(*cal_args, cwd=cwd, stdin=""))
        assert "ID 4 (wrist_angle) is a XL430-W250" in line
        r = swingctl(*cal_args, "--servos", "stock", cwd=cwd, stdin="")
        assert r.stdout.startswith("1/4") and "no answer on stdin" in r.stderr

        paper = _with(recipe, "paper.toml", lambda d: d["hardware"].update(servos="paper"))
        before = goal_writes(emu)
        line = one_error_line(swingctl("stage", "grasp", "--recipe", str(paper), cwd=cwd))
        assert 'servos = "paper"' in line
        for i, name in ((4, "wrist_angle"), (5, "wrist_rotate"), (6, "gripper")):
            assert f"ID {i} ({name}) is a XL430-W250 (1060), expected XM430-W350" in line
        assert goal_writes(emu) == before


def test_stage_tilt_and_swing_run_on_the_servos_from_the_recipe(rig):
    recipe, emu, cwd = rig
    common = ["--recipe", str(recipe), "--object", OBJECT, "--seed", "1", "--no-record", "--json"]
    r = swingctl("stage", "tilt", *common, cwd=cwd)
    assert r.returncode == 0, r.stderr + bus_state(emu)
    tilt = json.loads(r.stdout)
    assert tilt["frames"] == 3 and tilt["in_hand"] is True
    # the GelSight video's fields: finite, and not all zero (the gel is pressed in the video)
    assert all(np.isfinite(tilt["mean_displacement"]))
    assert max(tilt["mean_displacement"]) > 0
    assert goal_writes(emu) > 200  # the trajectory went to the servos, sample by sample
    assert emu.servos[6].mode == 5  # the gripper in current-based position mode
    assert all(v == 0 for v in emu.torque_enabled().values())  # closed: torque off

    r = swingctl("stage", "swing", "--width", "37", *common, cwd=cwd)
    assert r.returncode == 0, r.stderr + bus_state(emu)
    swing = json.loads(r.stdout)
    assert swing["outcome"] == "ok" and swing["width_mm"] == 37
    # the angle camera's tags turned by THETA_DEG after the rest frames
    assert swing["final_angle_deg"] == pytest.approx(THETA_DEG, abs=1.0)

    # the same recipe with --backend sim runs the sim: the servos hear nothing
    before = emu.packets_seen
    r = swingctl("stage", "grasp", *common, "--backend", "sim", cwd=cwd)
    assert r.returncode == 0, r.stderr
    assert emu.packets_seen == before


def test_swing_closed_loop_reads_the_angle_camera_on_the_servos(rig, tiny_dataset, tmp_path):
    """`swing --closed-loop --backend hardware`: explore on the servos, choose the width with a
    trained model, and read the ArUco frames as the loop's sensor at the recipe's rate."""
    recipe, emu, cwd = rig
    data = tomllib.loads(recipe.read_text())
    # the model's inputs: the recipe's own shake (65 frames), the one the tiny dataset has
    data["shake"] = tomllib.loads((ROOT / "recipes" / "hardware.toml").read_text())["shake"]
    write_recipe(recipe, data)
    run = tmp_path / "combined-unseen"
    args = ["train", str(tiny_dataset[0]), "--variant", "combined", "--split", "unseen"]
    r = swingctl(*args, "--out", str(run), "--epochs", "1", "--no-record", cwd=cwd, timeout=300)
    assert r.returncode == 0, r.stderr
    before = goal_writes(emu)
    args = ["swing", "--run", str(run), "--target", "90", "--recipe", str(recipe)]
    r = swingctl(*args, "--object", OBJECT, "--closed-loop", "--no-record", "--json", cwd=cwd)
    assert r.returncode == 0, r.stderr + bus_state(emu)
    out = json.loads(r.stdout)
    assert out["closed_loop"] is True and out["outcome"] == "ok"
    # [swing.feedback] of recipes/hardware.toml: 30 Hz over the swing's 1.17 s at 100 Hz (a busy
    # host runs late samples, which stretches the swing: the frames keep to 30 Hz of its time)
    assert 0.8 * 30 * 1.17 <= out["sensor_readings"] <= 30 * 2.0
    # the video's tags stand still at THETA_DEG: no rise, so the loop leaves it to the open loop
    assert out["retighten_reason"] == "open loop"
    assert out["achieved_angle_deg"] == pytest.approx(THETA_DEG, abs=1.0)
    assert goal_writes(emu) - before > 300  # grasp, tilt, shake, swing, reset on the servos


def test_dry_run_plans_every_stage_and_moves_nothing(rig, tmp_path):
    recipe, emu, cwd = rig
    out = tmp_path / "never"
    r = swingctl("collect", str(recipe), "--dry-run", "--json", "--out", str(out), cwd=cwd)
    assert r.returncode == 0, r.stderr
    plan = json.loads(r.stdout)
    names = [s["stage"] for s in plan["stages"]]
    assert names == ["grasp", "tilt", "shake", "swing 35 mm", "swing 39.7 mm", "reset"]
    for s in plan["stages"]:
        assert s["duration_s"] > 0 and s["samples"] > 0 and 0 < s["limit_use"] <= 1
    tilt = plan["stages"][1]
    assert tilt["samples"] == round(tilt["duration_s"] * tilt["rate_hz"])
    assert 0 < tilt["peak_joint_speed_rad_s"] <= 4.5
    assert emu.packets_seen == 0 and not out.exists()

    r = swingctl("stage", "swing", "--recipe", str(recipe), "--width", "36", "--dry-run", cwd=cwd)
    assert r.returncode == 0, r.stderr
    assert "swing 35 mm" in r.stdout and "closest limit" in r.stdout

    # the paper's sim-speed swing: refused before anything moves, with the stage named
    data = tomllib.loads(recipe.read_text())
    data["swing"] |= {"momentum_dps": 1200.0, "reverse_dps": -1200.0}
    fast = write_recipe(recipe.parent / "fast.toml", data)
    for args in (["collect", str(fast), "--dry-run"], ["collect", str(fast), "--out", str(out)]):
        line = one_error_line(swingctl(*args, cwd=cwd))
        assert "swing 35 mm" in line and "refused before the robot moves" in line
    assert emu.packets_seen == 0 and not out.exists()


def test_collect_interrupted_then_resumed(rig, tmp_path):
    recipe, emu, cwd = rig
    out = tmp_path / "dataset"
    args = [
        "collect",
        str(recipe),
        "--trials-per-object",
        "2",
        "--objects",
        OBJECT,
        "--out",
        str(out),
        "--no-record",
        "--json",
    ]
    proc = popen_swingctl(*args, cwd=cwd)
    first = out / "shards" / "shard-00000.parquet"
    deadline = time.monotonic() + 90
    while not first.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert first.exists(), proc.communicate(timeout=30)
    time.sleep(0.5)  # well inside the second trial
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 130, stderr
    # typer turns Ctrl-C into exit 130 (swingctl.cli adds at most its one line)
    assert len([ln for ln in stderr.splitlines() if ln.strip()]) <= 1, stderr
    assert "Traceback" not in stderr
    assert all(v == 0 for v in emu.torque_enabled().values())  # Ctrl-C left torque off
    assert_parked(emu)  # ...after the arm was folded to its sleep pose, not where it stood
    assert sorted(p.name for p in (out / "shards").glob("*.parquet")) == ["shard-00000.parquet"]

    r = swingctl(*args, "--resume", cwd=cwd)
    assert r.returncode == 0, r.stderr + bus_state(emu)
    summary = json.loads(r.stdout)
    assert summary["trials_run"] == 1 and summary["trials_skipped"] == 1
    table = pq.read_table(out / "shards")
    assert table.num_rows == 2
    assert sorted(table.column("trial_id").to_pylist()) == [0, 1]
    assert set(table.column("object_id").to_pylist()) == {OBJECT}
    angles = table.column("final_angle_deg").to_pylist()
    assert angles == pytest.approx([THETA_DEG] * 2, abs=1.0)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["backend"] == "hardware" and manifest["status"] == "complete"
    assert all(v == 0 for v in emu.torque_enabled().values())


def test_two_workers_on_hardware_are_refused(rig, tmp_path):
    recipe, emu, cwd = rig
    line = one_error_line(
        swingctl("collect", str(recipe), "--workers", "2", "--out", str(tmp_path / "d"), cwd=cwd)
    )
    assert "--workers 2" in line and "one worker" in line
    assert emu.packets_seen == 0 and not (tmp_path / "d").exists()


def _with(recipe: Path, name: str, edit) -> Path:  # type: ignore[no-untyped-def]
    data = tomllib.loads(recipe.read_text())
    edit(data)
    return write_recipe(recipe.parent / name, data)


def test_bad_rig_settings_are_one_line_and_move_nothing(rig):
    recipe, emu, cwd = rig
    lab = recipe.parent
    (lab / "broken.json").write_text("{ not json")
    wide = json.loads((lab / "cal.json").read_text())
    wide["joints"]["shoulder"]["max_rad"] = math.radians(130)
    (lab / "wide.json").write_text(json.dumps(wide))
    (lab / "garbage.avi").write_bytes(b"not a video" * 100)
    empty = cv2.VideoWriter(str(lab / "empty.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 30, (64, 48))
    empty.release()
    cases = {
        "unknown key": (lambda d: d["hardware"].update(porrt="/dev/x"), "hardware.porrt"),
        "wrong type": (lambda d: d["hardware"].update(baudrate="fast"), "hardware.baudrate"),
        "bad sign": (lambda d: d["hardware"].update(angle_sign=2), "hardware.angle_sign"),
        "home key": (lambda d: d["hardware"]["home"].update(y_m=0.1), "hardware.home.y_m"),
        "missing calibration": (
            lambda d: d["hardware"].update(calibration="nope.json"),
            "nope.json does not exist",
        ),
        "malformed calibration": (
            lambda d: d["hardware"].update(calibration="broken.json"),
            "broken.json is malformed",
        ),
        "wider calibration": (
            lambda d: d["hardware"].update(calibration="wide.json"),
            "shoulder limits",
        ),
        "garbage camera": (lambda d: d["hardware"].update(camera="garbage.avi"), "garbage.avi"),
        "camera without frames": (
            lambda d: d["hardware"].update(angle_camera="empty.avi"),
            "empty.avi gives no frames",
        ),
    }
    for name, (edit, expected) in cases.items():
        bad = _with(recipe, "bad.toml", edit)
        r = swingctl("stage", "grasp", "--recipe", str(bad), "--no-record", cwd=cwd)
        line = one_error_line(r)
        assert expected in line, (name, line)
        assert emu.packets_seen == 0, name  # refused before the bus was opened


def _prompt(proc: subprocess.Popen, starts: str) -> str:
    while True:
        line = proc.stdout.readline()
        assert line, f"no prompt {starts!r}: {proc.stderr.read()}"
        if line.startswith(starts):
            return line


def _settle(emu: ServoBusEmulator, reads: int = 3) -> None:
    """Wait until the calibration has read the servos `reads` more times (it samples them)."""
    seen = emu.packets_seen
    deadline = time.monotonic() + 20
    while emu.packets_seen < seen + reads and time.monotonic() < deadline:
        time.sleep(0.01)


def test_hw_calibrate_answers_from_stdin(tmp_path):
    """Drive Mode set as Interbotix's; the home pose checked against tick 2048, never taken as
    the zero; the limits from the stops the joints reached, inside them by the margin."""
    servos = rx150_servos(drive_modes_set=False)  # fresh servos: factory Drive Mode 0
    home = {1: 2040, 2: 2060, 3: 2030, 4: 2055, 5: 2011}  # a hand-held home, a little off
    with ServoBusEmulator(servos) as emulator:
        out = tmp_path / "cal" / "rx150.json"
        env = os.environ | {"PYTHONPATH": str(ROOT)}
        cmd = [sys.executable, "-m", "swingctl", "hw", "calibrate", "--port", emulator.port]
        cmd += ["--out", str(out), "--latency-ms", str(LATENCY_MS), "--retries", str(RETRIES)]
        proc = subprocess.Popen(
            cmd,
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        _prompt(proc, "1/4")
        assert all(v == 0 for v in emulator.torque_enabled().values())  # the operator moves it
        # Drive Mode 1 on shoulder, elbow, wrist_angle (rx150.yaml), before any tick is read
        assert [emulator.servos[i].reversed for i in range(1, 7)] == [0, 1, 1, 1, 0, 0]
        for i, tick in home.items():
            emulator.servos[i].position = float(tick)
        proc.stdin.write("\n")
        proc.stdin.flush()
        _prompt(proc, "2/4")
        stops = {  # (low, high) tick each joint is taken to; elbow's high stop at +80 deg
            1: (100, 4000),
            2: (800, 3300),
            3: (850, 2048 + round(math.radians(80) / (2 * math.pi / 4096))),
            4: (880, 3500),
            5: (5, 4090),
        }
        for end in (0, 1):
            for i, ticks in stops.items():
                emulator.servos[i].position = float(ticks[end])
            _settle(emulator)
        for i, tick in home.items():
            emulator.servos[i].position = float(tick)
        _settle(emulator)
        proc.stdin.write("\n")
        proc.stdin.flush()
        _prompt(proc, "3/4")
        emulator.servos[6].position = 1450.0  # closed on the 31 mm block
        proc.stdin.write("31\n")
        proc.stdin.flush()
        _prompt(proc, "4/4")
        emulator.servos[6].position = 2650.0  # opened on the 70 mm block
        proc.stdin.write("70\n")
        proc.stdin.flush()
        _, stderr = proc.communicate(timeout=30)
        assert proc.returncode == 0, stderr
        cal = Calibration.load(out)
        names = ("waist", "shoulder", "elbow", "wrist_angle", "wrist_rotate")
        assert {n: cal.joint(n).offset_tick for n in names} == dict.fromkeys(names, 2048)
        g = cal.gripper
        assert (g.closed_tick, g.open_tick, g.closed_width_m, g.open_width_m) == (
            1450,
            2650,
            0.031,
            0.070,
        )
        # the spec where the stops lie beyond it; 5 deg inside a stop that is nearer
        assert cal.joint("shoulder").max_rad == pytest.approx(math.radians(100))
        assert math.degrees(cal.joint("elbow").max_rad) == pytest.approx(75.0, abs=0.2)
        assert not list(out.parent.glob("*.tmp"))  # written atomically
        assert all(v == 0 for v in emulator.torque_enabled().values())

        # a piped script: existing file refused; a width outside the RX150's; no answer at all
        cmd_all = cmd[3:]
        line = one_error_line(swingctl(*cmd_all, cwd=tmp_path, stdin="\n\n31\n70\n"))
        assert "exists" in line and "--force" in line
        before = out.read_text()
        emulator.servos[2].position = 2140.0  # 8 deg off the zero: not home, or a horn off
        line = one_error_line(swingctl(*cmd_all, "--force", cwd=tmp_path, stdin="\n\n31\n70\n"))
        assert "shoulder reads tick 2140, +92 ticks" in line and "from 2048" in line
        emulator.servos[2].position = 2048.0
        line = one_error_line(swingctl(*cmd_all, "--force", cwd=tmp_path, stdin="\n\n31\n70\n"))
        assert "not taken to both of their stops" in line and "waist" in line
        line = one_error_line(swingctl(*cmd_all, "--force", cwd=tmp_path, stdin=""))
        assert "no answer on stdin" in line
        assert out.read_text() == before  # a refused calibration never costs the old one
