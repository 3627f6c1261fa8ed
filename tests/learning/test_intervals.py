"""The bootstrap over test objects, and the verdicts it gives, on per-trial errors whose answer
is known: a clear difference holds, a clear reversal fails, identical variants stay unresolved."""

from __future__ import annotations

import numpy as np
import pytest

from swingctl.learn import intervals as iv
from swingctl.learn.report import (
    Results,
    findings,
    findings_basis,
    pp_seen_to_unseen,
    table1_intervals,
)

N_OBJECTS, TRIALS = 8, 20


OBJECTS = np.repeat([f"obj-{k}" for k in range(N_OBJECTS)], TRIALS)
# how hard each object is, alike for every variant: its errors are this many times the mean
DIFFICULTY = np.clip(1 + 0.3 * np.random.default_rng(99).normal(size=N_OBJECTS), 0.5, 1.5)


def object_errors(mean_deg: float, seed: int) -> np.ndarray:
    """Per-trial absolute errors of one variant: each object's level (its difficulty times
    `mean_deg`), plus the trial's own noise."""
    rng = np.random.default_rng(seed)
    level = np.repeat(mean_deg * DIFFICULTY, TRIALS)
    return np.abs(level + rng.normal(0, 4.0, N_OBJECTS * TRIALS))


def difference(a: np.ndarray, b: np.ndarray, seed: int = iv.SEED) -> iv.Estimate:
    codes, n = iv.object_codes(OBJECTS)
    draws = iv.draw(n, seed=seed)
    samples = (iv.resampled_means(a, codes, draws), iv.resampled_means(b, codes, draws))
    return iv.paired("difference", (a.mean(), b.mean()), samples, n)


def test_a_clear_difference_holds_a_reversal_fails_and_identical_variants_are_unresolved() -> None:
    combined = object_errors(20.0, 1)
    none = object_errors(40.0, 2)
    assert iv.verdict(difference(combined, none), 0.0) == iv.HOLDS
    assert iv.verdict(difference(none, combined), 0.0) == iv.FAILS
    same_a, same_b = (
        object_errors(30.0, 3),
        object_errors(30.0, 4),
    )
    est = difference(same_a, same_b)
    assert est.interval is not None and est.interval[0] < 0 < est.interval[1]
    assert iv.verdict(est, 0.0) == iv.UNRESOLVED


def test_pairing_removes_what_the_objects_share() -> None:
    """The objects' own difficulty moves both variants alike: a paired difference ignores it,
    so a 3 deg gain on objects whose errors spread by some 8 deg is still resolved."""
    a, b = object_errors(27.0, 5), object_errors(30.0, 6)
    paired = difference(a, b)
    assert paired.interval is not None and paired.interval[1] < 0
    codes, n = iv.object_codes(OBJECTS)
    alone = iv.interval(iv.resampled_means(a, codes, iv.draw(n)), n)
    assert alone is not None and alone[1] - alone[0] > 3 * (paired.interval[1] - paired.interval[0])


def test_the_bootstrap_is_fixed_by_its_seed() -> None:
    a, b = object_errors(20.0, 1), object_errors(25.0, 2)
    assert difference(a, b) == difference(a, b)
    assert difference(a, b).interval != difference(a, b, seed=7).interval


def test_an_objects_trials_stay_together() -> None:
    """Object a: one trial of error 0; b: three of error 4. Drawing whole objects, a resample's
    mean is 0 (a, a), 3 (a, b: 12 / 4) or 4 (b, b); drawing trials would give 1 and 2 too."""
    codes, n = iv.object_codes(np.array(["a", "b", "b", "b"]))
    samples = iv.resampled_means(np.array([0.0, 4.0, 4.0, 4.0]), codes, iv.draw(n))
    assert set(np.round(samples, 9)) == {0.0, 3.0, 4.0}
    assert np.mean(samples == 3.0) == pytest.approx(0.5, abs=0.05)


def test_each_resample_reads_one_training_seed() -> None:
    """(K, N) errors: seed 0's run errs by 1 on every trial, seed 1's by 3."""
    codes, n = iv.object_codes(OBJECTS)
    seeds = np.stack([np.ones(len(OBJECTS)), np.full(len(OBJECTS), 3.0)])
    samples = iv.resampled_means(seeds, codes, iv.draw(n))
    assert set(samples) == {1.0, 3.0} and np.mean(samples == 3.0) == pytest.approx(0.5, abs=0.05)


