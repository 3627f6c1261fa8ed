"""Issue 32: the arm is safe in the states a lab meets, not only the ones a test starts from.

One rule: never drop a raised arm that can still hold. Each test runs `swingctl` as a
subprocess against the emulator in a state a real arm is found in (left up by a killed run,
in the time-based profile the Interbotix Python API leaves, a joint blocked on the way, a
servo that faults mid-swing, a warm winding) and reads the emulator's torque events: which
joint lost torque, when, and at which tick. `-s` prints each test's timeline.
"""

from __future__ import annotations

import json
import re
import signal
import time
from dataclasses import replace

import pytest

from backends.hardware import control_table as ct
from backends.hardware.calibration import JOINT_IDS, Calibration
from backends.hardware.emulator import ServoBusEmulator, rx150_servos
from tests.hardware.support import LATENCY_MS, RETRIES, stock_gripper_held_error
from tests.hardware.test_e2e_cli import (
    OBJECT,
    _with,
    assert_parked,
    bus_state,
    goal_writes,
    lab,
    one_error_line,
    popen_swingctl,
    sleep_ticks,
    swingctl,
)

# an arm left up: upper arm forward, forearm level, wrist a little down (ticks)
RAISED = {2: 1400, 3: 2700, 4: 2300}
BUS = ["--latency-ms", str(LATENCY_MS), "--retries", str(RETRIES)]
SWING = ["stage", "swing", "--object", OBJECT, "--width", "37", "--no-record"]


@pytest.fixture
def rig(tmp_path, emulator, gelsight_data):
    return lab(tmp_path, emulator, gelsight_data)


def timeline(emu: ServoBusEmulator, title: str) -> str:
    """Each torque change: seconds from the first, servo, joint, what, tick (shown with -s)."""
    t0 = emu.events[0][0] if emu.events else 0.0
    names = {i: n for n, i in JOINT_IDS.items()}
    lines = [f"{title}:"] + [
        f"  {t - t0:6.3f} s  ID {i} {names[i]:<12} {what:<10} tick {tick}"
        for t, i, what, tick in emu.events
    ]
    text = "\n".join(lines)
    print(text)
    return text


def holding(emu: ServoBusEmulator, ids: list[int]) -> None:
    """Each of `ids` powered and holding where it is: its goal is where it stands (give or
    take its gravity sag), so nothing pushes against what stopped it."""
    time.sleep(0.2)
    torque = emu.torque_enabled()
    for i in ids:
        servo = emu.servos[i]
        servo.update()
        assert torque[i] == 1, (i, torque)
        assert abs(servo.position - servo.peek(ct.GOAL_POSITION)) <= servo.sag_ticks + 2, i


def hw_park(emu: ServoBusEmulator, cwd, *extra: str):
    return swingctl("hw", "park", "--port", emu.port, *BUS, *extra, cwd=cwd)


def test_hw_park_on_a_time_based_arm_folds_in_the_parks_own_time(emulator, tmp_path, gelsight_data):
    """Item 1: the Interbotix Python API leaves Drive Mode bit 2 (time-based profile) in
    EEPROM, where Profile Velocity is the move's time in ms. The park reads the bit and writes
    its profile in those units: the fold takes seconds at the park's 0.5 rad/s. The connect
    refusal that sends the user to `hw park` names the register; after the park, connect
    clears the bit (the arm is at rest) and runs."""
    for servo in emulator.servos.values():
        servo.poke(ct.DRIVE_MODE, servo.peek(ct.DRIVE_MODE) | ct.DRIVE_TIME_PROFILE)
        servo.poke(ct.PROFILE_VELOCITY, 2000)  # Interbotix's moving time, ms
    emulator.hold_at(RAISED)
    recipe, emu, cwd = lab(tmp_path, emulator, gelsight_data)
    line = one_error_line(swingctl("stage", "grasp", "--recipe", str(recipe), cwd=cwd))
    assert re.search(r"ID 2 \(shoulder\): [^;]*Drive Mode 5 -> 1", line), line
    assert "swingctl hw park" in line
    assert [emu.torque_enabled()[i] for i in RAISED] == [1, 1, 1]  # refused: still holding
    t = time.monotonic()
    r = hw_park(emu, cwd)
    took = time.monotonic() - t
    timeline(emu, "hw park, time-based profile")
    assert r.returncode == 0, r.stderr + bus_state(emu)
    assert_parked(emu)
    # the shoulder's 526 ticks (0.81 rad) at 0.5 rad/s: 1.6 s and its ramps, not 21 ms
    top = 0.5 / ct.RAD_PER_TICK
    assert emu.servos[2].peak_speed_tick_s <= 1.1 * top, emu.servos[2].peak_speed_tick_s
    assert took >= 1.6
    r = swingctl("stage", "grasp", "--recipe", str(recipe), "--object", OBJECT, "--no-record",
                 cwd=cwd)  # fmt: skip
    assert r.returncode == 0, r.stderr + bus_state(emu)
    assert not any(s.time_profile for s in emu.servos.values())


