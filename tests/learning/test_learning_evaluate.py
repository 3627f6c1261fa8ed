"""Metrics against hand computations; the noise floor; PCA; the findings logic."""

from __future__ import annotations

import numpy as np
import pytest

from swingctl.learn import metrics as m
from swingctl.learn.report import Results, _why_tilt, findings


def test_mae_friction_and_property_errors_by_hand() -> None:
    assert m.mae(np.array([10.0, 20.0, 35.0]), np.array([12.0, 20.0, 30.0])) == pytest.approx(7 / 3)
    assert m.friction_accuracy(np.array([0, 1, 2, 2]), np.array([0, 1, 1, 2])) == 0.75
    pred = np.array([[1.0, 0.10, 5.0], [3.0, 0.20, 5.0]])
    true = np.array([[2.0, 0.10, 7.0], [3.0, 0.30, 5.0]])
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([4.0, 0.5, 10.0])
    err = m.property_errors(pred, true, lo, hi)
    # mass: |1-2|/4, 0 -> 0.125; com: 0, 0.1/0.5 -> 0.1; moi: 2/10, 0 -> 0.1
    assert err == pytest.approx({"mass_kg": 0.125, "com_m": 0.1, "moi_kgm2": 0.1})


def test_mae_refuses_mismatched_shapes() -> None:
    with pytest.raises(ValueError):
        m.mae(np.zeros(3), np.zeros(2))


def test_random_baseline_is_uniform_over_the_training_range() -> None:
    r = m.random_angles(20000, np.array([30.0, 90.0, 150.0]), seed=0)
    assert r.min() >= 30 and r.max() <= 150
    assert r.mean() == pytest.approx(90, abs=1.5)
    assert np.array_equal(r, m.random_angles(20000, np.array([30.0, 150.0]), seed=0))
    # the expected |U - U'| of two uniforms is a third of the range: the paper's 66.7 of 200
    truth = np.random.default_rng(1).uniform(0, 200, 20000)
    assert m.mae(m.random_angles(20000, np.array([0.0, 200.0]), 2), truth) == pytest.approx(
        66.7, abs=1.5
    )


def test_noise_floor_is_zero_for_a_noiseless_straight_line() -> None:
    w = np.linspace(10, 40, 20)
    ids = np.array(["a"] * 20)
    floor, pred = m.noise_floor(ids, w, 3 * w + 1, np.arange(0, 20, 4))
    assert floor == pytest.approx(0, abs=1e-6)
    assert pred == pytest.approx((3 * w + 1)[::4])


def test_noise_floor_matches_the_noise_and_never_sees_its_own_trial() -> None:
    rng = np.random.default_rng(0)
    ids, ws, ys = [], [], []
    for k in range(6):
        w = rng.uniform(10, 40, 60)
        ids += [f"o{k}"] * 60
        ws.append(w)
        ys.append(20 + 150 / (1 + np.exp(-(w - 20 - 2 * k) / 4)) + rng.normal(0, 3.0, 60))
    ids, w, y = np.array(ids), np.concatenate(ws), np.concatenate(ys)
    floor, _ = m.noise_floor(ids, w, y, np.arange(len(w)))
    ideal = 3.0 * np.sqrt(2 / np.pi)  # E|N(0, 3)|
    assert ideal * 0.95 < floor < ideal * 1.3
    # a trial's own label does not move its oracle prediction (leave-one-out)
    y2 = y.copy()
    y2[5] += 100
    assert m.noise_floor(ids, w, y2, np.array([5]))[1] == pytest.approx(
        m.noise_floor(ids, w, y, np.array([5]))[1]
    )


