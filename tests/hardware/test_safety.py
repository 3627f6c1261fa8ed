"""Issue 26 on the backend and the bus: what a real RX150 does that a kind emulator hid.

Each test runs the real dynamixel-sdk against the emulator as unkind as the arm: gravity
sag, Return Delay Time as a real delay, position limits ignored in mode 5, profiles, the
alert bit, a camera whose read blocks at its frame rate.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np
import pytest

from backends.base import BackendError, Trajectory
from backends.hardware import control_table as ct
from backends.hardware.angle import draw_tags
from backends.hardware.backend import SLEEP_POSE, HardwareBackend
from backends.hardware.bus import BusError
from backends.hardware.calibration import JOINT_IDS, Calibration
from backends.hardware.emulator import ServoBusEmulator
from backends.hardware.gelsight import CameraError, CameraSettings, LatestFrame
from backends.hardware.motion import LimitError
from tests.hardware.support import open_bus
from tests.hardware.test_backend import FORCE, OBJ, OBSTACLE_M, WIDTH, config, tilt
from tests.hardware.test_backend import swing as tactile_swing

SLEEP = {JOINT_IDS[n]: Calibration().joint(n).to_tick(q) for n, q in SLEEP_POSE.items()}


def swing() -> Trajectory:
    """The test swing without its tactile frame (no GelSight here)."""
    t = tactile_swing()
    return Trajectory(t.rate_hz, t.wrist_z, t.wrist_angle, t.gripper_width, t.gripper_force)


def parked(emu: ServoBusEmulator) -> bool:
    """Every arm joint's torque went off at the sleep pose (but for its sag)."""
    offs = emu.torque_off_positions()
    return all(
        i in offs and abs(offs[i] - t) <= emu.servos[i].sag_ticks + 3 for i, t in SLEEP.items()
    )


@pytest.fixture
def backend(emulator):
    emulator.servos[6].obstacle_tick = Calibration().gripper.width_to_tick(OBSTACLE_M)
    rig = HardwareBackend(config(emulator))
    rig.connect()
    yield rig, emulator
    rig.close()


def test_goals_continue_from_the_last_goal_so_a_sagging_arm_does_not_creep(backend):
    """A P-controlled shoulder sits a few ticks past its goal under gravity; a move that
    started from the present position would take that sag as its goal, every time."""
    rig, emu = backend
    rig.prepare(OBJ, 0)
    home = emu.servos[2].peek(ct.GOAL_POSITION)
    time.sleep(0.3)
    emu.servos[2].update()
    assert abs(emu.servos[2].position - home) >= 5  # at rest, the emulated gravity's sag
    for _ in range(3):
        rig.grasp(WIDTH, FORCE)
        rig.release()
    assert emu.servos[2].peek(ct.GOAL_POSITION) == home  # not home + 3 sags
    assert emu.servos[3].peek(ct.GOAL_POSITION) == rig._goal[3]


def test_a_software_fault_parks_the_arm_before_torque_off(backend):
    rig, emu = backend
    rig.prepare(OBJ, 0)

    def jammed(*_a: object) -> None:
        raise TimeoutError("the recycle box timed out")

    traj = tilt()
    rig.gelsight = type("Cam", (), {"read": jammed, "close": lambda self: None})()
    with pytest.raises(BackendError, match=r"recycle box timed out.*parked at the sleep pose"):
        rig.execute(traj)
    assert all(v == 0 for v in emu.torque_enabled().values())
    assert parked(emu)


def test_one_garbled_reply_during_the_stop_still_parks(backend):
    """The safe stop asks every servo whether it is there: one reply lost to noise (a broken
    CRC) is retried, not taken as a gone servo that would turn torque off at once."""
    rig, emu = backend
    rig.prepare(OBJ, 0)

    def jammed(*_a: object) -> None:
        emu.corrupt_next(1)  # the stop's first ping answers with a broken CRC
        raise TimeoutError("the recycle box timed out")

    rig.gelsight = type("Cam", (), {"read": jammed, "close": lambda self: None})()
    with pytest.raises(BackendError, match=r"recycle box timed out.*parked at the sleep pose"):
        rig.execute(tilt())
    assert all(v == 0 for v in emu.torque_enabled().values())
    assert parked(emu)


