"""`swingctl hw check` and `swingctl hw track` through typer's CliRunner."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from backends.hardware.emulator import EmulatedServo, ServoBusEmulator, rx150_servos
from swingctl.commands.hw import app
from tests.hardware.support import LATENCY_MS

LAT = ["--latency-ms", str(LATENCY_MS), "--loop-samples", "20"]


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner(env={"COLUMNS": "160"})  # wide enough that rich wraps no name


def one_error_line(result) -> str:
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.output and "Traceback" not in result.stderr
    return lines[0]


def test_check_shows_every_servo(runner, emulator):
    emulator.servos[2].temperature_c = 47
    result = runner.invoke(app, ["check", "--port", emulator.port, *LAT])
    assert result.exit_code == 0, result.stderr
    for name in ("waist", "shoulder", "elbow", "wrist_angle", "wrist_rotate", "gripper"):
        assert name in result.stdout
    assert result.stdout.count("XM430-W350") == 6 and "47" in result.stdout
    assert all(v == 0 for v in emulator.torque_enabled().values())


def test_check_json(runner, emulator):
    result = runner.invoke(app, ["check", "--port", emulator.port, "--json", *LAT])
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    assert [s["id"] for s in data["servos"]] == [1, 2, 3, 4, 5, 6]
    assert data["missing"] == [] and data["servos"][0]["model_number"] == 1020
    assert data["servos"][3]["position"] == 2048 and data["servos"][3]["voltage_v"] == 12.0


def test_check_times_the_bus_and_the_control_loop(runner, emulator):
    result = runner.invoke(app, ["check", "--port", emulator.port, "--json", *LAT])
    assert result.exit_code == 0, result.stderr
    timing = json.loads(result.stdout)["timing"]
    assert timing["samples"] == 20 and timing["rate_hz"] == 100
    for key in ("round_trip", "loop_period", "loop_transactions"):
        assert 0 < timing[key]["median_ms"] <= timing[key]["p99_ms"]
    # 100 Hz on time, give or take a loaded host (no tight timing: the median only)
    assert 5 < timing["loop_period"]["median_ms"] < 40
    print(f"hw check on the emulator: {timing}")
    # the factory's Return Delay Time is named, as a warning (connect writes 0)
    assert "Return Delay Time" in result.stderr and "500 us" in result.stderr
    result = runner.invoke(app, ["check", "--port", emulator.port, *LAT])
    assert "control loop period at 100 Hz" in result.stdout


def test_check_says_when_the_latency_timer_makes_100_hz_impossible(runner, emulator):
    args = ["check", "--port", emulator.port, "--latency-ms", "16", "--loop-samples", "5"]
    result = runner.invoke(app, args)
    assert result.exit_code == 1
    line = [x for x in result.stderr.splitlines() if x.startswith("error:")]
    assert len(line) == 1 and "100 Hz is impossible" in line[0]
    assert "latency timer 16 ms; set it to 1 ms" in line[0]


def test_check_knows_the_stock_arm(runner):
    with ServoBusEmulator(rx150_servos(servos="stock")) as emu:
        result = runner.invoke(app, ["check", "--port", emu.port, "--servos", "stock", *LAT])
        assert result.exit_code == 0, result.stderr
        assert result.stdout.count("XL430-W250") == 3
        result = runner.invoke(app, ["check", "--port", emu.port, *LAT])
    assert result.exit_code == 1
    assert "ID 6 (gripper) on" in result.stderr and 'servos = "paper" arm' in result.stderr


def test_check_reports_the_missing_servo_and_fails(runner, emulator):
    emulator.silence([5])
    result = runner.invoke(app, ["check", "--port", emulator.port, "--json", *LAT])
    assert result.exit_code == 1
    assert json.loads(result.stdout)["missing"] == [{"id": 5, "name": "wrist_rotate"}]
    line = one_error_line(result)
    assert f"servo ID 5 (wrist_rotate) did not answer on {emulator.port} at 1000000 bps" in line


def test_check_names_a_servo_of_another_model(runner):
    servos = rx150_servos()
    servos[2] = EmulatedServo(dxl_id=3, model_number=1060)
    with ServoBusEmulator(servos) as emu:
        result = runner.invoke(app, ["check", "--port", emu.port, *LAT])
    assert result.exit_code == 1
    assert "servo ID 3 (elbow)" in one_error_line(result)
    assert "XL430-W250" in result.stderr and "expected XM430-W350" in result.stderr


def test_check_reports_a_hardware_error(runner, emulator):
    emulator.set_hardware_error(6, 1 << 2)
    result = runner.invoke(app, ["check", "--port", emulator.port, *LAT])
    assert result.exit_code == 1
    assert "servo ID 6 (gripper)" in one_error_line(result) and "overheating" in result.stderr


def test_check_at_the_wrong_rate_names_both_rates(runner, emulator):
    result = runner.invoke(app, ["check", "--port", emulator.port, "--baud", "57600", *LAT])
    assert result.exit_code == 2
    line = one_error_line(result)
    assert f"no servo answered on {emulator.port} at 57600 bps" in line
    assert "--baud 1000000" in line


def test_check_bad_port_and_unsupported_rate(runner, emulator):
    result = runner.invoke(app, ["check", "--port", "/dev/ttyNOPE3", *LAT])
    assert result.exit_code == 2 and "/dev/ttyNOPE3" in one_error_line(result)
    result = runner.invoke(app, ["check", "--port", emulator.port, "--baud", "12345"])
    assert result.exit_code == 2 and "12345" in one_error_line(result)
    result = runner.invoke(app, ["check"])
    assert result.exit_code != 0 and "--port" in result.stderr


def test_track_writes_the_field_of_every_frame(runner, gelsight_data, tmp_path):
    out = tmp_path / "field.npy"
    video = gelsight_data / "mini_example.avi"
    result = runner.invoke(
        app, ["track", str(video), "--grid", "8x10", "--out", str(out), "--json"]
    )
    assert result.exit_code == 0, result.stderr
    field = np.load(out)
    assert field.shape == (219, 8, 10, 2) and field.dtype == np.float32
    assert np.all(field[0] == 0)
    summary = json.loads(result.stdout)
    assert summary["frames"] == 219 and 31 < summary["pitch_px"] < 32.5
    assert summary["max_jump_px"] < 0.5 * summary["pitch_px"]
    assert 0.15 < np.abs(field).max() < 1.0  # pressed and sheared by a fraction of a pitch


def test_track_bad_input_is_one_line(runner, gelsight_data, tmp_path):
    video = str(gelsight_data / "mini_example.avi")
    out = str(tmp_path / "f.npy")
    result = runner.invoke(app, ["track", str(tmp_path / "none.avi"), "--out", out])
    assert result.exit_code == 2 and "none.avi does not exist" in one_error_line(result)
    result = runner.invoke(app, ["track", video, "--grid", "8by10", "--out", out])
    assert result.exit_code == 2 and "8by10" in one_error_line(result)
    result = runner.invoke(app, ["track", video, "--grid", "6x10", "--out", out])
    assert result.exit_code == 2 and "larger than the configured 6 x 10" in one_error_line(result)
    garbage = tmp_path / "garbage.avi"
    garbage.write_bytes(b"not a video at all" * 100)
    result = runner.invoke(app, ["track", str(garbage), "--out", out])
    assert result.exit_code == 2 and "garbage.avi" in one_error_line(result)