def test_a_mean_over_some_trials_only_resamples_the_same_objects() -> None:
    codes, n = iv.object_codes(np.array(["a", "a", "b", "b"]))
    weights = np.array([1.0, 0.0, 1.0, 1.0])  # the second trial of a was dropped
    samples = iv.resampled_means(np.array([2.0, 99.0, 4.0, 6.0]), codes, iv.draw(n), weights)
    assert set(np.round(samples, 9)) == {2.0, 4.0, 5.0}  # (2+4+6)/3 = 4, never 99


def test_one_object_has_no_interval_and_few_objects_widen_it() -> None:
    assert iv.interval(np.arange(10.0), 1) is None
    assert iv.verdict(iv.Estimate(-5.0, None), 0.0) == iv.UNRESOLVED
    # widened as Student's t widens a normal: nine times for two objects, not at all for many
    assert iv.widening(2) == pytest.approx(9.17, abs=0.01)
    assert iv.widening(6) == pytest.approx(1.437, abs=0.002)
    assert iv.widening(5000) == pytest.approx(1.0, abs=1e-3)
    assert iv.t975(40) == pytest.approx(2.021, abs=2e-3)
    # two objects, 10 and 20: the resamples' range is [10, 20]; widened about 15, cut at 0
    codes, n = iv.object_codes(np.array(["a", "b"]))
    samples = iv.resampled_means(np.array([10.0, 20.0]), codes, iv.draw(n))
    assert iv.interval(samples, n) == pytest.approx((15 - 9.17 * 5, 15 + 9.17 * 5), abs=0.1)
    assert iv.interval(samples, n, iv.ERROR) == pytest.approx((0.0, 15 + 9.17 * 5), abs=0.1)


def test_a_claim_of_parts_fails_with_one_part_and_holds_with_all() -> None:
    assert iv.all_of([iv.HOLDS, iv.HOLDS]) == iv.HOLDS
    assert iv.all_of([iv.HOLDS, iv.UNRESOLVED]) == iv.UNRESOLVED
    assert iv.all_of([iv.UNRESOLVED, iv.FAILS]) == iv.FAILS


def synthetic_results(errors: dict[str, np.ndarray], seen_pp: np.ndarray) -> Results:
    """A report's Results as learning.evaluate fills them, from per-trial errors."""
    codes, n = iv.object_codes(OBJECTS)
    unseen, seen = iv.draw(n, stream=1), iv.draw(n, stream=0)
    return Results(
        table1={
            "unseen": {k: float(e.mean()) for k, e in errors.items()},
            "seen": {"pp": float(seen_pp.mean())},
        },
        resamples={
            "unseen": {k: iv.resampled_means(e, codes, unseen) for k, e in errors.items()},
            "seen": {"pp": iv.resampled_means(seen_pp, codes, seen)},
        },
        split_sizes={
            "unseen": {"test": len(OBJECTS), "test_objects": n, "train_objects": 20},
            "seen": {"test_objects": n},
        },
    )  # fmt: skip