def test_a_faulted_elbow_loses_torque_alone_and_the_other_joints_hold(backend):
    """The elbow carries the forearm: with it limp a park would swing the arm down, so the
    healthy joints hold where they are (goal := present), powered, and the line says what to do."""
    rig, emu = backend
    rig.prepare(OBJ, 0)
    rig.grasp(WIDTH, FORCE)
    emu.after_packets(60, lambda: emu.set_hardware_error(3, 1 << 5))
    with pytest.raises(BackendError, match=r"ID 3 \(elbow\).*overload.*holds where it is"):
        rig.execute(swing())
    assert emu.torque_enabled() == {1: 1, 2: 1, 3: 0, 4: 1, 5: 1, 6: 1}
    assert not parked(emu)
    time.sleep(0.2)
    for i in (1, 2, 4, 5):  # holding: nothing moves, nothing pushes toward an old goal
        servo = emu.servos[i]
        servo.update()
        assert abs(servo.position - servo.peek(ct.GOAL_POSITION)) <= servo.sag_ticks + 2


def test_a_blocked_joint_drawing_current_stops_the_trajectory_and_parks(backend):
    rig, emu = backend
    rig.prepare(OBJ, 0)
    rig.grasp(WIDTH, FORCE)

    def blocked() -> None:
        emu.servos[3].extra_current = 700  # 1.9 A: the elbow pushes on the table

    def freed() -> None:
        emu.servos[3].extra_current = 0  # the park backs away from it

    emu.after_packets(60, blocked)
    emu.after_packets(120, freed)
    with pytest.raises(BackendError, match=r"ID 3 \(elbow\) draws .* pushing against something"):
        rig.execute(swing())
    assert parked(emu)


def test_a_joint_that_stops_following_without_a_fault_is_named_and_parked(backend):
    """No hardware error, no current over its limit: the wrist just falls behind (its Profile
    Velocity dropped to a crawl mid-swing). The following-error guard names it and parks."""
    rig, emu = backend
    rig.prepare(OBJ, 0)
    rig.grasp(WIDTH, FORCE)
    emu.after_packets(40, lambda: emu.servos[4].poke(ct.PROFILE_VELOCITY, 1))  # 0.024 rad/s
    with pytest.raises(
        BackendError,
        match=r"stopped following .* \(servo ID 4 \(wrist_angle\) \d+ ticks behind\).*parked",
    ):
        rig.execute(swing())
    assert parked(emu)  # the park writes its own profile, so the crawling wrist folds too


def test_closed_loop_widths_past_the_gripper_range_are_refused_in_mode_5(emulator):
    """Mode 5 ignores Min/Max Position Limit: the emulator takes any goal, so only the
    software check stops a re-tightening width past the fingers' travel."""
    from backends.base import Feedback, SensorSpec

    class Wild(Feedback):  # a controller that asks for 90 mm at once
        sensor = SensorSpec("camera", 30.0, 0.0, 0.0)

        def observe(self, k: int, now: float, readings: list) -> np.ndarray | None:
            return np.full(5, 0.090) if k == 10 else None

    frames = lambda: cv2.cvtColor(  # noqa: E731
        draw_tags([(0, 160, 60, 0.1), (1, 160, 160, 0.1)], (240, 320), 60), cv2.COLOR_GRAY2BGR
    )
    emulator.servos[6].obstacle_tick = Calibration().gripper.width_to_tick(OBSTACLE_M)
    rig = HardwareBackend(config(emulator), angle_frames=frames)
    with rig:
        rig.prepare(OBJ, 0)
        rig.grasp(WIDTH, FORCE)
        assert emulator.servos[6].mode == ct.MODE_CURRENT_BASED_POSITION
        traj = swing()
        with pytest.raises(BackendError, match=r"re-tightening: gripper width 90.0 mm"):
            rig.execute(traj, Wild())
    open_tick = Calibration().gripper.open_tick
    assert emulator.servos[6].max_seen <= open_tick + 1
    assert parked(emulator)


