"""The closed-loop swing-up (stages.feedback): the estimator, the simulated sensor, the stop
model, and the loop on the sim rig: it stops an overshooting object at the target, and a
sensor too slow for the swing leaves the open-loop trial exactly as it was."""

from __future__ import annotations

import numpy as np
import pytest

from backends.base import AngleReading, SensorSpec
from backends.sim.angle_sensor import SimSensor
from stages import trial
from stages.feedback import AngleKalman, FeedbackSettings, stop_travel
from swingctl.config import recipe as recipes
from swingctl.deploy.latency import with_sensor
from swingctl.rig.factory import make_backend
from tests.conftest import RECIPES

NOISE = np.deg2rad(0.5)


def angle(t: np.ndarray | float) -> np.ndarray | float:
    """A swing-like rotation: 0.2 rad, 20 rad/s, decelerating at 100 rad/s^2."""
    return 0.2 + 20.0 * t - 50.0 * np.square(t)


def filter_errors(latency_s: float, seeds: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """Angle and velocity errors of the estimate carried forward to "now" (capture +
    latency), over readings at 200 Hz with 0.5 deg noise, once the filter has converged."""
    errors, velocity_errors = [], []
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        f = AngleKalman(NOISE, accel_std=np.deg2rad(2000), known_accel=lambda t: -100.0)
        for i, t in enumerate(np.arange(1, 41) / 200.0):
            f.update(AngleReading(t, t + latency_s, float(angle(t) + rng.normal(0, NOISE))))
            now = t + latency_s
            a, w, _ = f.predict(now)
            if i >= 10:
                errors.append(a - angle(now))
                velocity_errors.append(w - (20.0 - 100.0 * now))
    return np.array(errors), np.array(velocity_errors)


def test_the_filter_tracks_a_known_rotation_within_its_noise():
    errors, velocity_errors = filter_errors(0.0)
    assert errors.std() < NOISE  # better than one raw reading (measured: 0.84 of it)
    assert abs(errors.mean()) < 0.1 * NOISE
    assert velocity_errors.std() < np.deg2rad(100)  # measured: 70 deg/s
    # 20 ms late: carried forward to now, without the lag bias of 20 rad/s x 20 ms = 0.4 rad
    late, _ = filter_errors(0.02)
    assert abs(late.mean()) < 0.3 * NOISE
    assert late.std() < NOISE + 0.02 * np.deg2rad(100)


def test_the_sensor_reads_at_its_rate_and_delivers_after_its_latency():
    spec = SensorSpec("camera", rate_hz=50.0, latency_s=0.03, noise_rad=0.0)
    sensor = SimSensor(spec, np.random.default_rng(0))
    arrived: list[tuple[float, AngleReading]] = []
    for i in range(1, 81):
        now = i / 200.0
        arrived += [(now, r) for r in sensor.step(now, lambda now=now: 2.0 * now)]
    captures = np.array([r.true_at_s for _, r in arrived])
    assert np.diff(captures) == pytest.approx(np.full(len(captures) - 1, 0.02))
    for now, r in arrived:
        assert r.angle_rad == pytest.approx(2.0 * r.true_at_s)
        assert r.arrived_s == pytest.approx(r.true_at_s + 0.03)
        assert r.arrived_s - 1e-9 <= now < r.arrived_s + 1 / 200.0  # at the first sample after


def test_the_stop_model_is_the_constant_deceleration_closed_form():
    w, decel = 20.0, 300.0
    assert stop_travel(w, np.zeros(0), 1000.0, decel, 0.0) == pytest.approx(
        w * w / (2 * decel), rel=1e-3
    )
    delayed = stop_travel(w, np.zeros(0), 1000.0, decel, 0.05)
    assert delayed == pytest.approx(w * 0.05 + w * w / (2 * decel), rel=1e-2)
    # the wrist coming to rest at 100 rad/s^2 decelerates the in-hand rotation as well
    both = stop_travel(w, np.full(1000, 100.0), 1000.0, decel, 0.0)
    assert both == pytest.approx(w * w / (2 * (decel + 100.0)), rel=1e-3)


@pytest.fixture(scope="module")
def smoke():
    return recipes.load(RECIPES / "smoke.toml")


# tape-7.3g@115mm at 8.5 mm overshoots a 120 deg target by ~30 deg open loop (measured)
OBJECT, WIDTH, TARGET, SEED = "tape-7.3g@115mm", 8.5, 120.0, 1


def test_an_ideal_sensor_stops_an_overshooting_object_at_the_target(smoke):
    r = with_sensor(smoke, noise_deg=0.0, latency_ms=0.0, rate_hz=200.0)
    obj = r.object(OBJECT)
    with make_backend(r) as backend:
        open_loop = trial.run(backend, r, obj, SEED, WIDTH)
        closed = trial.run(backend, r, obj, SEED, WIDTH, closed_loop_target_deg=TARGET)
    assert abs(open_loop.final_angle_deg - TARGET) > 20.0
    assert closed.outcome == "ok"
    assert abs(closed.final_angle_deg - TARGET) < 8.0  # measured: 5.6
    log = closed.feedback
    assert log is not None and log.reason == "target" and log.fired_s is not None
    # it re-tightened before the open loop would have: inside its window
    start, end = r.swing.feedback_window
    assert start <= log.fired_sample < end
    # the estimate it acted on followed the true angle (an ideal sensor: within a degree)
    true = closed.stages["swing"].object_angle
    k = np.rint(np.array(log.time_s) * r.swing.rate_hz).astype(int) - 1
    assert np.abs(np.array(log.angle_rad) - true[k]).max() < np.deg2rad(1.0)


def test_a_sensor_too_slow_for_the_swing_leaves_the_open_loop_trial(smoke):
    r = with_sensor(smoke, latency_ms=500.0)  # later than the whole free rotation
    obj = r.object(OBJECT)
    with make_backend(r) as backend:
        open_loop = trial.run(backend, r, obj, SEED, WIDTH)
        closed = trial.run(backend, r, obj, SEED, WIDTH, closed_loop_target_deg=TARGET)
    assert closed.feedback is not None and "too slow" in closed.feedback.reason
    a, b = open_loop.stages["swing"], closed.stages["swing"]
    np.testing.assert_array_equal(a.object_angle, b.object_angle)
    assert closed.final_angle_deg == open_loop.final_angle_deg


def test_the_markers_see_the_twist_but_not_the_slip(smoke):
    """The tactile sensor reads the gel's elastic twist: small, saturating once the handle
    slips, so it never sees the in-hand rotation of the swing (a camera must)."""
    r = with_sensor(smoke, sensor="tactile", noise_deg=0.0)
    obj = r.object(OBJECT)
    with make_backend(r) as backend:
        closed = trial.run(backend, r, obj, SEED, WIDTH, closed_loop_target_deg=TARGET)
    log = closed.feedback
    assert log is not None and log.readings
    seen = np.abs([x.angle_rad for x in log.readings]).max()
    turned = np.abs(closed.stages["swing"].object_angle).max()
    assert turned > np.deg2rad(90) and seen < np.deg2rad(10)
    assert log.fired_s is None  # so the loop leaves it to the open loop


@pytest.mark.parametrize(
    ("update", "field"),
    [({"latency_ms": 2000.0}, "latency_ms"), ({"rate_hz": 0.0}, "rate_hz")],
)
def test_a_sensor_out_of_range_is_refused(update, field):
    with pytest.raises(ValueError, match=field):
        FeedbackSettings(**update)