def test_pca_finds_the_long_axis() -> None:
    rng = np.random.default_rng(0)
    x = np.stack([rng.normal(0, 10, 500), rng.normal(0, 1, 500), np.zeros(500)], 1)
    x = x @ np.array([[0.6, 0.8, 0], [-0.8, 0.6, 0], [0, 0, 1]]) + 5
    scores, ratio = m.pca(x, 2)
    assert scores.shape == (500, 2)
    assert ratio[0] > 0.98 and ratio.sum() == pytest.approx(1.0)
    assert abs(np.corrcoef(scores[:, 0], x @ np.array([0.6, 0.8, 0]))[0, 1]) > 0.999


def exact(r: Results, n_objects: int = 8) -> Results:
    """`r` with resamples that never move (every resample reads the point): intervals of
    zero width, so each verdict follows the point values alone."""
    r.split_sizes["unseen"] = {"test_objects": n_objects, "test": 10 * n_objects}
    r.resamples["unseen"] = {k: np.full(100, v) for k, v in r.table1.get("unseen", {}).items()}
    r.table2_resamples["unseen"] = {
        model: {c: np.full(100, v) for c, v in cols.items()}
        for model, cols in r.table2.get("unseen", {}).items()
    }
    return r


def test_findings_follow_the_numbers() -> None:
    r = Results(
        table1={
            "unseen": {
                "none": 30.0,
                "pp": 14.0,
                "tilt": 16.0,
                "shake": 18.0,
                "combined": 12.0,
                "noise-floor": 7.0,
            }
        },
        table2={
            "unseen": {
                "tilt": {"friction_acc": 0.9, "mass_kg": 0.1, "com_m": 0.1, "moi_kgm2": 0.1},
                "shake": {"friction_acc": 0.8, "mass_kg": 0.2, "com_m": 0.05, "moi_kgm2": 0.2},
            }
        },
    )
    # no resamples: no interval, so nothing is decided, and nothing is a bare NO
    assert {f["verdict"] for f in findings(r)} == {"unresolved at this size"}
    got = [f["holds"] for f in findings(exact(r))]
    # combined 12 below none 30 and its half, tilt 16 below 0.75 x 30, combined below tilt,
    # shake and pp 14; not within 1.5x the floor 7; tilt loses com, shake loses friction
    assert got == [True, True, True, True, True, True, False, False, False]
    r.table1["unseen"]["pp"] = 11.0
    assert [f["holds"] for f in findings(exact(r))][5] is False
    assert all(f["verdict"] == "not tested" for f in findings(Results()))


def test_a_failed_finding_says_why_with_the_measured_numbers() -> None:
    r = Results(
        table1={"unseen": {"none": 30.0, "pp": 8.0, "tilt": 31.0, "combined": 11.0}},
        diagnostics={"trial_state_share": 0.19},
        table2={"unseen": {"combined": {"mass_kg": 0.125, "com_m": 0.1, "friction_acc": 0.9}}},
    )
    r.table1["unseen"]["noise-floor"] = 5.0
    why = {f["claim"]: f["why"] for f in findings(exact(r))}
    pp_why = why["Combined beats PP (nominal properties), unseen"]
    # 19% of the variance: the scatter's sd shrinks to sqrt(0.81) = 0.9, 10% off at most
    assert "19.0%" in pp_why and "10% off the error" in pp_why and "mass to 0.125" in pp_why
    assert "1.60x the floor" in why["Combined unseen error is within 1.5x the noise floor"]
    assert why["Combined unseen error is at most half of None's"] == ""  # it holds
    r.table1["unseen"]["combined"] = 7.0  # now below pp and within 1.5x the floor: no why
    decided = findings(exact(r))
    assert all(f["why"] == "" for f in decided if f["holds"])
    assert sum(bool(f["holds"]) for f in decided) == 5