def test_an_acceleration_over_the_limit_is_refused_before_anything_moves(backend):
    rig, emu = backend
    rig.prepare(OBJ, 0)
    before = emu.sync_writes[116]
    # from rest to 2 rad/s within one 2 ms sample: 1000 rad/s^2, at a speed that is allowed
    a = np.concatenate([np.zeros(5), 2.0 * np.arange(1, 101) / 500.0])
    n = len(a)
    jerk = Trajectory(500.0, np.zeros(n), a, np.full(n, WIDTH), np.full(n, FORCE))
    with pytest.raises(LimitError, match=r"accelerate at .* rad/s\^2"):
        rig.execute(jerk)
    assert emu.sync_writes[116] == before
    assert all(v == 1 for v in emu.torque_enabled().values())  # refused, not failed


def test_return_delay_time_delays_every_reply(emulator):
    """The factory's 500 us per servo, before each status packet: a 6-servo sync read takes
    at least 3 ms (a lower bound: a busy host only makes it longer)."""
    bus = open_bus(emulator)
    bus.identify()
    assert set(bus.return_delay_us.values()) == {500.0}
    t = time.perf_counter()
    for _ in range(10):
        bus.sync_read([ct.PRESENT_POSITION], JOINT_IDS.values())
    assert (time.perf_counter() - t) / 10 >= 6 * 0.0005
    bus.close(torque_off=False)


def test_a_16_ms_latency_timer_is_refused_at_connect_not_only_warned_about(emulator):
    rig = HardwareBackend(config(emulator, latency_ms=16.0))
    with pytest.raises(BackendError, match=r"100 Hz is impossible .* latency timer is 16 ms"):
        rig.connect()
    assert emulator.sync_writes[116] == 0
    assert all(v == 0 for v in emulator.torque_enabled().values())


def test_the_alert_bit_and_the_silent_servo_are_named(emulator):
    bus = open_bus(emulator)
    emulator.set_hardware_error(5, 1 << 2)
    bus.sync_read([ct.PRESENT_POSITION], JOINT_IDS.values())
    assert bus.alerts == {5}  # the status's bit 7, which the SDK's group read drops
    emulator.silence([4])
    with pytest.raises(BusError) as info:
        bus.sync_read([ct.PRESENT_POSITION], JOINT_IDS.values())
    line = str(info.value)
    assert "ID 4 (wrist_angle)" in line and "ID 5" not in line and "ID 6" not in line
    bus.close(torque_off=False)


def _paced_video(path, fps: int = 30, frames: int = 30) -> str:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), fps, (320, 240))
    image = draw_tags([(0, 160, 60, 0.1), (1, 160, 160, 0.4)], (240, 320), tag_px=60)
    for _ in range(frames):
        writer.write(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))
    writer.release()
    return f"paced:{path}"


def test_a_camera_whose_read_blocks_never_stalls_the_loop(emulator, tmp_path):
    """A 30 fps camera's read waits ~33 ms for its next frame; read at every other sample of
    a 100 Hz loop it would stretch a 1.7 s trajectory past 3 s. Read in its own thread, the
    loop takes the latest frame."""
    source = _paced_video(tmp_path / "angle.avi")
    rig = HardwareBackend(config(emulator, angle_camera=source))
    with rig:
        rig.prepare(OBJ, 0)
        traj = tilt()
        n = traj.n_samples
        every = Trajectory(
            traj.rate_hz, traj.wrist_z, traj.wrist_angle, np.full(n, 0.074), np.full(n, FORCE)
        )
        rig.gelsight = None
        rig.execute(every, None)  # the angle at the end
        camera = rig._angle_camera
        assert camera is not None
        grabbed = camera.frames_read
        t = time.perf_counter()
        for _ in range(50):
            rig._angle_frames()  # as the closed loop does, at every other sample
            time.sleep(0.002)
        took = time.perf_counter() - t
        grabbed = camera.frames_read - grabbed
    assert took < 1.0  # blocking: 50 x 33 ms = 1.7 s
    assert grabbed < 50  # the loop took the latest frame, again where none was new


