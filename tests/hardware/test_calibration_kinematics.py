"""Calibration files, joint limits, the RX150's planar IK, and refusing out-of-limit plans."""

import json
import math

import numpy as np
import pytest

from backends.base import Trajectory
from backends.hardware.calibration import Calibration, CalibrationError, JointCalibration
from backends.hardware.kinematics import ArmGeometry
from backends.hardware.motion import HomePose, LimitError, plan


def traj(z, a, width=0.04, force=5.0, rate=100.0):
    z, a = np.asarray(z, float), np.asarray(a, float)
    return Trajectory(rate, z, a, np.full(len(z), width), np.full(len(z), force))


def test_calibration_round_trips_and_maps_ticks(tmp_path):
    cal = Calibration(robot="lab-rx150").with_offsets({"shoulder": 2060, "elbow": 2040})
    path = tmp_path / "cal" / "lab-rx150.json"
    cal.save(path)
    back = Calibration.load(path)
    assert back == cal
    assert back.joint("shoulder").to_tick(0.0) == 2060
    # the direction is the servo's Drive Mode, as Interbotix's rx150.yaml sets it
    assert [back.joint(n).reverse for n in ("waist", "shoulder", "elbow", "wrist_angle")] == [
        False,
        True,
        True,
        True,
    ]
    j = JointCalibration(offset_tick=2000, min_rad=-1, max_rad=1)
    assert j.to_rad(j.to_tick(0.5)) == pytest.approx(0.5, abs=1e-3)
    g = cal.gripper
    assert g.tick_to_width(g.width_to_tick(0.052)) == pytest.approx(0.052, abs=5e-5)
    assert g.width_to_tick(g.closed_width_m) == g.closed_tick
    assert g.current_units_to_force(g.force_to_current_units(8.0)) == pytest.approx(8.0, rel=0.02)


def test_a_zero_far_from_tick_2048_or_a_software_sign_is_refused():
    """Zero by convention (Interbotix: tick 2048), never a hand-held pose's few degrees."""
    with pytest.raises(CalibrationError, match=r"shoulder zero at tick 2100 .* from 2048"):
        Calibration().with_offsets({"shoulder": 2100})
    joints = dict(Calibration().joints)
    joints["elbow"] = JointCalibration(sign=-1, min_rad=-1, max_rad=1)
    with pytest.raises(CalibrationError, match=r"elbow sign -1: the direction is the servo's"):
        Calibration(joints=joints)


def test_calibration_wider_than_the_spec_or_malformed_is_refused(tmp_path):
    path = tmp_path / "c.json"
    Calibration().save(path)
    data = json.loads(path.read_text())
    data["joints"]["elbow"]["max_rad"] = math.radians(120)  # spec: +95 deg
    path.write_text(json.dumps(data))
    with pytest.raises(CalibrationError, match=r"elbow limits .* outside the RX150 spec"):
        Calibration.load(path)
    path.write_text("{not json")
    with pytest.raises(CalibrationError, match="malformed"):
        Calibration.load(path)
    with pytest.raises(CalibrationError, match="does not exist"):
        Calibration.load(tmp_path / "nope.json")


def test_forward_kinematics_at_zero_is_interbotix_home():
    x, z, pitch = ArmGeometry().forward(0.0, 0.0, 0.0)
    assert (float(x), float(z), float(pitch)) == pytest.approx((0.358575, 0.25457, 0.0))


def test_inverse_kinematics_inverts_forward_over_the_workspace():
    g = ArmGeometry()
    rng = np.random.default_rng(1)
    q = rng.uniform([-0.8, -0.8, -0.8], [0.8, 0.8, 0.8], size=(300, 3))
    x, z, pitch = g.forward(q[:, 0], q[:, 1], q[:, 2])
    elbow_up = (np.pi / 2 - np.arctan2(0.05, 0.15) + q[:, 1]) > 0  # the branch IK returns
    back = np.stack(g.inverse(x, z, pitch), axis=1)
    assert np.abs(back - q)[elbow_up].max() < 1e-9


def test_vertical_wrist_motion_keeps_the_grasp_point_x_fixed():
    home = HomePose(x_m=0.30, z_m=0.20)
    z = 0.04 * np.sin(np.linspace(0, 2 * np.pi, 50))
    a = np.radians(30) * np.sin(np.linspace(0, 4 * np.pi, 50))
    p = plan(traj(z, a, rate=20.0), Calibration(), home, max_joint_speed_rad_s=100.0)
    x, zz, pitch = ArmGeometry().forward(
        p.joints_rad["shoulder"], p.joints_rad["elbow"], p.joints_rad["wrist_angle"]
    )
    assert np.abs(x - 0.30).max() < 1e-9
    assert np.abs(zz - (0.20 + z)).max() < 1e-9
    assert np.abs(pitch - a).max() < 1e-9


def test_plans_outside_the_limits_are_refused_with_the_joint_named():
    cal, home = Calibration(), HomePose()
    narrow = dict(cal.joints)
    narrow["wrist_angle"] = JointCalibration(min_rad=math.radians(-80), max_rad=math.radians(120))
    narrowed = Calibration(joints=narrow)
    with pytest.raises(
        LimitError, match=r"wrist_angle \(ID 4\) would reach -94\.1 deg at sample 2"
    ):
        plan(traj(np.zeros(3), np.radians([0.0, 30.0, 60.0]), rate=1.0), narrowed, home)
    plan(traj(np.zeros(3), np.radians([0.0, 30.0, 60.0]), rate=1.0), cal, home)  # within spec
    with pytest.raises(LimitError, match="out of reach"):
        plan(traj([0.0, 0.4], [0.0, 0.0], rate=1.0), cal, home)
    with pytest.raises(LimitError, match=r"gripper width 80\.0 mm"):
        plan(traj([0.0], [0.0], width=0.080), cal, home)
    with pytest.raises(LimitError, match=r"gripper force 25\.0 N .* \(current limit 1\.00 A\)"):
        plan(traj([0.0], [0.0], force=25.0), cal, home)
    with pytest.raises(LimitError, match=r"would turn at .* rad/s"):
        plan(traj([0.0, 0.0], [0.0, 0.3], rate=100.0), cal, home)