def test_state_share_finds_the_part_of_the_scatter_trial_state_explains() -> None:
    rng = np.random.default_rng(3)
    ids = np.repeat(np.array(["a", "b", "c"]), 80)
    w = rng.uniform(5, 10, len(ids))
    offset = rng.normal(0, 1.5, len(ids))
    mu = rng.normal(0, 1.0, len(ids))
    curve = 20 * w + np.where(ids == "b", 30.0, 0.0)
    noise = rng.normal(0, 3.0, len(ids))
    # the offset moves the angle by 2 deg/mm: var 9 of 9 + 9 from the offset, the rest noise
    share = m.state_share(ids, w, curve + 2 * offset + noise, offset)
    assert 0.4 < share < 0.6
    assert abs(m.state_share(ids, w, curve + noise, offset)) < 0.03
    # a second state whose effect differs per object (3 deg per unit on b only): var 9 of 27
    angles = curve + 2 * offset + np.where(ids == "b", 3.0, 0.0) * mu + noise
    both = m.state_share(ids, w, angles, np.stack([offset, mu], 1))
    assert 0.5 < both < 0.7 and both > m.state_share(ids, w, angles, offset)
    assert np.isnan(m.state_share(ids, w, curve, np.full(len(ids), np.nan)))


def test_com_slopes_recover_each_materials_own_effect() -> None:
    rng = np.random.default_rng(4)
    friction = np.repeat(np.array(["foam", "tape"]), 300)
    w = rng.uniform(5, 10, len(friction))
    mass = rng.choice([0.025, 0.029, 0.036], len(friction))
    com = rng.uniform(0.077, 0.134, len(friction))
    slope = np.where(friction == "foam", 3.0, -12.0)  # deg per 10 mm
    angle = 5 * w**2 + 400 * mass + slope * com * 100 + rng.normal(0, 2.0, len(w))
    got = m.com_slopes(friction, w, mass, com, angle)
    assert got["foam"] == pytest.approx(3.0, abs=0.3)
    assert got["tape"] == pytest.approx(-12.0, abs=0.3)
    r = Results(
        table1={"unseen": {"none": 30.0, "tilt": 31.0}},
        diagnostics={f"com_slope_{k}": v for k, v in got.items()},
    )
    why = _why_tilt(r)
    assert "foam +3.0" in why and "tape -12.0" in why
    r.diagnostics.update(tilt_linear_mass_kg=0.111, tilt_linear_com_m=0.08)
    assert "mass to 0.111 and centre of mass to 0.080" in _why_tilt(r)


def test_tilt_moments_read_shear_and_torsion_off_the_referenced_fields() -> None:
    rows, cols = np.mgrid[0:12, 0:14].astype(np.float64)
    r, c = rows - rows.mean(), cols - cols.mean()
    spin = np.stack([-r, c], -1)  # counter-clockwise on the image, torsion mean(r^2 + c^2)
    tilt = np.zeros((1, 3, 12, 14, 2))
    tilt[0, 0] = 0.5  # the upright field is taken off both
    tilt[0, 1] = 0.5 + np.array([0.2, -0.1])
    tilt[0, 2] = 0.5 + 0.01 * spin
    got = m.tilt_moments(tilt)[0]
    assert got[:3] == pytest.approx([0.2, -0.1, 0.0], abs=1e-12)
    assert got[3:] == pytest.approx([0.0, 0.0, 0.01 * (r**2 + c**2).mean()], abs=1e-12)


def test_leave_one_object_out_scores_each_object_by_a_fit_on_the_others() -> None:
    x = np.array([0.0, 1.0, 2.0, 3.0])
    ids = np.array(["a", "b", "c", "d"])
    assert m.leave_one_object_out(x, 2 * x + 1, ids) == pytest.approx(0.0, abs=1e-12)
    # leaving d out fits y = 0 and misses d by 3; the other fits are done by hand with polyfit
    y = np.array([0.0, 0.0, 0.0, 3.0])
    by_hand = []
    for k in range(4):
        keep = np.arange(4) != k
        slope, icept = np.polyfit(x[keep], y[keep], 1)
        by_hand.append(abs(slope * x[k] + icept - y[k]))
    assert m.leave_one_object_out(x, y, ids) == pytest.approx(np.mean(by_hand) / 3.0)