def test_a_camera_is_refused_if_it_does_not_give_the_recipe_settings(tmp_path):
    """V4L2 gives the nearest mode it has: the size, FPS and FOURCC are read back."""
    source = _paced_video(tmp_path / "g.avi")
    with pytest.raises(CameraError, match=r"gives 320x240 at 30 fps MJPG; the recipe asks 640"):
        LatestFrame.open(source, CameraSettings(width=640, height=480, fps=30.0))
    camera = LatestFrame.open(source, CameraSettings(width=320, height=240, fps=30.0))
    assert camera.read().shape == (240, 320, 3)
    camera.close()
    assert math.isfinite(camera.frames_read)


# -- the emulator is as unkind as the servo (each of these was kinder before issue 26) --


def test_the_emulated_servo_honours_its_profile(emulator):
    """Profile Velocity caps a goal jump's speed: a late sample's catch-up is not at full
    speed. An upper bound on the distance covered in the time that really passed."""
    bus = open_bus(emulator)
    units = ct.velocity_units(0.5)
    bus.write(1, ct.PROFILE_VELOCITY, units)
    bus.write(1, ct.PROFILE_ACCELERATION, ct.accel_units(50.0))
    bus.write(1, ct.TORQUE_ENABLE, 1)
    t = time.monotonic()
    bus.write(1, ct.GOAL_POSITION, 3000)
    time.sleep(0.2)
    moved = ct.to_signed(bus.read(1, ct.PRESENT_POSITION), 4) - 2048
    elapsed = time.monotonic() - t
    top = ct.units_to_rad_s(units) / ct.RAD_PER_TICK
    assert 0 < moved <= top * elapsed + 2  # no profile: 3000 ticks/s, 600 ticks in 0.2 s
    bus.close()


def test_the_emulated_servo_reads_mirrored_under_the_other_drive_mode(emulator):
    bus = open_bus(emulator)
    emulator.servos[1].position = 2248.0
    bus.write(1, ct.DRIVE_MODE, ct.DRIVE_REVERSE)
    assert ct.to_signed(bus.read(1, ct.PRESENT_POSITION), 4) == 4096 - 2248
    bus.close(torque_off=False)


def test_position_limits_hold_in_mode_3_only(emulator):
    bus = open_bus(emulator)
    for dxl_id, mode in ((1, ct.MODE_POSITION), (6, ct.MODE_CURRENT_BASED_POSITION)):
        bus.write(dxl_id, ct.OPERATING_MODE, mode)
        bus.write(dxl_id, ct.MAX_POSITION_LIMIT, 2600)
        bus.write(dxl_id, ct.TORQUE_ENABLE, 1)
    with pytest.raises(BusError, match="limit"):
        bus.write(1, ct.GOAL_POSITION, 3500)
    bus.write(6, ct.GOAL_POSITION, 3500)  # mode 5: taken, past the limit (e-Manual)
    time.sleep(0.5)
    assert ct.to_signed(bus.read(6, ct.PRESENT_POSITION), 4) > 2600
    bus.close()


def test_an_xl430_has_no_current_registers_and_no_mode_5():
    from backends.hardware.emulator import rx150_servos

    with ServoBusEmulator(rx150_servos(servos="stock")) as emu:
        bus = open_bus(emu)
        assert bus.ping(6) == ct.XL430_W250
        with pytest.raises(BusError, match="refused"):
            bus.read(6, ct.CURRENT_LIMIT)
        with pytest.raises(BusError, match="refused"):
            bus.write(6, ct.GOAL_CURRENT, 100)
        with pytest.raises(BusError, match="refused"):
            bus.write(6, ct.OPERATING_MODE, ct.MODE_CURRENT_BASED_POSITION)
        bus.write(6, ct.OPERATING_MODE, ct.MODE_PWM)
        assert bus.read(3, ct.CURRENT_LIMIT) == 1193  # the XM430 elbow has one
        bus.close(torque_off=False)