def test_findings_say_holds_fails_or_unresolved_from_the_paired_intervals() -> None:
    errors = {
        "none": object_errors(40.0, 1),
        "tilt": object_errors(20.0, 2),  # 0.5x none: below 0.75 holds
        "shake": object_errors(15.0, 3),  # level with combined
        "combined": object_errors(15.0, 4),
        "pp": object_errors(8.0, 5),  # clearly better than combined
        "noise-floor": object_errors(14.0, 6),
    }
    r = synthetic_results(errors, object_errors(8.0, 7))
    got = {f["claim"].split(":")[0]: f["verdict"] for f in findings(r)}
    assert got == {
        "Touch beats no touch": iv.HOLDS,
        "Combined unseen error is at most half of None's": iv.HOLDS,
        "Tilt unseen error is at most 0.75x None's": iv.HOLDS,
        "Combined beats Tilt, unseen": iv.HOLDS,
        "Combined beats Shake, unseen": iv.EQUIVALENT,  # level: within the 2.8 deg margin
        "Combined beats PP (nominal properties), unseen": iv.FAILS,
        "Combined unseen error is within 1.5x the noise floor": iv.HOLDS,
        "Tilt beats shake on mass and centre of mass (unseen)": iv.NOT_TESTED,
        "Shake beats tilt on friction (unseen)": iv.NOT_TESTED,
    }
    by_claim = {f["claim"]: f for f in findings(r)}
    pp = by_claim["Combined beats PP (nominal properties), unseen"]
    assert pp["holds"] is False and pp["parts"][0]["interval"][0] > 0
    assert "combined - pp = +" in pp["evidence"] and "(line 0)" in pp["evidence"]
    shake = by_claim["Combined beats Shake, unseen"]
    assert shake["holds"] is None and "[" in shake["evidence"]  # the straddling interval, shown
    basis = findings_basis(r)
    assert (basis["test_objects"], basis["resamples"]) == (N_OBJECTS, iv.RESAMPLES)
    assert basis["training_seeds"] == {}  # these Results name no runs, so no seeds
    assert "8 unseen test objects (160 trials), 20 training objects" in basis["text"]
    cells = table1_intervals(r)["unseen"]
    assert cells["pp"][0] < r.table1["unseen"]["pp"] < cells["pp"][1]
    change = pp_seen_to_unseen(r)
    assert change is not None and change["interval"][0] < 0 < change["interval"][1]


def test_a_single_unseen_object_leaves_every_claim_unresolved() -> None:
    errors = {k: np.array([10.0, 12.0]) for k in ("none", "combined")}
    errors["none"] = errors["none"] * 4
    r = Results(
        table1={"unseen": {k: float(e.mean()) for k, e in errors.items()}},
        resamples={"unseen": {k: np.full(iv.RESAMPLES, e.mean()) for k, e in errors.items()}},
        split_sizes={"unseen": {"test": 2, "test_objects": 1, "train_objects": 3}},
    )
    first = findings(r)[0]
    assert first["verdict"] == iv.UNRESOLVED and "[no interval]" in first["evidence"]
    assert "no interval" in findings_basis(r)["text"]


def test_a_claim_one_training_seed_decides_is_unresolved_when_another_seed_disagrees() -> None:
    """tilt / none below 0.75: seed 0's tilt (0.4x none) holds alone; a second seed at 0.9x
    none puts half the resamples above the line, so the claim is no longer decided by seed 0."""
    none, tilt = object_errors(40.0, 1), object_errors(16.0, 2)
    claim = "Tilt unseen error is at most 0.75x None's"

    def verdict(errors: dict[str, np.ndarray]) -> str:
        r = synthetic_results(errors, object_errors(8.0, 7))
        return {f["claim"]: f["verdict"] for f in findings(r)}[claim]

    assert verdict({"none": none, "tilt": tilt}) == iv.HOLDS
    two_seeds = np.stack([tilt, object_errors(36.0, 3)])
    assert verdict({"none": np.stack([none, object_errors(40.0, 4)]), "tilt": two_seeds}) == (
        iv.UNRESOLVED
    )


def test_a_model_that_learned_nothing_beyond_the_width_decides_no_comparison() -> None:
    """Combined clearly beats shake by its interval; but where no shake seed's validation
    error is 5 % below none's (it learned the width alone), the claim is unresolved and says
    why, the interval kept as measured. One shake seed well below none's gives it back."""
    errors = {
        "none": object_errors(40.0, 1),
        "shake": np.stack([object_errors(38.0, 2), object_errors(39.0, 3)]),
        "combined": object_errors(12.0, 4),
    }
    r = synthetic_results(errors, object_errors(8.0, 7))
    claim = "Combined beats Shake, unseen"

    def finding(shake_val: dict[str, float]) -> dict:
        r.seed_val_mae = {"unseen/none": {"0": 37.7, "1": 37.8}, "unseen/shake": shake_val}
        return {f["claim"]: f for f in findings(r)}[claim]

    failed = finding({"0": 38.5, "1": 39.1})
    assert failed["verdict"] == iv.UNRESOLVED and failed["parts"][0]["verdict"] == iv.HOLDS
    assert "shake learned nothing beyond the width" in failed["untrained"]
    assert "38.5, 39.1" in failed["why"]
    # 0.7 deg below none's: within none's own seed spread, the width-only plateau still
    assert finding({"0": 38.5, "1": 37.0})["verdict"] == iv.UNRESOLVED
    one_learned = finding({"0": 38.5, "1": 33.4})
    assert one_learned["verdict"] == iv.HOLDS and "untrained" not in one_learned
    touch = {f["claim"]: f for f in findings(r)}[
        "Touch beats no touch: Combined's unseen error below None's"
    ]
    assert touch["verdict"] == iv.HOLDS  # none is the baseline: never "learned nothing"


