"""Holm's step-down over a family of claims: known p values give known decisions."""

from __future__ import annotations

import pytest

from swingctl.learn import family as fam
from swingctl.learn import intervals as iv


def claim(p: float, direction: str = iv.HOLDS, blocked: str = "") -> fam.Claim:
    return fam.Claim(f"p={p}", iv.Test(direction, p), blocked)


def test_holm_steps_down_and_stops_at_the_first_it_cannot_decide() -> None:
    # m = 4: thresholds 0.0125, 0.0167, 0.025, 0.05 in order of p
    got = fam.holm([claim(0.010), claim(0.030, iv.FAILS), claim(0.015), claim(0.040)])
    assert [g["raw"] for g in got] == [iv.HOLDS, iv.FAILS, iv.HOLDS, iv.HOLDS]
    assert [g["adjusted"] for g in got] == [iv.HOLDS, iv.UNRESOLVED, iv.HOLDS, iv.UNRESOLVED]
    # the adjusted p values: 4 x 0.010, max(0.040, 3 x 0.015), max(., 2 x 0.030), ...
    assert [g["p_adjusted"] for g in got] == pytest.approx([0.040, 0.060, 0.045, 0.060])
    for g in got:
        assert (g["adjusted"] != iv.UNRESOLVED) == (g["p_adjusted"] < 0.05)


def test_a_blocked_claim_counts_in_the_family_but_is_never_decided() -> None:
    alone = fam.holm([claim(0.03)])
    assert alone[0]["adjusted"] == iv.HOLDS
    beside = fam.holm([claim(0.03), claim(0.0001, blocked="shake learned nothing")])
    assert beside[1]["raw"] == beside[1]["adjusted"] == iv.UNRESOLVED
    assert beside[1]["rule"] == "shake learned nothing"
    assert beside[0]["adjusted"] == iv.UNRESOLVED  # 0.03 > 0.05 / 2: the family is two


def test_equivalence_is_decided_in_the_same_descent() -> None:
    eq = fam.Claim("combined - pp", iv.Test(iv.HOLDS, 0.6, p_equivalent=0.001, margin=2.8))
    got = fam.holm([eq, claim(0.02)])
    assert got[0]["adjusted"] == iv.EQUIVALENT and "2.8" in got[0]["rule"]
    assert got[1]["adjusted"] == iv.HOLDS  # second at 0.05 / 1


def test_a_claim_of_parts_holds_on_its_weakest_part_and_fails_on_its_strongest() -> None:
    def part(p: float, direction: str) -> dict:
        return {"direction": direction, "p": p, "p_equivalent": None, "margin": None}

    holds = {"claim": "mass and com", "verdict": iv.HOLDS,
             "parts": [part(0.001, iv.HOLDS), part(0.03, iv.HOLDS)]}  # fmt: skip
    c = fam.from_finding(holds)
    assert c is not None and c.test is not None and c.test.p == 0.03
    fails = {"claim": "mass and com", "verdict": iv.FAILS,
             "parts": [part(0.001, iv.HOLDS), part(0.002, iv.FAILS)]}  # fmt: skip
    c = fam.from_finding(fails)
    assert c is not None and c.test is not None and c.test.direction == iv.FAILS
    assert fam.from_finding({"claim": "x", "verdict": iv.NOT_TESTED, "parts": []}) is None
