"""The evaluation report: Tables I and II beside the paper's numbers, findings, Fig. 6.

Input is plain numbers (see `Results`) and their bootstrap resamples; this module computes no
metric: it renders them, and decides each finding from its interval (`swingctl.learn.intervals`).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swingctl.learn import intervals as iv

SPLITS = ("seen", "unseen")
TABLE1_ROWS = ("random", "none", "pp", "tilt", "shake", "combined", "noise-floor")
TABLE2_ROWS = ("random", "tilt", "shake", "combined", "end-to-end")
TABLE2_COLS = ("friction_acc", "mass_kg", "com_m", "moi_kgm2")

# The paper's Table I (deg) and Table II (friction accuracy 0-1, errors on a 0-1 scale).
PAPER_TABLE1: dict[str, dict[str, float | None]] = {
    "seen": {
        "random": 66.7,
        "none": 25.4,
        "pp": 11.0,
        "tilt": 13.3,
        "shake": 10.9,
        "combined": 10.2,
        "noise-floor": None,
    },
    "unseen": {
        "random": 66.7,
        "none": 26.8,
        "pp": 18.5,
        "tilt": 17.6,
        "shake": 15.0,
        "combined": 12.9,
        "noise-floor": None,
    },
}
PAPER_TABLE2: dict[str, dict[str, tuple[float, float, float, float]]] = {
    "seen": {
        "random": (0.333, 0.333, 0.333, 0.333),
        "tilt": (0.896, 0.101, 0.150, 0.090),
        "shake": (0.969, 0.121, 0.203, 0.184),
        "combined": (0.948, 0.085, 0.135, 0.112),
        "end-to-end": (0.989, 0.078, 0.083, 0.056),
    },
    "unseen": {
        "random": (0.333, 0.333, 0.333, 0.333),
        "tilt": (0.756, 0.184, 0.086, 0.141),
        "shake": (0.901, 0.263, 0.125, 0.233),
        "combined": (0.939, 0.200, 0.099, 0.117),
        "end-to-end": (0.954, 0.073, 0.110, 0.095),
    },
}


@dataclass
class Results:
    """What the evaluation measured. Missing runs are simply absent from the dicts."""

    table1: dict[str, dict[str, float]] = field(default_factory=dict)  # split -> row -> MAE
    table2: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    split_sizes: dict[str, dict[str, int]] = field(default_factory=dict)
    diagnostics: dict[str, float] = field(default_factory=dict)  # what explains a finding
    seed_mae: dict[str, dict[str, float]] = field(default_factory=dict)  # split/row -> seed -> MAE
    # the same runs' error on their validation trials (training objects): `learned_nothing`
    seed_val_mae: dict[str, dict[str, float]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    scale: dict[str, Any] = field(default_factory=dict)  # trials per object, combined's epochs
    # split -> Table I row -> (B,) MAE over each bootstrap resample of the test objects (the
    # same resamples for every row of a split: paired); not written to report.json
    resamples: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    # split -> Table II model -> column -> (B,), the same resamples
    table2_resamples: dict[str, dict[str, dict[str, np.ndarray]]] = field(default_factory=dict)
    training_seeds: dict[str, int] = field(default_factory=dict)  # "split/row" -> seeds resampled


# Below these, a run shows that the pipeline works, not whether the paper's claims hold. The
# trials per object need no line of their own: each claim's interval resamples whole objects,
# so an object's mean carries the spread of its trials (a 20-trial line, drawn before the
# findings came from intervals, flagged the 15-trial quick recipe that its intervals resolve).
MIN_UNSEEN_OBJECTS = 2
MIN_TRAIN_OBJECTS = 8


def too_small(r: Results) -> list[str]:
    """Why this run is too small to test the paper's claims (empty: it is big enough)."""
    why = []
    unseen = r.split_sizes.get("unseen", {})
    n_test, n_train = unseen.get("test_objects"), unseen.get("train_objects")
    if n_test is not None and n_test < MIN_UNSEEN_OBJECTS:
        why.append(f"{n_test} unseen test object (a claim about new objects needs several)")
    if n_train is not None and n_train < MIN_TRAIN_OBJECTS:
        why.append(f"{n_train} training objects on the unseen split (too few to interpolate)")
    return why