def test_an_ensemble_resample_draws_its_seeds_with_replacement() -> None:
    """Two seeds predict 10 and 20 for a truth of 14 on every trial: each alone errs 4 and 6,
    their mean (15) errs 1. A resample draws two seeds with replacement: {0, 0} (4), {1, 1}
    (6) a quarter each, {0, 1} (1) half the time."""
    codes, n = iv.object_codes(OBJECTS)
    preds = np.stack([np.full(len(OBJECTS), 10.0), np.full(len(OBJECTS), 20.0)])
    truth = np.full(len(OBJECTS), 14.0)
    assert iv.ensemble_errors(preds, truth).mean() == pytest.approx(1.0)
    samples = iv.resampled_ensemble_means(preds, truth, codes, iv.draw(n))
    assert set(np.round(samples, 9)) == {1.0, 4.0, 6.0}
    assert np.mean(samples == 1.0) == pytest.approx(0.5, abs=0.05)
    assert np.mean(samples == 4.0) == pytest.approx(0.25, abs=0.05)
    # one seed: the plain resampled mean of its errors
    one = iv.resampled_ensemble_means(preds[:1], truth, codes, iv.draw(n))
    assert np.allclose(one, iv.resampled_means(np.abs(preds[0] - truth), codes, iv.draw(n)))


def test_a_ratio_interval_is_taken_on_its_logarithm() -> None:
    """Resampled ratios spread over 0.2-1.4 about 0.6 (skewed): the log interval stays above
    zero and reaches farther up than down; the symmetric widening went below zero."""
    rng = np.random.default_rng(5)
    ratios = np.exp(rng.normal(np.log(0.6), 0.45, 2000))
    lo, hi = iv.interval(ratios, 3, log=True) or (0.0, 0.0)
    assert 0 < lo < 0.6 < hi and hi - 0.6 > 0.6 - lo
    sym = iv.interval(ratios, 3)
    assert sym is not None and sym[0] < 0


def test_a_p_value_is_the_level_at_which_the_interval_reaches_the_line() -> None:
    rng = np.random.default_rng(6)
    for samples, log, line in (
        (rng.normal(-2.0, 1.0, 2000), False, 0.0),
        (rng.normal(3.0, 2.0, 2000), False, 0.5),
        (np.exp(rng.normal(np.log(0.4), 0.3, 2000)), True, 0.5),
    ):
        p = iv.p_value(samples, 9, line, log=log)
        assert p is not None and 0 < p < 1
        lo, hi = iv.interval(samples, 9, level=1 - p, log=log) or (0.0, 0.0)
        assert min(abs(lo - line), abs(hi - line)) < 1e-9  # touches the line there
        wider = iv.interval(samples, 9, level=1 - p * 0.9, log=log)  # reaches past the line
        assert wider is not None and wider[0] < line < wider[1]
        narrower = iv.interval(samples, 9, level=1 - p * 1.1, log=log)  # stops short of it
        assert narrower is not None and not (narrower[0] <= line <= narrower[1])


def test_equivalence_needs_the_interval_inside_the_margin() -> None:
    rng = np.random.default_rng(7)
    near = rng.normal(0.3, 0.4, 2000)  # straddles 0, well inside +-2.8
    wide = rng.normal(0.3, 3.0, 2000)  # straddles 0 and the margin
    t = iv.Test.of("difference", 0.3, near, 9, 0.0, 2.8)
    assert t.verdict() == iv.EQUIVALENT and t.p is not None and t.p > 0.05
    assert iv.Test.of("difference", 0.3, wide, 9, 0.0, 2.8).verdict() == iv.UNRESOLVED
    assert iv.Test.of("difference", 0.3, near, 9, 0.0).verdict() == iv.UNRESOLVED  # no margin
    far = rng.normal(-5.0, 0.4, 2000)  # below the line: holds before it is "equivalent"
    assert iv.Test.of("difference", -5.0, far, 9, 0.0, 2.8).verdict() == iv.HOLDS
