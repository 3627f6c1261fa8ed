"""HardwareBackend end to end on the emulator: tilt, shake and swing, and the safety paths."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from backends.base import FIELD_COLS, FIELD_ROWS, BackendError, ObjectSpec, Trajectory
from backends.hardware import control_table as ct
from backends.hardware.backend import SLEEP_POSE, HardwareBackend, HardwareConfig
from backends.hardware.calibration import JOINT_IDS, Calibration
from backends.hardware.emulator import ServoBusEmulator, rx150_servos
from backends.hardware.motion import LimitError
from tests.hardware.support import LATENCY_MS, RETRIES

OBJ = ObjectSpec("foam-d2", "foam", 0.6, 0.0073, 0.10, 0.025, 0.09, 0.0003)
WIDTH, FORCE = 0.035, 8.0
OBSTACLE_M = 0.040  # the handle stops the fingers here


def config(emu: ServoBusEmulator, **kw) -> HardwareConfig:
    # headroom over the tilt's 3.4 rad/s wrist, for a late sample's catch-up
    base = dict(
        port=emu.port,
        latency_ms=LATENCY_MS,
        retries=RETRIES,
        move_speed_rad_s=3.0,
        settle_s=0.05,
        max_joint_speed_rad_s=4.4,
        park_speed_rad_s=2.0,  # the default 0.5 rad/s takes 4 s to fold the arm
        park_accel_rad_s2=20.0,
    )
    base.update(kw)
    return HardwareConfig(**base)


def smooth(a: float, b: float, n: int) -> np.ndarray:
    return a + (b - a) * (1 - np.cos(np.linspace(0, np.pi, n))) / 2


def tilt() -> Trajectory:
    """0 -> 20 deg, hold, -> 45 deg, hold, back: the paper's two tilt poses (50 Hz)."""
    a = np.concatenate(
        [smooth(0, 20, 25), np.full(10, 20), smooth(20, 45, 25), np.full(10, 45), smooth(45, 0, 30)]
    )
    n = len(a)
    return Trajectory(
        50.0,
        np.zeros(n),
        np.radians(a),
        np.full(n, WIDTH),
        np.full(n, FORCE),
        tactile_at=np.array([34, 69]),
    )


def shake() -> Trajectory:
    """Loosened grip, wrist up and down 1 cm at 4 Hz for 1 s (100 Hz)."""
    t = np.arange(100) / 100
    z = 0.01 * np.sin(2 * np.pi * 4 * t) * np.minimum(1, 5 * t)
    n = len(t)
    return Trajectory(
        100.0, z, np.zeros(n), np.full(n, WIDTH), np.full(n, 3.0), tactile_at=np.arange(9, 100, 10)
    )


def swing(width_open: float = 0.045) -> Trajectory:
    """Momentum (up and rotating), impulse (down and back) while opening, re-tighten.

    Its wrist peaks at 2.2 rad/s, half the profile's cap. At twice that (4.1 rad/s, near the
    cap) a servo cannot make up lost time: a host stall of some 40 ms left it 126 ticks behind
    in CI, past the following-error guard's 0.15 rad (a real arm would stop too)."""
    z = np.concatenate([smooth(0, 0.015, 50), smooth(0.015, -0.01, 40), np.full(30, -0.01)])
    a = np.concatenate([smooth(0, 15, 50), smooth(15, -5, 40), np.full(30, -5)])
    w = np.concatenate([np.full(50, WIDTH), np.full(40, width_open), np.full(30, WIDTH)])
    n = len(z)
    return Trajectory(100.0, z, np.radians(a), w, np.full(n, FORCE), tactile_at=np.array([119]))


