"""The latency study's summary: where feedback helps, and where it is worse than the open loop,
trial by trial."""

from __future__ import annotations

from typing import Any

import pytest

from swingctl.deploy.latency import markdown, summarise


def swing(k: int, target: float, error: float, latency: float | None) -> dict[str, Any]:
    tag = "table3/combined/closest" if latency is None else f"latency/200Hz/{latency:g}ms/x"
    return {
        "key": f"{tag}/{k}",
        "target_deg": target,
        "error_deg": error,
        "outcome": "ok",
        "latency_ms": latency,
        "rate_hz": None if latency is None else 200.0,
    }


OPEN = [(0, 45.0, 2.0), (1, 45.0, 4.0), (2, 90.0, 10.0), (3, 135.0, 8.0)]


def study(closed: dict[float, list[float]]) -> list[dict[str, Any]]:
    rows = [swing(k, t, e, None) for k, t, e in OPEN]
    for lat, errors in closed.items():
        rows += [swing(k, t, e, lat) for (k, t, _), e in zip(OPEN, errors, strict=True)]
    return rows


def test_the_swings_worse_than_their_open_loop_twin_are_counted_per_target():
    # 0 ms: better on the 90 and 135 deg swings, worse on one 45 deg swing (by 3 deg);
    # 10 ms: worse on both 45 deg swings; 50 ms: the open loop exactly
    rows = study({0.0: [5.0, 4.2, 2.0, 3.0], 10.0: [6.0, 9.0, 10.0, 8.0], 50.0: [2, 4, 10, 8]})
    s = summarise(rows)
    worse = s["worse_than_open_loop"]["200"]
    assert worse["0"] == {"swings": 1, "extra_deg": pytest.approx(3.0), "per_target": {"45": 1}}
    assert worse["10"] == {"swings": 2, "extra_deg": pytest.approx(9.0), "per_target": {"45": 2}}
    assert worse["50"]["swings"] == 0
    assert s["helps_up_to_ms"]["200"] == 0.0
    text = markdown(s)
    assert "it is worse than the open loop at 10 ms" in text
    assert "| 200 | 10 | 2 | 9.0 | 45: 2 |" in text
    assert "| 200 | 50 | 0 | 0.0 | - |" in text