def still_improving(r: Results) -> str | None:
    """A note when combined-unseen stopped at its epoch limit while still improving: a budget
    to know of, not a reason the run is too small (the paper recipe's 60 epochs end so)."""
    ep, best = r.scale.get("combined_unseen_epochs"), r.scale.get("combined_unseen_best_epoch")
    cap = r.scale.get("combined_unseen_max_epochs")
    if ep is not None and ep == cap and best is not None and best >= ep - 1:
        return f"combined-unseen trained its {ep} epochs and was still improving at the last"
    return None


def md_row(*cells: object) -> str:
    """One row of a markdown table."""
    return "| " + " | ".join(f"{c}" for c in cells) + " |"


def _get(d: Any, *keys: str) -> float | None:
    """`d[k0][k1]...`, None where a level is missing or not a table."""
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


# The `_why_*` helpers give, where a claim fails, the measured numbers that bear on it; what
# they mean for this simulation is discussed in docs/results.md, not here.


def _why_pp(r: Results) -> str:
    share = r.diagnostics.get("trial_state_share")
    if share is None or not np.isfinite(share):
        return ""
    # With the scatter's share s known exactly, its standard deviation (and so an error that
    # follows it) shrinks by 1 - sqrt(1 - s): what touch could gain over pp from the state;
    # the specimen's own deviations from its drawing (object by object) come on top.
    gain = 1.0 - np.sqrt(1.0 - min(max(share, 0.0), 1.0))
    why = (
        f"the per-trial state (grasp offset, contact friction) explains {share:.1%} of the "
        f"trials' scatter about their object's mean curve: read perfectly, {gain:.0%} off the "
        "error, besides what each specimen differs from its drawing"
    )
    comb = r.table2.get("unseen", {}).get("combined")
    if comb:
        why += (
            f"; combined's Table II: mass to {comb['mass_kg']:.3f} and centre of mass to "
            f"{comb['com_m']:.3f} of their ranges"
        )
    return why


def _why_floor(r: Results) -> str:
    u = r.table1.get("unseen", {})
    pp, floor = u.get("pp"), u.get("noise-floor")
    if pp is None or not floor:
        return ""
    return f"pp, given the nominal properties, is {pp / floor:.2f}x the floor on unseen objects"


def _why_tilt(r: Results) -> str:
    u = r.table1.get("unseen", {})
    tilt, none = u.get("tilt"), u.get("none")
    if tilt is None or none is None:
        return ""
    parts = [f"tilt's unseen error {tilt:.1f} vs none's {none:.1f} deg"]
    slopes = {k[len("com_slope_") :]: v for k, v in r.diagnostics.items() if "com_slope_" in k}
    if slopes:
        per = ", ".join(f"{k} {v:+.1f}" for k, v in sorted(slopes.items()))
        parts.append(
            f"deg of final angle per 10 mm of centre of mass at a fixed width, training "
            f"objects: {per}"
        )
    lin = [r.diagnostics.get(f"tilt_linear_{p}") for p in ("mass_kg", "com_m")]
    if None not in lin:
        parts.append(
            f"a linear fit of the referenced fields' mean shear and torsion, each training "
            f"object left out in turn, gives mass to {lin[0]:.3f} and centre of mass to "
            f"{lin[1]:.3f} of their ranges"
        )
    return "; ".join(parts)


@dataclass(frozen=True)
class AngleClaim:
    """One of the paper's Table I claims on the unseen split: `statistic` ("a / b" or "a - b"
    of two rows) lies below `line`; `why` gives the measured numbers that bear on it where it
    is not held."""

    text: str
    statistic: str
    line: float
    why: Callable[[Results], str] | None = None
    margin: float | None = None  # equivalent where the interval lies within line +- margin

    @property
    def kind(self) -> iv.Kind:
        return "ratio" if " / " in self.statistic else "difference"

    @property
    def rows(self) -> tuple[str, str]:
        a, b = self.statistic.split(" / " if self.kind == "ratio" else " - ")
        return a, b


# Combined and pp (or an action alone) are equivalent where their difference lies within
# this of zero: half the paper's combined-pp gain (18.5 - 12.9 = 5.6 deg unseen), so a gain
# that small would not carry the paper's claim that touch beats the drawing (decided before
# the decisive recipe's data existed: docs/preregistration.md).
EQUIVALENCE_DEG = 2.8