def assert_follows(
    measured: np.ndarray, goal: np.ndarray, tol: float, time_s: np.ndarray, rate_hz: float
) -> None:
    """Measured at sample k lies between the goals sent in the 4 periods before it (in the
    time the loop really took: after a stall on a loaded host the late samples go out back
    to back, and the servo is still on its way from an earlier one; with 3 periods, CI under
    two CPU hogs measured 0.08 mm outside)."""
    worst = -np.inf
    for k in range(len(goal)):
        first = int(np.searchsorted(time_s, time_s[k] - 4.0 / rate_hz, side="right")) - 1
        window = goal[max(0, min(first, k - 4)) : k + 1]
        worst = max(worst, window.min() - tol - measured[k], measured[k] - window.max() - tol)
    assert worst <= 0, f"measured leaves the goals by {worst:.5f}"


@pytest.fixture
def rig(emulator, gelsight_data):
    emulator.servos[6].obstacle_tick = Calibration().gripper.width_to_tick(OBSTACLE_M)
    backend = HardwareBackend(config(emulator, camera=str(gelsight_data / "mini_example.avi")))
    backend.connect()
    yield backend, emulator
    backend.close()


def goal_writes(emu: ServoBusEmulator) -> int:
    return emu.sync_writes[116]  # Goal Position


def test_configuration_modes_limits_and_torque(rig):
    backend, emu = rig
    s = emu.servos
    assert [s[i].mode for i in range(1, 7)] == [3, 3, 3, 3, 3, 5]
    assert s[6].peek(ct.CURRENT_LIMIT) == Calibration().gripper.current_limit_units
    # the servo's own position limits come from the RX150 spec (shoulder -106/+100 deg)
    lo, hi = s[2].peek(ct.MIN_POSITION_LIMIT), s[2].peek(ct.MAX_POSITION_LIMIT)
    assert (lo, hi) == (
        2048 - round(math.radians(106) / ct.RAD_PER_TICK),
        2048 + round(math.radians(100) / ct.RAD_PER_TICK),
    )
    assert all(v == 1 for v in emu.torque_enabled().values())


def test_grasp_tilt_shake_swing_follow_the_commands(rig):
    backend, emu = rig
    for servo in emu.servos.values():
        servo.sag_ticks = 0.0  # tracked to a tick here; the sag has its own test
    backend.prepare(OBJ, seed=0)
    held = backend.grasp(WIDTH, FORCE)
    assert held.in_hand and held.gripper_width[-1] == pytest.approx(OBSTACLE_M, abs=3e-4)
    # pressing on the handle: the gripper draws the goal current that stands for the force
    want = Calibration().gripper.force_to_current_units(FORCE)
    assert ct.to_signed(emu.servos[6].peek(ct.PRESENT_CURRENT), 2) == -want
    for name, traj in (("tilt", tilt()), ("shake", shake()), ("swing", swing())):
        r = backend.execute(traj)
        n = traj.n_samples
        assert len(r.time_s) == len(r.wrist_z) == len(r.wrist_angle) == n
        # the loop never runs a sample before its time; the stats describe time_s
        assert np.all(r.time_s >= np.arange(n) / traj.rate_hz - 1e-9)
        assert r.timing.samples == n
        assert r.timing.period_mean_s == pytest.approx(np.diff(r.time_s).mean())
        # in motion, measured (read just after goal k is sent) lies between the goals
        # k-4..k (k-2..k on an idle host; a busy one reads a period or two late), give or take a
        # tick per joint and what a late read catches of joints in transit; a wrong sign,
        # offset or IK would be off by centimetres and tens of degrees
        assert_follows(r.wrist_z, traj.wrist_z, 0.006, r.time_s, traj.rate_hz)
        assert_follows(r.wrist_angle, traj.wrist_angle, math.radians(4.0), r.time_s, traj.rate_hz)
        # at rest the arm is where it was told to be, to about a tick of each joint
        rest = [
            k
            for k in range(2, n)
            if np.ptp(traj.wrist_angle[k - 2 : k + 1]) == 0
            and np.ptp(traj.wrist_z[k - 2 : k + 1]) == 0
        ]
        assert len(rest) >= (0 if name == "shake" else 10)
        if rest:
            assert np.abs(r.wrist_z[rest] - traj.wrist_z[rest]).max() < 0.001
            assert np.degrees(np.abs(r.wrist_angle[rest] - traj.wrist_angle[rest])).max() < 0.3
        assert len(r.tactile) == len(traj.tactile_at)
        assert all(t.field.shape == (FIELD_ROWS, FIELD_COLS, 2) for t in r.tactile)
        assert r.in_hand
    # during the impulse the gripper opened past the handle, then re-tightened on it
    assert r.gripper_width[70] > OBSTACLE_M + 0.003
    assert r.gripper_width[-1] == pytest.approx(OBSTACLE_M, abs=3e-4)
    assert backend.reset() is True