def test_a_park_that_cannot_arrive_holds_every_joint_and_names_it(emulator, tmp_path):
    """Item 2: the elbow is blocked on its way down (the object, a cable, a hand). Every joint
    stays powered, holding where it is, and the line names the elbow; nothing lost torque. A
    sleep pose outside the calibration, and a limp elbow, are refused the same way: held."""
    emulator.hold_at(RAISED)
    emulator.block(3, 2850)  # the elbow folds toward 3058; something stops it at 2850
    r = hw_park(emulator, tmp_path)
    timeline(emulator, "hw park, elbow blocked")
    line = one_error_line(r)
    assert "elbow (ID 3)" in line and "stuck" in line and "holds where it is" in line
    assert not [e for e in emulator.events if e[2] == "torque off"]
    holding(emulator, [1, 2, 3, 4, 5])

    emulator.block(3, None)
    cal = Calibration()
    narrow = replace(cal.joint("elbow"), max_rad=1.2)
    path = tmp_path / "narrow.json"
    replace(cal, joints={**cal.joints, "elbow": narrow}).save(path)
    line = one_error_line(hw_park(emulator, tmp_path, "--calibration", str(path)))
    assert "sleep pose's elbow (88.8 deg) is outside its calibrated limits" in line
    emulator.servos[4].poke(ct.DRIVE_MODE, 0)  # a replaced wrist: it would park mirrored
    line = one_error_line(hw_park(emulator, tmp_path))
    assert "ID 4 (wrist_angle) has Drive Mode 0" in line
    emulator.servos[4].poke(ct.DRIVE_MODE, ct.DRIVE_REVERSE)
    emulator.silence([3])  # the elbow's cable: the shoulder cannot fold a limp forearm
    line = one_error_line(hw_park(emulator, tmp_path))
    assert "with elbow (ID 3) limp (no answer)" in line and "holds where it is" in line
    assert not [e for e in emulator.events if e[2] == "torque off"]
    holding(emulator, [1, 2, 4, 5])


def test_a_fault_on_wrist_rotate_mid_swing_parks_the_other_joints(rig):
    """Item 3: wrist_rotate overloads mid-swing; its firmware drops its torque. The others
    can still fold the arm: shoulder, elbow and wrist_angle reach the sleep pose before their
    torque goes off."""
    recipe, emu, cwd = rig
    start = goal_writes(emu)
    proc = popen_swingctl(*SWING[:2], "--recipe", str(recipe), *SWING[2:], cwd=cwd)
    deadline = time.monotonic() + 90
    while goal_writes(emu) < start + 150 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    emu.after_seconds(0.1, lambda: emu.set_hardware_error(5, 1 << 5))  # mid-swing
    _, stderr = proc.communicate(timeout=90)
    timeline(emu, "fault on wrist_rotate mid-swing")
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2 and len(lines) == 1, stderr + bus_state(emu)
    assert "torque off on wrist_rotate (ID 5) alone (overload error)" in lines[0]
    assert "parked at the sleep pose, then torque off" in lines[0]
    assert_parked(emu)
    fault = max(t for t, i, what, _ in emu.events if i == 5 and what == "torque off")
    for i in (2, 3, 4):
        off = max(t for t, j, what, _ in emu.events if j == i and what == "torque off")
        assert off > fault + 0.2, (i, off - fault)  # after the fold, not with the fault


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_mid_swing_park_the_arm(rig, sig):
    """Item 4: a `kill`, a closed terminal or a service manager parks the arm as Ctrl-C does;
    a second signal while it folds is held back. Exit code 128 + the signal."""
    recipe, emu, cwd = rig
    proc = popen_swingctl(*SWING[:2], "--recipe", str(recipe), *SWING[2:], cwd=cwd)
    start = goal_writes(emu)
    deadline = time.monotonic() + 90
    while goal_writes(emu) < start + 150 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert proc.poll() is None, proc.communicate(timeout=30)
    proc.send_signal(sig)
    time.sleep(0.3)
    if proc.poll() is None:
        proc.send_signal(sig)  # the second one: held back until the arm is down
    _, stderr = proc.communicate(timeout=60)
    timeline(emu, f"{signal.Signals(sig).name} mid-swing")
    assert proc.returncode == 128 + sig, stderr + bus_state(emu)
    assert f"stopped by {signal.Signals(sig).name}" in stderr and "Traceback" not in stderr
    assert all(v == 0 for v in emu.torque_enabled().values())
    assert_parked(emu)