ANGLE_CLAIMS = (
    AngleClaim("Touch beats no touch: Combined's unseen error below None's", "combined - none", 0),
    AngleClaim("Combined unseen error is at most half of None's", "combined / none", 0.5),
    AngleClaim("Tilt unseen error is at most 0.75x None's", "tilt / none", 0.75, _why_tilt),
    AngleClaim("Combined beats Tilt, unseen", "combined - tilt", 0, margin=EQUIVALENCE_DEG),
    AngleClaim("Combined beats Shake, unseen", "combined - shake", 0, margin=EQUIVALENCE_DEG),
    AngleClaim(
        "Combined beats PP (nominal properties), unseen", "combined - pp", 0, _why_pp,
        EQUIVALENCE_DEG,
    ),
    AngleClaim(
        "Combined unseen error is within 1.5x the noise floor", "combined / noise-floor", 1.5,
        _why_floor,
    ),
)  # fmt: skip


# A model within this fraction of none's validation error has not left the width-only
# solution: none's own seeds differ by 1-2 % (32.6-33.0, 31.6-32.0 and 29.7-30.2° on the
# sister grids' validation objects, benchmarks/sister_grid*.toml), and a shake model stuck on
# that plateau came 0.3° below none's by chance (docs/first-hour.md).
LEARNED_MARGIN = 0.05


def learned(val_mae: float, none_val_mae: float) -> bool:
    """Whether a model's validation error shows it learned from its input, not the width alone."""
    return val_mae < (1 - LEARNED_MARGIN) * none_val_mae


def learned_nothing(r: Results, row: str) -> str:
    """Why a learned row's comparisons say nothing of its input, or "" where they do.

    A model whose validation error (on training objects, never the test objects) is not below
    none's, the width alone, by LEARNED_MARGIN, for every training seed, has learned nothing
    from its input: comparing it with another model tests its training, not what its
    exploration reveals. At the quick recipe's size shake's training does so in most seeds,
    and then "combined beats shake" held or not by whether one of its two seeds trained
    (docs/first-hour.md). Where one seed learned, its interval over the seeds decides."""
    own, none = r.seed_val_mae.get(f"unseen/{row}", {}), r.seed_val_mae.get("unseen/none", {})
    if row == "none" or not own or not none:
        return ""
    base = float(np.mean(list(none.values())))
    if any(learned(mae, none.get(seed, base)) for seed, mae in own.items()):
        return ""
    each = ", ".join(f"{mae:.1f}" for mae in own.values())
    return (
        f"{row} learned nothing beyond the width (validation {each} deg, not "
        f"{LEARNED_MARGIN:.0%} below none's {base:.1f}): this tests its training, not its input"
    )


def _untrained(
    r: Results, text: str, rows: tuple[str, ...], evidence: str, parts: list[dict]
) -> dict | None:
    """The claim's finding where one of its rows learned nothing: unresolved, whatever its
    parts' intervals say (they are kept as measured), with those rows (`idle`); else None."""
    idle = {row: w for row in rows if (w := learned_nothing(r, row))}
    if not idle:
        return None
    why = "; ".join(idle.values())
    return _finding(text, iv.UNRESOLVED, evidence, why, parts) | {
        "untrained": why,
        "idle": list(idle),
    }


def n_test_objects(r: Results, split: str) -> int:
    return int(r.split_sizes.get(split, {}).get("test_objects", 0))


def _finding(
    text: str, verdict: str, evidence: str, why: str = "", parts: list[dict] | None = None
) -> dict[str, Any]:
    """One claim's line: its verdict, the numbers behind it, and (where it is not held) `why`."""
    return {
        "claim": text,
        "verdict": verdict,
        "holds": iv.as_bool(verdict),
        "evidence": evidence,
        "parts": parts or [],
        "why": why if verdict != iv.HOLDS else "",
    }


def _part(name: str, est: iv.Estimate, line: float, test: iv.Test | None = None) -> dict[str, Any]:
    """One statistic of a claim: its estimate, line and verdict, and the p values that
    Holm's step-down over the family reads (`swingctl.learn.family`)."""
    verdict = iv.verdict(est, line) if test is None else test.verdict()
    return {"statistic": name, **est.as_dict(), "line": line, "verdict": verdict} | (
        {} if test is None else test.as_dict()
    )


def _stated(name: str, est: iv.Estimate, line: float, digits: str, unit: str = "") -> str:
    """'combined / none = 1.07 [0.90, 1.31] (line 0.5)'"""
    point, ci = digits.format(est.point), iv.fmt_interval(est.interval, digits)
    return f"{name} = {point}{unit} {ci} (line {line:g})"