def test_grasp_on_nothing_is_not_in_hand(emulator):
    backend = HardwareBackend(config(emulator))
    try:
        backend.prepare(OBJ, 0)
        r = backend.grasp(0.030, 5.0)
        assert not r.in_hand and not backend.object_in_hand()
    finally:
        backend.close()


def test_out_of_limit_command_is_refused_before_anything_moves(rig):
    backend, emu = rig
    backend.prepare(OBJ, 0)
    before = goal_writes(emu)
    too_far = Trajectory(
        10.0, np.zeros(3), np.radians([0.0, 80.0, 150.0]), np.full(3, WIDTH), np.full(3, FORCE)
    )
    with pytest.raises(LimitError, match="nothing was sent"):
        backend.execute(too_far)
    with pytest.raises(LimitError, match="gripper force 30.0 N"):
        backend.grasp(WIDTH, 30.0)
    assert goal_writes(emu) == before
    # refused, not failed: the rig stays powered and usable
    assert all(v == 1 for v in emu.torque_enabled().values())
    assert backend.grasp(WIDTH, FORCE).in_hand


def test_a_faulted_wrist_rotate_loses_torque_alone_and_the_rest_park(rig):
    """Only the faulted servo has lost torque (its firmware dropped it): the others can still
    fold the arm, so they park, and their torque goes off at the sleep pose."""
    backend, emu = rig
    backend.prepare(OBJ, 0)
    backend.grasp(WIDTH, FORCE)
    emu.after_packets(80, lambda: emu.set_hardware_error(5, 1 << 5))
    with pytest.raises(
        BackendError,
        match=r"servo ID 5 \(wrist_rotate\) .* overload error .*torque off on wrist_rotate "
        r"\(ID 5\) alone \(overload error\); parked at the sleep pose, then torque off",
    ):
        backend.execute(swing())
    assert all(v == 0 for v in emu.torque_enabled().values())
    off = emu.torque_off_positions()
    for name in ("shoulder", "elbow", "wrist_angle"):
        i = JOINT_IDS[name]
        sleep = Calibration().joint(name).to_tick(SLEEP_POSE[name])
        assert abs(off[i] - sleep) <= emu.servos[i].sag_ticks + 3, (name, off[i], sleep)
    with pytest.raises(BackendError, match="closed"):
        backend.read_tactile()


def test_daisy_chain_cut_mid_trajectory_parks_what_still_answers(rig):
    backend, emu = rig
    backend.prepare(OBJ, 0)
    emu.after_packets(80, lambda: emu.silence([4, 5, 6]))
    with pytest.raises(
        BackendError,
        match=r"ID 4 \(wrist_angle\), ID 5 .*no answer.*torque off on wrist_angle \(ID 4\), "
        r"wrist_rotate \(ID 5\), gripper \(ID 6\) alone \(no answer\); parked",
    ):
        backend.execute(tilt())
    torque = emu.torque_enabled()
    assert [torque[i] for i in (1, 2, 3)] == [0, 0, 0]
    off = emu.torque_off_positions()
    for name in ("shoulder", "elbow"):
        i = JOINT_IDS[name]
        sleep = Calibration().joint(name).to_tick(SLEEP_POSE[name])
        assert abs(off[i] - sleep) <= emu.servos[i].sag_ticks + 3


