"""The in-hand angle from ArUco tags, on synthetic images drawn with cv2.aruco."""

import math

import numpy as np
import pytest

from backends.hardware.angle import ArucoAngleSensor, draw_tags, tag_poses

GRIP = (0, 320.0, 150.0)  # gripper tag: id, x, y


def scene(object_angle: float, camera_roll: float = 0.0, offset=(0.0, 160.0)):
    """Gripper tag and object tag, the whole picture rolled by the camera's mounting angle."""
    gx, gy = GRIP[1], GRIP[2]
    ox, oy = gx + offset[0], gy + offset[1]
    return draw_tags([(0, gx, gy, camera_roll), (1, ox, oy, camera_roll + object_angle)])


def test_tag_angles_are_measured_to_a_fraction_of_a_degree():
    for angle in np.radians([-170, -90, -30, 0, 10, 45, 135, 179]):
        poses = tag_poses(draw_tags([(3, 320, 240, angle)]))
        err = math.remainder(poses[3].angle - angle, 2 * math.pi)
        assert abs(math.degrees(err)) < 0.5


def test_in_hand_angle_is_relative_to_the_gripper_and_zeroed_at_rest():
    sensor = ArucoAngleSensor(object_tag=1, gripper_tag=0)
    roll = math.radians(7)  # a camera mounted slightly rolled cancels out
    sensor.zero(scene(math.radians(4), roll))  # hangs at rest with the tag stuck on at 4 deg
    for deg in (0, 20, 45, 90):
        m = sensor.measure(scene(math.radians(4 + deg), roll))
        assert m.object_seen and math.degrees(m.angle_rad) == pytest.approx(deg, abs=0.6)


def test_angle_is_continuous_through_a_swing_past_180_degrees():
    sensor = ArucoAngleSensor()
    sensor.zero(scene(0.0))
    got = [
        math.degrees(sensor.measure(scene(math.radians(d))).angle_rad) for d in range(0, 221, 20)
    ]
    assert got == pytest.approx(list(range(0, 221, 20)), abs=0.6)


def test_without_a_gripper_tag_the_wrist_pitch_is_subtracted():
    sensor = ArucoAngleSensor(gripper_tag=None)
    img = draw_tags([(1, 320, 240, math.radians(50))])
    sensor.zero(draw_tags([(1, 320, 240, math.radians(10))]), gripper_pitch_rad=0.0)
    m = sensor.measure(img, gripper_pitch_rad=math.radians(15))
    assert math.degrees(m.angle_rad) == pytest.approx(25.0, abs=0.6)


def test_object_out_of_view_or_far_from_the_gripper_is_not_in_hand():
    sensor = ArucoAngleSensor(max_offset_px=200)
    sensor.zero(scene(0.0))
    gone = sensor.measure(draw_tags([GRIP[:3] + (0.0,)]))
    assert not gone.object_seen and math.isnan(gone.angle_rad) and not sensor.in_hand(gone)
    fallen = sensor.measure(scene(0.0, offset=(240.0, 200.0)))
    assert fallen.object_seen and not sensor.in_hand(fallen)
    held = sensor.measure(scene(0.3))
    assert sensor.in_hand(held)
