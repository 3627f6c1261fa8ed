"""The verdicts of a recipe's family of claims: each raw (its own 95 % interval) and adjusted by
Holm's step-down over the family, so that testing many claims at once does not make one of
them come out by chance (docs/preregistration.md fixes the family and this rule).

Holm (1979): order the claims by p value; the j-th (from 0) of m is decided at level
alpha / (m - j) if every claim before it was; the first that is not stops the descent. Here a
claim is decided at a level where its interval at that level (`intervals.interval`) excludes
its line (holds or fails) or lies within its margin (equivalent): `intervals.Test`. A claim
whose model learned nothing stays unresolved whatever its interval, and counts in m.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from swingctl.learn import intervals as iv

ALPHA = 1 - iv.LEVEL  # the family's error rate


@dataclass(frozen=True)
class Claim:
    """One claim of the family: what it says, its test, and why it cannot be decided ("" if
    nothing stops it)."""

    text: str
    test: iv.Test | None
    blocked: str = ""

    def verdict(self, alpha: float = ALPHA) -> str:
        if self.blocked or self.test is None:
            return iv.UNRESOLVED
        return self.test.verdict(alpha)

    @property
    def p(self) -> float:
        return 1.0 if self.blocked or self.test is None else self.test.p_decided


def holm(claims: list[Claim], alpha: float = ALPHA) -> list[dict[str, Any]]:
    """Each claim's raw verdict (at alpha), its Holm-adjusted verdict, its adjusted p value
    and which rule decided it; in the claims' order."""
    m = len(claims)
    order = sorted(range(m), key=lambda i: claims[i].p)
    adjusted = [iv.UNRESOLVED] * m
    adjusted_p = [1.0] * m
    running, descending = 0.0, True
    for j, i in enumerate(order):
        running = max(running, min(1.0, (m - j) * claims[i].p))
        adjusted_p[i] = running
        if descending:
            got = claims[i].verdict(alpha / (m - j))
            descending = got != iv.UNRESOLVED
            adjusted[i] = got
    return [
        {
            "claim": c.text,
            "raw": c.verdict(alpha),
            "adjusted": adjusted[i],
            "p": None if c.test is None or c.blocked else c.p,
            "p_adjusted": None if c.test is None or c.blocked else adjusted_p[i],
            "rule": _rule(c, adjusted[i]),
        }
        for i, c in enumerate(claims)
    ]


def _rule(c: Claim, adjusted: str) -> str:
    if c.blocked:
        return c.blocked
    if c.test is None:
        return "no interval (too few objects)"
    if adjusted == iv.EQUIVALENT:
        return f"Holm: its interval lies within +-{c.test.margin:g} of the line"
    if adjusted in (iv.HOLDS, iv.FAILS):
        return "Holm: its interval excludes the line"
    return "Holm: its interval, widened for the family, reaches the line"


def from_finding(f: dict[str, Any]) -> Claim | None:
    """A report finding (`report.findings`) as a claim of the family; None where it was not
    tested. A claim of several parts holds where all hold (its p: the largest), fails where
    one fails (the smallest p among those pointing so)."""
    if f["verdict"] == iv.NOT_TESTED:
        return None
    idle = f.get("idle", [])
    blocked = f"learned nothing: {', '.join(idle)}" if idle else ""
    tests = [_test(p) for p in f["parts"]]
    if not tests or any(t is None for t in tests):
        return Claim(f["claim"], None, blocked)
    got = [t for t in tests if t is not None]
    failing = [t for t in got if t.direction == iv.FAILS]
    if len(got) == 1:
        test = got[0]
    elif failing:
        test = min(failing, key=lambda t: t.p if t.p is not None else 1.0)
    else:
        test = iv.Test(iv.HOLDS, max(t.p if t.p is not None else 1.0 for t in got))
    return Claim(f["claim"], test, blocked)


def from_check(name: str, test: dict[str, Any] | None) -> Claim:
    """A Table III check (`deploy.table3.summarise`'s `check_tests`) as a claim."""
    return Claim(f"Table III: {name}", _test(test))


def _test(d: dict[str, Any] | None) -> iv.Test | None:
    if not d or d.get("p") is None:
        return None
    return iv.Test(d["direction"], d["p"], d.get("p_equivalent"), d.get("margin"))


def family(findings: list[dict[str, Any]], check_tests: dict[str, Any]) -> list[dict[str, Any]]:
    """The family of a run: its findings that were tested and its Table III checks, decided
    together."""
    claims = [c for c in (from_finding(f) for f in findings) if c is not None]
    claims += [from_check(name, t) for name, t in check_tests.items()]
    return holm(claims)