def test_unplugged_adapter_mid_trajectory_is_a_backend_error(rig):
    backend, emu = rig
    backend.prepare(OBJ, 0)
    emu.after_packets(80, emu.unplug)
    with pytest.raises(BackendError, match=rf"{emu.port}"):
        backend.execute(tilt())


def test_ctrl_c_mid_trajectory_parks_the_arm_then_turns_torque_off(rig):
    backend, emu = rig
    backend.prepare(OBJ, 0)

    def interrupted(*_a, **_k):
        raise KeyboardInterrupt

    backend.gelsight.read = interrupted  # Ctrl-C lands while a tactile frame is read
    with pytest.raises(KeyboardInterrupt):
        backend.execute(tilt())
    assert all(v == 0 for v in emu.torque_enabled().values())
    assert backend.last_stop == "parked at the sleep pose, then torque off"


def test_close_goes_to_the_sleep_pose_then_torque_off(emulator):
    backend = HardwareBackend(config(emulator))
    backend.connect()
    backend.close()
    cal = Calibration()
    for name, q in SLEEP_POSE.items():
        servo = emulator.servos[JOINT_IDS[name]]  # at rest, but for the gravity's sag
        assert servo.position == pytest.approx(cal.joint(name).to_tick(q), abs=servo.sag_ticks + 2)
    assert all(v == 0 for v in emulator.torque_enabled().values())


def test_a_missing_servo_fails_connect_with_its_id():
    servos = rx150_servos()
    with ServoBusEmulator(servos) as emu:
        emu.silence([5])
        with pytest.raises(BackendError, match=r"ID 5 \(wrist_rotate\) did not answer"):
            HardwareBackend(config(emu)).connect()
        assert all(v == 0 for v in emu.torque_enabled().values())


def test_a_feedback_loop_reads_the_angle_camera_and_retightens_on_the_servos(
    emulator, gelsight_data
):
    """The closed loop on the real path: ArUco frames read at the sensor's rate while the
    swing runs, the controller's re-tightening written into the gripper's next goals."""
    import cv2

    from backends.hardware.angle import draw_tags
    from stages.feedback import FeedbackSettings, SwingFeedback, close_tail

    turned = [0.0]

    def frames() -> np.ndarray:  # the object turns 4 deg a frame once grasped
        image = draw_tags(
            [(0, 160, 60, 0.1), (1, 160, 160, 0.1 + math.radians(turned[0]))], (240, 320), 60
        )
        turned[0] += 4.0
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)

    emulator.servos[6].obstacle_tick = Calibration().gripper.width_to_tick(OBSTACLE_M)
    backend = HardwareBackend(config(emulator), angle_frames=frames)
    with backend:
        backend.prepare(OBJ, seed=0)
        backend.grasp(WIDTH, FORCE)
        turned[0] = 0.0
        traj = replace(swing(), tactile_at=np.zeros(0, np.int64))  # no GelSight here
        settings = FeedbackSettings(rate_hz=50.0, noise_deg=1.0)
        loop = SwingFeedback(
            settings, 30.0, (50, 90), close_tail(0.045, WIDTH, 0.02, 100.0), np.zeros(120), 100.0
        )
        r = backend.execute(traj, loop)
    log = loop.log
    # a frame every other sample of the 100 Hz loop, at 4 deg a frame
    assert 55 <= len(log.readings) <= 61
    angles = np.degrees([x.angle_rad for x in log.readings])
    assert np.diff(angles) == pytest.approx(np.full(len(angles) - 1, 4.0), abs=1.0)
    # rising past 30 deg already: it fires as the window opens at sample 50 (a host loaded
    # past its cores runs samples late, and its first estimates settle a sample or two later)
    assert log.reason == "target" and 50 <= log.fired_sample <= 54
    # re-tightened on the handle at once, where the open loop is still open (see above)
    assert r.gripper_width[70] < OBSTACLE_M + 0.001