def _angle_finding(r: Results, c: AngleClaim) -> dict[str, Any]:
    u, boot = r.table1.get("unseen", {}), r.resamples.get("unseen", {})
    a, b = c.rows
    if a not in u or b not in u:
        return _finding(c.text, iv.NOT_TESTED, f"needs {a} and {b}")
    points, sa, sb = (u[a], u[b]), boot.get(a), boot.get(b)
    test = None
    if sa is None or sb is None:
        est = iv.Estimate(float(iv.combine(c.kind, *points)), None)
    else:
        n = n_test_objects(r, "unseen")
        est = iv.paired(c.kind, points, (sa, sb), n)
        test = iv.Test.of(c.kind, est.point, iv.combine(c.kind, sa, sb), n, c.line, c.margin)
    parts = [_part(c.statistic, est, c.line, test)]
    verdict = parts[0]["verdict"]
    digits, unit = ("{:.2f}", "") if c.kind == "ratio" else ("{:+.1f}", " deg")
    evidence = _stated(c.statistic, est, c.line, digits, unit)
    if c.margin is not None:
        evidence += f"; equivalence margin +-{c.margin:g}{unit}"
    untrained = _untrained(r, c.text, c.rows, evidence, parts)
    if untrained is not None:
        return untrained
    why = c.why(r) if c.why is not None and verdict != iv.HOLDS else ""
    return _finding(c.text, verdict, evidence, why, parts)


def _table2_estimate(r: Results, col: str) -> tuple[iv.Estimate, iv.Test | None] | None:
    """tilt - shake on one Table II column (unseen), paired over the resampled objects, and
    its test against zero."""
    t2, boot = r.table2.get("unseen", {}), r.table2_resamples.get("unseen", {})
    if "tilt" not in t2 or "shake" not in t2:
        return None
    points = (t2["tilt"][col], t2["shake"][col])
    samples = (boot.get("tilt", {}).get(col), boot.get("shake", {}).get(col))
    if samples[0] is None or samples[1] is None:
        return iv.Estimate(points[0] - points[1], None), None
    n = n_test_objects(r, "unseen")
    est = iv.paired("difference", points, (samples[0], samples[1]), n)
    return est, iv.Test.of("difference", est.point, samples[0] - samples[1], n, 0.0)


def _table2_findings(r: Results) -> list[dict[str, Any]]:
    """Tilt reads mass and centre of mass better than shake; shake reads friction better."""
    mass, com, acc = (_table2_estimate(r, c) for c in ("mass_kg", "com_m", "friction_acc"))
    mass_text = "Tilt beats shake on mass and centre of mass (unseen)"
    fric_text = "Shake beats tilt on friction (unseen)"
    if mass is None or com is None or acc is None:
        return [
            _finding(mass_text, iv.NOT_TESTED, "needs tilt and shake"),
            _finding(fric_text, iv.NOT_TESTED, "needs tilt and shake"),
        ]
    parts = [
        _part("tilt - shake, mass", mass[0], 0.0, mass[1]),
        _part("tilt - shake, com", com[0], 0.0, com[1]),
    ]
    mass_evidence = (
        "0-1 error, "
        + _stated("tilt - shake, mass", mass[0], 0.0, "{:+.3f}")
        + "; "
        + _stated("com", com[0], 0.0, "{:+.3f}")
    )
    t2 = r.table2["unseen"]
    fric_evidence = (
        f"accuracy shake {t2['shake']['friction_acc']:.1%}, tilt {t2['tilt']['friction_acc']:.1%}; "
        + _stated("tilt - shake", acc[0], 0.0, "{:+.1%}")
    )
    fric_parts = [_part("tilt - shake", acc[0], 0.0, acc[1])]  # tilt's accuracy below shake's
    fric = fric_parts[0]["verdict"]
    mass_verdict = iv.all_of([p["verdict"] for p in parts])
    return [
        _untrained(r, mass_text, ("tilt", "shake"), mass_evidence, parts)
        or _finding(mass_text, mass_verdict, mass_evidence, _why_tilt(r), parts),
        _untrained(r, fric_text, ("tilt", "shake"), fric_evidence, fric_parts)
        or _finding(fric_text, fric, fric_evidence, parts=fric_parts),
    ]


