"""The physics that makes the task: the swing's dependence on width, mass, com and friction;
what tilting and shaking show on the gel; dropping; and the robot's repeat spread."""

from __future__ import annotations

import numpy as np
import pytest

from backends.objects import make_object
from backends.sim.backend import SimBackend, SimConfig, SimNoise
from stages import grasp, shake, swing, tilt
from swingctl.config.recipe import load
from tests.conftest import RECIPES

PAPER = load(RECIPES / "paper.toml")
G = PAPER.grasp
GRIP = G.width_mm / 1000.0


def quiet() -> SimBackend:
    return SimBackend(SimConfig(noise=SimNoise().scaled(0.0)))


def swing_angle(backend, spec, width, seed=0, settings=PAPER.swing):
    backend.prepare(spec, seed)
    grasp.run(backend, G)
    res = swing.run(backend, settings, width, GRIP, G.force_n)
    return res.final_angle_deg, res.outcome


@pytest.mark.parametrize("spec", PAPER.object_specs()[::2], ids=lambda s: s.object_id)
def test_final_angle_rises_monotonically_with_width(spec):
    backend = quiet()
    widths = np.linspace(*PAPER.swing.width_range_mm, 8)
    angles = [a for a, o in (swing_angle(backend, spec, w) for w in widths) if o == "ok"]
    assert len(angles) >= 6, "the object should stay in hand over most of the range"
    steps = np.diff(angles)
    assert steps.min() > -4.0, f"not monotonic: {np.round(angles, 1)}"
    assert angles[-1] - angles[0] > 25.0, f"width has too little effect: {np.round(angles, 1)}"


def test_the_range_reaches_the_papers_targets():
    backend = quiet()
    spec = make_object("plastic", 7.3, 115)
    lo, hi = PAPER.swing.width_range_mm
    low, _ = swing_angle(backend, spec, lo)
    high, out = swing_angle(backend, spec, hi - 0.1)
    assert low < 60.0 and high > 170.0 and out == "ok"


@pytest.mark.parametrize(
    ("a", "b", "what"),
    [
        (("plastic", 3.7, 160), ("plastic", 14.5, 160), "mass"),
        (("plastic", 7.3, 70), ("plastic", 7.3, 210), "centre of mass"),
        (("foam", 7.3, 115), ("tape", 7.3, 115), "friction"),
    ],
)
def test_same_width_different_property_changes_the_angle(a, b, what):
    backend = quiet()
    angle_a, _ = swing_angle(backend, make_object(*a), 8.0)
    angle_b, _ = swing_angle(backend, make_object(*b), 8.0)
    assert abs(angle_a - angle_b) > 8.0, f"{what}: {angle_a:.1f} vs {angle_b:.1f}"


def tilt_fields(spec, seed=0):
    backend = quiet()
    backend.prepare(spec, seed)
    grasp.run(backend, G)
    return tilt.run(backend, PAPER.tilt, GRIP, G.force_n).fields


def test_tilt_field_grows_from_20_to_45_degrees():
    f = tilt_fields(make_object("plastic", 14.5, 210)).astype(np.float64)
    d20 = np.linalg.norm(f[1] - f[0])
    d45 = np.linalg.norm(f[2] - f[0])
    assert d45 > 1.5 * d20 > 0


def test_tilt_field_grows_with_the_gravity_torque():
    specs = [make_object("plastic", g, p) for g in (3.7, 7.3, 14.5) for p in (70, 160, 210)]
    torque = np.array([s.mass_kg * 9.81 * s.com_m for s in specs])
    signal = np.array([np.linalg.norm(tilt_fields(s)[2] - tilt_fields(s)[0]) for s in specs])
    rank_t, rank_s = np.argsort(np.argsort(torque)), np.argsort(np.argsort(signal))
    spearman = np.corrcoef(rank_t, rank_s)[0, 1]
    assert spearman > 0.85, (torque, signal)


def shake_signal(material, seed):
    backend = SimBackend()
    backend.prepare(make_object(material, 7.3, 115), seed)
    grasp.run(backend, G)
    f = shake.run(backend, PAPER.shake, GRIP, G.force_n).fields.astype(np.float64)
    return np.abs(np.diff(f, axis=0)).mean()  # frame-to-frame activity: slip and vibration


def test_shake_signal_differs_between_handle_materials():
    foam = [shake_signal("foam", s) for s in range(4)]
    tape = [shake_signal("tape", s) for s in range(4)]
    # separated beyond the spread of repeated trials
    assert min(foam) > max(tape) or min(tape) > max(foam), (foam, tape)


def test_too_loose_a_grip_drops_the_object():
    settings = PAPER.swing.model_copy(update={"width_range_mm": (5.0, 11.0)})
    angle, outcome = swing_angle(
        quiet(), make_object("plastic", 14.5, 210), 10.5, settings=settings
    )
    assert outcome == "dropped"


def test_width_outside_the_range_is_refused_before_moving():
    backend = quiet()
    backend.prepare(make_object("plastic", 7.3, 115), 0)
    before = backend.data.qpos.copy()
    with pytest.raises(ValueError, match="outside the recipe's range"):
        swing.run(backend, PAPER.swing, 12.0, GRIP, G.force_n)
    assert np.array_equal(before, backend.data.qpos)


@pytest.mark.slow
def test_default_noise_gives_a_repeat_spread_of_3_to_10_degrees():
    backend = SimBackend()  # the default recipe's noise
    specs = [
        make_object(*x) for x in (("foam", 3.7, 70), ("tape", 7.3, 115), ("plastic", 14.5, 160))
    ]
    spreads = []
    for spec in specs:
        for w in (6.0, 7.0, 8.0):
            angles = [swing_angle(backend, spec, w, seed)[0] for seed in range(12)]
            spreads.append(np.std(angles))
    median = float(np.median(spreads))
    assert 3.0 <= median <= 10.0, np.round(spreads, 1)