def test_hw_calibrate_on_an_arm_left_up_parks_it_before_any_torque_goes_off(tmp_path):
    """Item 5: calibration turns torque off so the operator can move the joints by hand; on
    an arm left powered and up, it folds the arm first, so torque goes off only at the sleep
    pose."""
    with ServoBusEmulator(rx150_servos()) as emu:
        emu.hold_at(RAISED)
        out = tmp_path / "cal.json"
        r = swingctl("hw", "calibrate", "--port", emu.port, *BUS, "--out", str(out),
                     cwd=tmp_path, stdin="")  # fmt: skip
        timeline(emu, "hw calibrate on a raised arm")
        assert r.stdout.startswith("1/4 Parked at the sleep pose"), r.stdout + r.stderr
        assert "no answer on stdin" in r.stderr and not out.exists()
        sleep = sleep_ticks()
        for _, i, what, tick in emu.events:
            if what == "torque off" and i in RAISED:
                assert abs(tick - sleep[i]) <= emu.servos[i].sag_ticks + 3, (i, tick)


def test_the_stock_gripper_is_capped_and_lets_go_of_its_pwm(tmp_path, gelsight_data):
    """Item 6: the stock XL430 gripper grips at most with Interbotix's 350 of 885 (what it
    holds for seconds without an overload error), and its Goal PWM is 0 when the run ends:
    nothing pushes once the arm is parked. A recipe asking for more is refused."""
    with ServoBusEmulator(rx150_servos(servos="stock")) as emu:
        recipe, emu, cwd = lab(tmp_path, emu, gelsight_data, servos="stock")
        r = swingctl(*SWING[:2], "--recipe", str(recipe), *SWING[2:], "--json", cwd=cwd)
        assert r.returncode == 0, r.stderr + bus_state(emu)
        assert json.loads(r.stdout)["outcome"] == "ok"
        assert emu.servos[6].peek(ct.PWM_LIMIT) <= 350
        assert emu.servos[6].peek(ct.GOAL_PWM) == 0
        assert all(v == 0 for v in emu.torque_enabled().values())

        greedy = _with(recipe, "greedy.toml", lambda d: d["hardware"].update(gripper_pwm_limit=0.5))
        line = one_error_line(swingctl("stage", "grasp", "--recipe", str(greedy), cwd=cwd))
        assert "gripper_pwm_limit" in line