def findings(r: Results) -> list[dict[str, Any]]:
    """Each of the paper's claims on the unseen split: `holds` or `fails` where its 95 %
    interval lies wholly on one side of the claim's line, `unresolved at this size` where it
    straddles it (or the test objects are too few for one), `not tested` where a run is missing."""
    return [_angle_finding(r, c) for c in ANGLE_CLAIMS] + _table2_findings(r)


def findings_basis(r: Results) -> dict[str, Any]:
    """What the findings rest on: the unseen split's test objects and trials, its training
    objects, each learned row's training seeds, the resamples and the level."""
    sizes = r.split_sizes.get("unseen", {})
    resamples = len(next(iter(r.resamples.get("unseen", {}).values()), ()))
    seeds = {
        row: r.training_seeds[f"unseen/{row}"]
        for row in TABLE1_ROWS
        if f"unseen/{row}" in r.training_seeds and row not in ("random", "noise-floor")
    }
    n_objects, trials = sizes.get("test_objects", 0), sizes.get("test", 0)
    few = f" (below {iv.MIN_OBJECTS} objects: no interval)" if n_objects < iv.MIN_OBJECTS else ""
    each = ", ".join(f"{row} {k}" for row, k in seeds.items())
    text = (
        f"{n_objects} unseen test object{'s' * (n_objects != 1)} ({trials} trials){few}, "
        f"{sizes.get('train_objects', 0)} training objects; training seeds: {each or 'none'}; "
        f"{iv.LEVEL:.0%} intervals from {resamples} bootstrap resamples of the test objects"
        + (" and of the training seeds" if max(seeds.values(), default=1) > 1 else "")
    )
    return {
        "test_objects": n_objects,
        "test_trials": trials,
        "train_objects": sizes.get("train_objects", 0),
        "training_seeds": seeds,
        "resamples": resamples,
        "level": iv.LEVEL,
        "text": text,
    }


def pp_seen_to_unseen(r: Results) -> dict[str, Any] | None:
    """pp's unseen error minus its seen error, with an interval (the splits' objects are
    resampled independently): the paper's pp loses 7.5 deg on new objects (11.0 -> 18.5)."""
    seen, unseen = r.table1.get("seen", {}).get("pp"), r.table1.get("unseen", {}).get("pp")
    if seen is None or unseen is None:
        return None
    a, b = r.resamples.get("unseen", {}).get("pp"), r.resamples.get("seen", {}).get("pp")
    n = min(n_test_objects(r, "seen"), n_test_objects(r, "unseen"))
    est = (
        iv.Estimate(unseen - seen, None)
        if a is None or b is None
        else iv.paired("difference", (unseen, seen), (a, b), n)
    )
    paper = PAPER_TABLE1["unseen"]["pp"] - PAPER_TABLE1["seen"]["pp"]  # type: ignore[operator]
    text = (
        f"pp, seen {seen:.1f} -> unseen {unseen:.1f} deg: "
        f"{est.point:+.1f} {iv.fmt_interval(est.interval, '{:+.1f}')} deg (paper {paper:+.1f})"
    )
    return {"statistic": "pp unseen - seen", **est.as_dict(), "paper": paper, "text": text}


def table1_intervals(r: Results) -> dict[str, dict[str, list[float] | None]]:
    """split -> Table I row -> its 95 % interval (None where it has none)."""
    out: dict[str, dict[str, list[float] | None]] = {}
    for s, rows in r.table1.items():
        boot, n = r.resamples.get(s, {}), n_test_objects(r, s)
        out[s] = {}
        for name in rows:
            got = iv.interval(boot[name], n, iv.ERROR) if name in boot else None
            out[s][name] = None if got is None else [*got]
    return out


def table2_intervals(r: Results) -> dict[str, dict[str, dict[str, list[float] | None]]]:
    """split -> Table II model -> column -> its 95 % interval (None where it has none)."""
    out: dict[str, dict[str, dict[str, list[float] | None]]] = {}
    for s, models in r.table2_resamples.items():
        n = n_test_objects(r, s)
        out[s] = {}
        for model, cols in models.items():
            out[s][model] = {}
            for col, samples in cols.items():
                got = iv.interval(samples, n, iv.RATE if col == "friction_acc" else iv.ERROR)
                out[s][model][col] = None if got is None else [*got]
    return out


def _fmt(x: float | None, pct: bool = False) -> str:
    if x is None:
        return "-"
    return f"{x:.1%}" if pct else f"{x:.3f}" if abs(x) < 1 else f"{x:.1f}"


