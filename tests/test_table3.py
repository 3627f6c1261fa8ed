"""Table III's summary against a hand computation on a few swings."""

from __future__ import annotations

import pytest

from swingctl.deploy.table3 import RATIO_CHECK, markdown, summarise


def swing(method: str, obj: str, target: float, error: float, outcome: str = "ok") -> dict:
    return {
        "method": method,
        "object_id": obj,
        "target_deg": target,
        "error_deg": error,
        "outcome": outcome,
        "reachable": True,
    }


ROWS = [
    swing("combined/closest", "a", 45, 4.0),
    swing("combined/closest", "a", 180, 30.0),
    swing("combined/closest", "b", 45, 8.0),
    swing("combined/closest", "b", 180, 90.0, outcome="dropped"),  # counted apart
    swing("none/closest", "a", 45, 20.0),
    swing("none/closest", "a", 180, 60.0),
    swing("none/closest", "b", 45, 30.0),
    swing("none/closest", "b", 180, 50.0),
]


def test_means_per_object_and_target_leave_dropped_swings_out():
    s = summarise(ROWS, {"combined": 10.0})
    c = s["methods"]["combined/closest"]
    assert c["mean_error_deg"] == pytest.approx((4 + 30 + 8) / 3)
    assert c["per_object"] == pytest.approx({"a": 17.0, "b": 8.0})
    assert c["per_target"] == pytest.approx({"45": 6.0, "180": 30.0})
    assert c["dropped"] == 1
    table = markdown(s)
    assert "| 45 | 6.0 | 25.0 |" in table and "| 180 | 30.0 | 55.0 |" in table
    assert "| mean (in hand only) | **14.0** | **40.0** |" in table


def test_a_drop_scores_its_whole_target_so_no_method_gains_by_dropping() -> None:
    # b's 180 deg swing dropped: in hand only, combined reads 14.0; over all swings that swing
    # scores 180, as a swing that never left 0 deg would
    c = summarise(ROWS)["methods"]["combined/closest"]
    assert c["error_all_deg"] == pytest.approx((4 + 30 + 8 + 180) / 4)
    assert c["in_hand_error_deg"] == pytest.approx(14.0) == c["mean_error_deg"]
    # in hand and within 15 deg: a 45 (4.0) and b 45 (8.0); a 180 (30.0) is in hand, off by 30
    assert c["success_rate"] == pytest.approx(2 / 4)
    n = summarise(ROWS)["methods"]["none/closest"]
    assert n["error_all_deg"] == pytest.approx(40.0) and n["success_rate"] == 0.0
    table = markdown(summarise(ROWS))
    assert "| combined/closest | **55.5 [" in table and "| 1 of 4 |" in table


def many_objects(method: str, error: float, drops: int = 0) -> list[dict]:
    """Eight objects x two targets (45, 135): `error` deg off, and 2k more at 135 deg on object
    k; the last `drops` objects' 135 deg swings (the worst ones) dropped."""
    rows = []
    for k in range(8):
        for target, extra in ((45, 0.0), (135, 2.0 * k)):
            dropped = target == 135 and k >= 8 - drops
            rows.append(
                swing(method, f"o{k}", target, error + extra, "dropped" if dropped else "ok")
            )
    return rows


def test_checks_are_decided_by_the_interval_of_the_all_swings_error() -> None:
    # per object, combined errs by 5 + k deg (mean 8.5), none by 30 + k (33.5): a ratio 0.25
    clear = many_objects("combined/closest", 5.0) + many_objects("none/closest", 30.0)
    s = summarise(clear, {"combined": 4.0})
    assert s["checks"]["combined <= half of none"] == "holds"
    assert s["checks"]["combined <= 1.3x its Table I unseen error"] == "fails"  # 8.5 / 4
    assert summarise(clear, {"combined": 20.0})["checks"][RATIO_CHECK] == "holds"  # 8.5 / 20
    assert "0.25 [" in s["check_evidence"]["combined <= half of none"]
    # combined drops the 135 deg swing of four objects: in hand it reads better than before,
    # but those swings score 135 deg each, and the check is no longer held
    dropping = many_objects("combined/closest", 5.0, drops=4) + many_objects("none/closest", 30.0)
    d = summarise(dropping)
    c = d["methods"]["combined/closest"]
    assert c["mean_error_deg"] == pytest.approx(6.0)  # (8 x 5 + 5 + 7 + 9 + 11) / 12
    assert c["error_all_deg"] == pytest.approx((5 + 6 + 7 + 8 + 4 * 70) / 8)
    assert d["checks"]["combined <= half of none"] != "holds"
    assert c["error_all_deg_interval"][0] < c["error_all_deg"] < c["error_all_deg_interval"][1]
    assert summarise(dropping) == d  # a fixed bootstrap seed: the same intervals every time


def test_two_objects_leaning_the_same_way_do_not_decide_a_check() -> None:
    """Ratios 0.30 and 0.45 to none, both below 0.5: the resamples alone span [0.30, 0.45], but
    two objects say little of a third; widened as Student's t would, it straddles 0.5."""
    rows = [swing("none/closest", o, 45, 30.0) for o in ("a", "b")]
    rows += [swing("combined/closest", "a", 45, 9.0), swing("combined/closest", "b", 45, 13.5)]
    s = summarise(rows)
    assert s["checks"]["combined <= half of none"] == "unresolved at this size"
    lo, hi = s["methods"]["combined/closest"]["success_rate_interval"]
    assert (lo, hi) == (1.0, 1.0)  # both in hand within 15 deg; a rate stays within 0-1