def test_connect_corrects_or_refuses_what_the_servo_would_really_do(rig):
    """Item 7: Homing Offset, Shutdown, Temperature Limit and Drive Mode bit 3 read at connect:
    corrected on an arm at rest, refused with the register named on a held one; a stale Bus
    Watchdog cleared; a winding that warms toward its Temperature Limit mid-swing stops the
    run and parks the arm before the firmware would shut the servo down."""
    recipe, emu, cwd = rig
    s = emu.servos
    s[2].poke(ct.SHUTDOWN, ct.FACTORY_SHUTDOWN | 0x01)  # input voltage: a dip would drop it
    s[3].poke(ct.HOMING_OFFSET, 100)
    s[4].poke(ct.DRIVE_MODE, s[4].peek(ct.DRIVE_MODE) | ct.DRIVE_TORQUE_ON_BY_GOAL)
    s[5].poke(ct.TEMPERATURE_LIMIT, 95)
    s[1].poke(ct.BUS_WATCHDOG, 50)
    emu.hold_at({3: 2048})  # the elbow holds: its EEPROM cannot be written
    line = one_error_line(swingctl("stage", "grasp", "--recipe", str(recipe), cwd=cwd))
    assert re.search(r"ID 3 \(elbow\): [^;]*Homing Offset 100 -> 0", line), line
    assert "ID 2" not in line
    emu.servos[3].table[ct.TORQUE_ENABLE.address] = 0  # an arm at rest
    grasp = ["stage", "grasp", "--recipe", str(recipe), "--object", OBJECT, "--no-record"]
    r = swingctl(*grasp, cwd=cwd)
    assert r.returncode == 0, r.stderr + bus_state(emu)
    assert s[2].peek(ct.SHUTDOWN) == ct.FACTORY_SHUTDOWN and s[3].peek(ct.HOMING_OFFSET) == 0
    assert not s[4].peek(ct.DRIVE_MODE) & ct.DRIVE_TORQUE_ON_BY_GOAL
    assert s[5].peek(ct.TEMPERATURE_LIMIT) == 80 and s[1].peek(ct.BUS_WATCHDOG) == 0

    s[2].temperature_c = 70.0
    s[2].heating_c_per_s = 2.0  # a stalled shoulder: 72 deg C (80 less the margin) in 1 s
    proc = popen_swingctl(*SWING[:2], "--recipe", str(recipe), *SWING[2:], cwd=cwd)
    _, stderr = proc.communicate(timeout=90)
    timeline(emu, "a warming shoulder")
    assert proc.returncode == 2, stderr + bus_state(emu)
    assert "servo ID 2 (shoulder) at 7" in stderr and "overheating shutdown" in stderr
    assert "parked at the sleep pose" in stderr
    assert s[2].peek(ct.HARDWARE_ERROR_STATUS) == 0  # the firmware never had to step in
    assert_parked(emu)


def test_the_stock_gripper_holds_the_width_it_is_given():
    """Item 6, the width: the swing loosens the grip to a chosen width and holds it there. The
    PWM gripper's Goal PWM is proportional to its width error (capped by the force's PWM), so
    it settles on the width instead of stopping anywhere in a 15-tick deadband (6-17 ticks off
    on average that way: benchmarks/gripper_hold.py)."""
    error = stock_gripper_held_error()
    print(f"held width error: mean {error.mean():.1f}, max {error.max():.1f} ticks")
    assert error.max() <= 3, error


def test_torque_off_needs_yes_and_reboot_clears_only_a_servo_without_torque(emulator, tmp_path):
    """(c) torque off only when the operator asks knowingly; a reboot clears a hardware error,
    refused on a faulted servo that still holds torque (a reboot drops it)."""
    emulator.hold_at(RAISED)
    line = one_error_line(swingctl("hw", "torque-off", "--port", emulator.port, *BUS, cwd=tmp_path))
    assert "--yes" in line and "hw park" in line
    assert [emulator.torque_enabled()[i] for i in RAISED] == [1, 1, 1]

    emulator.set_hardware_error(5, 1 << 5)  # overload: in Shutdown, so its torque is off
    emulator.set_hardware_error(2, 1 << 0)  # input voltage: not in Shutdown, still holding
    reboot = ["hw", "reboot", "--port", emulator.port, *BUS, "--json"]
    line = one_error_line(swingctl(*reboot, cwd=tmp_path))
    assert "ID 2 (shoulder): input voltage error still holds torque" in line
    assert emulator.servos[5].peek(ct.HARDWARE_ERROR_STATUS)  # nothing was rebooted
    emulator.servos[2].poke(ct.HARDWARE_ERROR_STATUS, 0)

    r = swingctl(*reboot, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["rebooted"] == ["wrist_rotate"]
    assert emulator.servos[5].peek(ct.HARDWARE_ERROR_STATUS) == 0
    r = swingctl("hw", "torque-off", "--port", emulator.port, *BUS, "--yes", cwd=tmp_path)
    assert r.returncode == 0 and "torque off on every servo" in r.stdout, r.stderr
    assert all(v == 0 for v in emulator.torque_enabled().values())