def _interval_cells(prefix: str, got: list[float] | None) -> dict[str, float | None]:
    """A 95 % interval as two flat columns (CSV-friendly): PREFIX_ci_low, PREFIX_ci_high."""
    lo, hi = got if got is not None else (None, None)
    return {f"{prefix}_ci_low": lo, f"{prefix}_ci_high": hi}


def table1_rows(r: Results) -> list[dict[str, Any]]:
    rows = []
    cis = table1_intervals(r)
    for name in TABLE1_ROWS:
        row: dict[str, Any] = {"variant": name}
        for s in SPLITS:
            row[f"{s}_mae_deg"] = _get(r.table1, s, name)
            row |= _interval_cells(f"{s}_mae_deg", cis.get(s, {}).get(name))
            row[f"{s}_paper_deg"] = PAPER_TABLE1[s][name]
        rows.append(row)
    return rows


def table2_rows(r: Results) -> list[dict[str, Any]]:
    rows = []
    cis = table2_intervals(r)
    for s in SPLITS:
        for name in TABLE2_ROWS:
            row: dict[str, Any] = {"split": s, "model": name}
            paper = PAPER_TABLE2[s][name]
            for i, col in enumerate(TABLE2_COLS):
                row[col] = _get(r.table2, s, name, col)
                row |= _interval_cells(col, cis.get(s, {}).get(name, {}).get(col))
                row[f"{col}_paper"] = paper[i]
            rows.append(row)
    return rows


def _cell(row: dict[str, Any], key: str, paper: float | None, pct: bool = False) -> str:
    """'45.5 [40.1, 50.2] (12.9)': ours, its interval where it has one, the paper's."""
    lo, hi = row[f"{key}_ci_low"], row[f"{key}_ci_high"]
    ci = "" if lo is None else f" [{_fmt(lo, pct)}, {_fmt(hi, pct)}]"
    return f"{_fmt(row[key], pct)}{ci} ({_fmt(paper, pct)})"


def _findings_lines(r: Results) -> list[str]:
    lines = ["", "## Findings", "", f"Resting on {findings_basis(r)['text']}.", ""]
    lines.append(
        "A claim **holds** (or **fails**) where its interval lies wholly on its side of the "
        "line (or wholly beyond it), is **equivalent** where it has a margin and the interval "
        "lies within it, and is **unresolved at this size** otherwise. `reproduce` decides "
        "them again with Holm's correction over the run's family of claims."
    )
    lines.append("")
    for f in findings(r):
        lines.append(f"- {f['claim']}: **{f['verdict']}** ({f['evidence']})")
        if f["why"]:
            lines.append(f"  - measured: {f['why']}")
    pp = pp_seen_to_unseen(r)
    if pp is not None:
        lines += ["", f"Diagnostic: {pp['text']}."]
    return lines


def markdown(r: Results, figure: str | None) -> str:
    lines = ["# swingctl evaluation", ""]
    small = too_small(r)
    if small:
        lines += [
            "> **Too small to test the paper's claims**: " + "; ".join(small) + ". The numbers "
            "below show that the pipeline runs, not whether the claims hold: run "
            "`recipes/quick.toml` (minutes) or `recipes/paper.toml` for that.",
            "",
        ]
    note = still_improving(r)
    if note:
        lines += [f"> Note: {note}; more `[train] epochs` may lower its error.", ""]
    lines += [
        "## Table I: final-angle error (MAE, degrees; 95 % interval in square brackets; paper "
        "in parentheses)",
        "",
        md_row("split", *TABLE1_ROWS),
        "|---" * (len(TABLE1_ROWS) + 1) + "|",
    ]
    rows = table1_rows(r)
    for s in SPLITS:
        cells = [_cell(row, f"{s}_mae_deg", row[f"{s}_paper_deg"]) for row in rows]
        lines.append(md_row(s, *cells))
    lines += [
        "",
        "noise-floor: per object, a leave-one-out local-linear smooth of angle on width "
        "(an oracle that knows each object's mean response); the paper reports none.",
        "",
    ]
    seeded = {k: v for k, v in r.seed_mae.items() if len(v) > 1}
    if seeded:
        each = "; ".join(
            f"{k}: " + ", ".join(f"seed {seed} {mae:.1f}" for seed, mae in v.items())
            for k, v in seeded.items()
        )
        lines += [
            f"By training seed: {each}. Table I shows the error of their ensemble (the mean "
            "of the seeds' predictions); its interval also resamples the seeds.",
            "",
        ]
    lines += [
        "## Table II: disentanglement (friction accuracy; 0-1 normalised error)",
        "",
        "| split | model | friction | mass | com | moi |",
        "|---|---|---|---|---|---|",
    ]
    for row in table2_rows(r):
        cells = [_cell(row, c, row[c + "_paper"], c == "friction_acc") for c in TABLE2_COLS]
        lines.append(md_row(row["split"], row["model"], *cells))
    lines += _findings_lines(r)
    if r.split_sizes:
        lines += ["", "## Splits", ""]
        for s, sizes in r.split_sizes.items():
            lines.append(f"- {s}: " + ", ".join(f"{k} {v}" for k, v in sizes.items()))
    if figure:
        lines += ["", "## Fig. 6", "", f"![Fig. 6]({figure})"]
    if r.notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in r.notes]
    return "\n".join(lines) + "\n"


