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
