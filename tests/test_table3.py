"""Table III's summary against a hand computation on a few swings."""

from __future__ import annotations

import pytest

from swingctl.table3 import markdown, summarise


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
    assert s["checks"] == {
        "combined <= half of none": True,  # 14.0 vs 40.0 / 2
        "combined <= 1.3x its Table I unseen error": False,  # 14.0 vs 13.0
    }
    why = s["why"]["combined <= 1.3x its Table I unseen error"]
    assert "180 deg target costs most (30.0 deg)" in why and "6.0 deg, 0.60x" in why
    assert summarise(ROWS, {"combined": 20.0})["why"] == {}  # the check holds: nothing to explain
    table = markdown(s)
    assert "| 45 | 6.0 | 25.0 |" in table and "| 180 | 30.0 | 55.0 |" in table


def test_reachable_and_unreachable_targets_are_counted_per_target_and_object():
    from swingctl.deployment import BEYOND_DATA, BEYOND_MODEL

    rows = [
        swing("combined/closest", "a", 45, 4.0),
        swing("combined/closest", "a", 180, 40.0) | {"reachable": False},
        swing("combined/closest", "b", 45, 6.0),
        swing("combined/closest", "b", 180, 20.0),
    ]
    rows[1]["unreachable_because"] = BEYOND_DATA
    rows.append(
        swing("combined/closest", "b", 135, 30.0)
        | {"reachable": False, "unreachable_because": BEYOND_MODEL}
    )
    c = summarise(rows)["methods"]["combined/closest"]
    assert c["mean_error_deg"] == pytest.approx((4 + 40 + 6 + 20 + 30) / 5)
    assert c["mean_error_reachable_deg"] == pytest.approx((4 + 6 + 20) / 3)
    assert c["unreachable"] == 2 and c["unreachable_beyond_data"] == 1
    t180 = c["per_target_reach"]["180"]
    assert (t180["reachable"], t180["unreachable"], t180["beyond_data"]) == (1, 1, 1)
    assert t180["mean_error_deg"] == pytest.approx(30.0)
    assert t180["mean_error_reachable_deg"] == pytest.approx(20.0)
    b = c["per_object_reach"]["b"]
    assert (b["reachable"], b["unreachable"], b["beyond_model"]) == (2, 1, 1)
    table = markdown(summarise(rows))
    assert "combined/closest 2 of 5 swings (1 beyond what the training data reached" in table
    assert "| mean over reachable targets | 10.0 |" in table
    assert "| 180 | 20.0 (1/2) |" in table and "| a | 4.0 (1/2) |" in table