def _csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def write_report(r: Results, out: Path, figure: str | None) -> dict[str, Any]:
    """Write report.md, table1.csv, table2.csv and report.json into `out`; return the JSON."""
    out.mkdir(parents=True, exist_ok=True)
    _csv(out / "table1.csv", table1_rows(r))
    _csv(out / "table2.csv", table2_rows(r))
    resampled = ("resamples", "table2_resamples")  # thousands of numbers: the intervals say it
    payload = {
        **{k: v for k, v in asdict(r).items() if k not in resampled},
        "table1_rows": table1_rows(r),
        "table2_rows": table2_rows(r),
        "table1_intervals": table1_intervals(r),
        "table2_intervals": table2_intervals(r),
        "findings": findings(r),
        "findings_basis": findings_basis(r),
        "pp_seen_to_unseen": pp_seen_to_unseen(r),
        "figure": figure,
        "too_small": too_small(r),
        "still_improving": still_improving(r),
    }
    (out / "report.json").write_text(json.dumps(payload, indent=2) + "\n")
    (out / "report.md").write_text(markdown(r, figure))
    return payload


def figure6(
    path: Path,
    scores: np.ndarray,
    objects: np.ndarray,
    widths: np.ndarray,
    angles: np.ndarray,
    explained: np.ndarray,
    curves: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
) -> Any:
    """(a) PCA of the combined embedding of unseen test trials, one colour per object, with a
    legend; (b) width vs final angle: each object's measured trials as dots and, where `curves`
    gives it (object -> (widths, predicted angles)), the model's predicted curve as a line of
    the same colour, as the paper's Fig. 6b pairs them. Returns the figure (for tests)."""
    # The object API with the Agg canvas: no pyplot, so no global backend switch for callers.
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.ticker import MaxNLocator

    fig = Figure(figsize=(12, 5))
    FigureCanvasAgg(fig)
    a, b = fig.subplots(1, 2)
    colours = colormaps["tab10"]
    for k, name in enumerate(sorted(set(objects.tolist()))):
        m = objects == name
        label = f"{k + 1}: {name}"
        a.scatter(scores[m, 0], scores[m, 1], s=14, color=colours(k % 10), label=label)
        b.scatter(widths[m], angles[m], s=14, color=colours(k % 10), label=label)
        if curves and name in curves:
            grid, pred = curves[name]
            b.plot(grid, pred, color=colours(k % 10), linewidth=1.6)
    ev = [f"{100 * e:.0f}%" for e in explained] + ["-", "-"]
    a.set(title="(a) combined embedding, PCA", xlabel=f"PC1 ({ev[0]})", ylabel=f"PC2 ({ev[1]})")
    b.set(title="(b) unseen test trials", xlabel="gripper width (mm)", ylabel="final angle (deg)")
    for ax in (a, b):  # few, short tick labels: they never collide
        ax.xaxis.set_major_locator(MaxNLocator(nbins=5))
        ax.yaxis.set_major_locator(MaxNLocator(nbins=6))
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
    a.legend(fontsize=7, loc="best", title="object", title_fontsize=7)
    kinds = [
        Line2D([], [], marker="o", linestyle="", color="grey", label="measured"),
        Line2D([], [], color="grey", label="predicted (combined)"),
    ]
    b.legend(handles=kinds if curves else kinds[:1], fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return fig
