"""Table III: swing-up on the unseen test objects, targets 45/90/135/180 deg, 5 trials each,
for `combined` and for `none` (no exploration), with the paper's closest-prediction rule and,
where an ensemble was trained, the `confident` strategy beside it; and each of combined's
rules again keeping only the widths its drop model says keep the object (`-safe`, the recipe's
`[deploy] max_drop`), with the drop model's calibration on the unseen objects' trials."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from swingctl.common.errors import UserError
from swingctl.common.journal import Journal
from swingctl.config.recipe import Recipe
from swingctl.data.dataset import atomic_write_bytes, write_json, write_rows
from swingctl.deploy import drop
from swingctl.deploy.swing_up import (
    BEYOND_DATA,
    BEYOND_MODEL,
    PAPER_TABLE3_MEAN_DEG,
    TARGETS_DEG,
    deploy_seed,
    load_predictor,
    log_swing,
    reach,
    result_dict,
    swing_up,
)
from swingctl.learn import intervals as iv
from swingctl.learn.report import md_row
from swingctl.learn.train import ENSEMBLE_DIR
from swingctl.record.recording import Recorder
from swingctl.rig.factory import make_backend

RATIO_CHECK = "combined <= 1.3x its Table I unseen error"


CLOSED_LOOP = "closed-loop"  # the method's strategy: the paper's width, then feedback
CLOSED_CHECK = "closed-loop <= half of combined/closest"
SAFE_CHECK = "closest-safe beats closest"  # over all swings, where a drop scores its target
SUCCESS_WITHIN_DEG = 15.0  # a success: in hand and this close to the target (deploy's tolerance)
TABLE3_STREAM = 2  # Table III's object resamples, apart from Table I's (streams 0 and 1)


SAFE = "-safe"  # a rule that keeps the object: its widths first filtered by the drop model
RULES = {
    "closest": "the paper's: the width whose predicted angle is closest to the target",
    "confident": "the width minimising |prediction - target| + risk x the ensemble's spread",
    CLOSED_LOOP: "closest-safe's width, then the recipe's feedback loop re-tightens",
}


def rule_text(strategy: str, max_drop: float) -> str:
    if strategy.endswith(SAFE):
        base = strategy.removesuffix(SAFE)
        return f"only the widths whose predicted P(drop) < {max_drop:g}, then {base}'s rule"
    return RULES[strategy]


def deploy_settings(r: Recipe, strategy: str) -> Any:
    """The recipe's [deploy] with the method's rule: the drop model's threshold for the safe
    rules and the closed loop (which swings the same safe set), none for the paper's."""
    if strategy == CLOSED_LOOP:
        return r.deploy.model_copy(update={"strategy": "closest"})
    safe = strategy.endswith(SAFE)
    return r.deploy.model_copy(
        update={"strategy": strategy.removesuffix(SAFE), "max_drop": r.deploy.max_drop if safe
                else 1.0}
    )  # fmt: skip


def methods(
    runs: Path, closed_loop: bool = False, max_drop: float = 1.0
) -> list[tuple[str, str, Path]]:
    """(label, strategy, run path) for every method whose models are in RUNS; with
    `closed_loop`, the combined model's width with the recipe's feedback loop beside them;
    with `max_drop` under 1, combined's rules again with the drop model's safe widths."""
    found = [
        ("combined", "closest", runs / "combined-unseen"),
        ("none", "closest", runs / "none-unseen"),
        ("combined", "confident", runs / ENSEMBLE_DIR),
    ]
    if max_drop < 1.0:
        found += [
            ("combined", "closest" + SAFE, runs / "combined-unseen"),
            ("combined", "confident" + SAFE, runs / ENSEMBLE_DIR),
        ]
    if closed_loop:
        found.append(("combined", CLOSED_LOOP, runs / "combined-unseen"))
    found = [m for m in found if m[2].exists()]
    if not any(m[0] == "combined" and m[1] == "closest" for m in found):
        raise UserError(
            f"{runs}: no combined-unseen run"
            " (train it: swingctl train ... --variant combined --split unseen)"
        )
    return found


def run_table3(
    r: Recipe,
    runs: Path,
    *,
    trials_per_target: int = 5,
    targets: tuple[float, ...] = TARGETS_DEG,
    recorder: Recorder | None = None,
    on_swing: Callable[[], None] = lambda: None,
    closed_loop: bool = False,
    found: list[tuple[str, str, Path]] | None = None,
    journal: Journal | None = None,
    tag: str = "table3",
) -> list[dict[str, Any]]:
    """Every method (`found`, default: `methods(runs, closed_loop)`) on every unseen object
    and target, `trials_per_target` swings each, with the same seeds for every method.
    A swing the `journal` already holds (key: `tag`, method, swing number) is not run again."""
    objects = [r.object(o) for o in r.splits.unseen_test_objects]
    if not objects:
        raise UserError(f"recipe {r.name!r} names no unseen test objects")
    rows: list[dict[str, Any]] = []
    trial = 0
    with make_backend(r) as backend:
        for label, strategy, path in found or methods(runs, closed_loop, r.deploy.max_drop):
            predictor = load_predictor(path)
            closed = strategy == CLOSED_LOOP
            settings = deploy_settings(r, strategy)
            k = 0  # the same seeds for every method: they face the same objects and noise
            for obj in objects:
                for target in targets:
                    for _ in range(trials_per_target):
                        key = f"{tag}/{label}/{strategy}/{k}"
                        row = journal.get(key) if journal is not None else None
                        if row is None:
                            up = swing_up(
                                backend, r, obj, deploy_seed(r, k), target, predictor, settings,
                                closed,
                            )  # fmt: skip
                            row = result_dict(up, obj, strategy) | {
                                "method": f"{label}/{strategy}",
                                "key": key,
                                "unreachable_because": reach(up, obj, predictor)[
                                    "unreachable_because"
                                ],
                            }
                            if journal is not None:
                                journal.add(row)
                            if recorder is not None:
                                log_swing(recorder, up, trial)
                        rows.append(row)
                        k += 1
                        trial += 1
                        on_swing()
    return rows


def swing_scores(rows: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """Per swing: in hand (1/0), success (in hand and within SUCCESS_WITHIN_DEG of the target),
    and its error over all swings, where a drop scores the whole target angle (as a swing that
    never left 0 deg would): no method gains by dropping."""
    in_hand = np.array([r["outcome"] == "ok" for r in rows], dtype=np.float64)
    error = np.array([r["error_deg"] for r in rows], dtype=np.float64)
    target = np.array([r["target_deg"] for r in rows], dtype=np.float64)
    return {
        "in_hand": in_hand,
        "error": error,
        "success": in_hand * (error <= SUCCESS_WITHIN_DEG),
        "error_all": np.where(in_hand > 0, error, target),
    }


def method_estimates(
    rows: list[dict[str, Any]], codes: np.ndarray, draws: iv.Draws
) -> dict[str, dict[str, Any]]:
    """One method's error over all swings, success rate and in-hand-only error, each with
    its 95 % interval over the resampled unseen objects (their estimates, and the resamples
    that pair it with another method)."""
    sc = swing_scores(rows)
    stats = {
        "error_all_deg": (sc["error_all"], None, iv.ERROR),
        "success_rate": (sc["success"], None, iv.RATE),
        "in_hand_error_deg": (sc["error"], sc["in_hand"], iv.ERROR),
    }
    out = {}
    for name, (values, weights, bounds) in stats.items():
        samples = iv.resampled_means(values, codes, draws, weights)
        w = np.ones_like(values) if weights is None else weights
        point = float(np.sum(values * w) / np.sum(w)) if np.sum(w) else float("nan")
        est = iv.estimate(point, samples, draws.n_objects, bounds)
        out[name] = {"estimate": est, "samples": samples}
    return out


def drop_calibration(r: Recipe, runs: Path) -> dict[str, Any]:
    """The combined model's drop model (and the ensemble's) on the collected trials of the
    unseen test objects, which no drop model was fitted on: reliability and Brier score."""
    out = {}
    for name, path in (("combined", runs / "combined-unseen"), ("ensemble", runs / ENSEMBLE_DIR)):
        if path.exists() and r.deploy.max_drop < 1.0:
            predictor = load_predictor(path)
            out[name] = drop.calibration(predictor.members, list(r.splits.unseen_test_objects))
    return out


def summarise(
    rows: list[dict[str, Any]],
    table1_unseen: dict[str, float] | None = None,
    calibration: dict[str, Any] | None = None,
    max_drop: float = 1.0,
) -> dict[str, Any]:
    """Per method: its error over all swings (a drop scores the target), its success rate, its
    error over the swings that ended in hand (the paper's), each with a 95 % interval over the
    unseen objects; per object and target; drops; the rule it used; and the checks, decided by
    their intervals; the drop model's `calibration` beside them."""
    out: dict[str, Any] = {"paper_mean_deg": PAPER_TABLE3_MEAN_DEG, "methods": {}}
    out["rules"] = {
        m: rule_text(m.split("/", 1)[1], max_drop) for m in dict.fromkeys(r["method"] for r in rows)
    }
    out["drop_calibration"] = calibration or {}
    names = np.unique(np.array([r["object_id"] for r in rows]).astype(str))
    n_objects = len(names)
    draws = iv.draw(n_objects, stream=TABLE3_STREAM)  # every method: the same resamples
    estimates = {}
    for method in dict.fromkeys(r["method"] for r in rows):
        mine = [r for r in rows if r["method"] == method]
        codes = np.searchsorted(names, np.array([r["object_id"] for r in mine]).astype(str))
        estimates[method] = method_estimates(mine, codes, draws)
        out["methods"][method] = _method_summary(mine) | {
            name: e["estimate"].point for name, e in estimates[method].items()
        } | {
            f"{name}_interval": e["estimate"].as_dict()["interval"]
            for name, e in estimates[method].items()
        }  # fmt: skip
    out["unseen_objects"] = n_objects
    out["checks"], out["check_evidence"], out["check_tests"] = _checks(
        estimates, n_objects, table1_unseen
    )
    if table1_unseen and "combined" in table1_unseen:
        out["table1_unseen_combined_deg"] = table1_unseen["combined"]
    ratio_failed = out["checks"].get(RATIO_CHECK) == iv.FAILS
    out["why"] = _why(out["methods"], table1_unseen) if table1_unseen and ratio_failed else {}
    return out


def _method_summary(mine: list[dict[str, Any]]) -> dict[str, Any]:
    """One method's in-hand means per object and target, and its reach and drop counts."""
    per_object = {}
    for obj in dict.fromkeys(r["object_id"] for r in mine):
        errs = [r["error_deg"] for r in mine if r["object_id"] == obj and r["outcome"] == "ok"]
        per_object[obj] = float(np.mean(errs)) if errs else float("nan")
    per_target = {
        str(int(t)): _mean_ok([r for r in mine if r["target_deg"] == t])
        for t in dict.fromkeys(r["target_deg"] for r in mine)
    }
    return {
        "mean_error_deg": _mean_ok(mine),
        "mean_error_reachable_deg": _mean_ok([r for r in mine if r["reachable"]]),
        "per_object": per_object,
        "per_target": per_target,
        "per_object_reach": _reach_counts(mine, "object_id"),
        "per_target_reach": _reach_counts(mine, "target_deg"),
        "swings": len(mine),
        "dropped": sum(r["outcome"] != "ok" for r in mine),
        "unreachable": sum(not r["reachable"] for r in mine),
        "unreachable_beyond_data": sum(r.get("unreachable_because") == BEYOND_DATA for r in mine),
    }


def _checks(
    estimates: dict[str, dict[str, Any]], n_objects: int, table1_unseen: dict[str, float] | None
) -> tuple[dict[str, str], dict[str, str], dict[str, dict[str, Any]]]:
    """The checks on the error over all swings, each `holds`, `fails` or `unresolved at this
    size` from the interval of its paired ratio or difference; each one's numbers; and each
    one's test, as the family's Holm step-down reads it (`swingctl.learn.family`)."""

    def stat(method: str) -> tuple[float, np.ndarray]:
        e = estimates[method]["error_all_deg"]
        return e["estimate"].point, e["samples"]

    wanted: list[tuple[str, iv.Kind, str, str | float, float]] = [
        ("combined <= half of none", "ratio", "combined/closest", "none/closest", 0.5),
        (CLOSED_CHECK, "ratio", f"combined/{CLOSED_LOOP}", "combined/closest", 0.5),
        ("confident beats closest", "difference", "combined/confident", "combined/closest", 0.0),
        (SAFE_CHECK, "difference", "combined/closest" + SAFE, "combined/closest", 0.0),
    ]
    if table1_unseen and "combined" in table1_unseen:
        wanted.insert(1, (RATIO_CHECK, "ratio", "combined/closest", table1_unseen["combined"], 1.3))
    checks, evidence, tests = {}, {}, {}
    for name, kind, a, b, line in wanted:
        if a not in estimates or (isinstance(b, str) and b not in estimates):
            continue
        (pa, sa) = stat(a)
        (pb, sb) = stat(b) if isinstance(b, str) else (float(b), np.full(len(sa), float(b)))
        est = iv.paired(kind, (pa, pb), (sa, sb), n_objects)
        test = iv.Test.of(kind, est.point, iv.combine(kind, sa, sb), n_objects, line)
        checks[name] = iv.verdict(est, line)
        tests[name] = test.as_dict()
        digits = "{:.2f}" if kind == "ratio" else "{:+.1f}"
        evidence[name] = (
            f"{digits.format(est.point)} {iv.fmt_interval(est.interval, digits)} (line {line:g})"
        )
    return checks, evidence, tests


def _mean_ok(rows: list[dict[str, Any]]) -> float:
    errs = [r["error_deg"] for r in rows if r["outcome"] == "ok"]
    return float(np.mean(errs)) if errs else float("nan")


def _reach_counts(rows: list[dict[str, Any]], key: str) -> dict[str, dict[str, Any]]:
    """Per object or target: swings whose target was reachable (a candidate's prediction within
    15 deg) or not, why not, and the mean error over all of them and over the reachable ones."""
    out = {}
    for k in dict.fromkeys(r[key] for r in rows):
        mine = [r for r in rows if r[key] == k]
        reachable = [r for r in mine if r["reachable"]]
        name = str(int(k)) if key == "target_deg" else str(k)
        out[name] = {
            "reachable": len(reachable),
            "unreachable": len(mine) - len(reachable),
            "beyond_data": sum(r.get("unreachable_because") == BEYOND_DATA for r in mine),
            "beyond_model": sum(r.get("unreachable_because") == BEYOND_MODEL for r in mine),
            "mean_error_deg": _mean_ok(mine),
            "mean_error_reachable_deg": _mean_ok(reachable),
        }
    return out


def _why(methods: dict[str, Any], table1_unseen: dict[str, float]) -> dict[str, str]:
    """Where the swing-up error above 1.3x Table I comes from: its worst target, and the ratio
    over the others (a target the rig cannot reach for some objects shows up here)."""
    per_target = methods["combined/closest"]["per_target"]
    worst = max(per_target, key=per_target.get)
    rest = [e for t, e in per_target.items() if t != worst]
    if not rest:
        return {}
    others = sum(rest) / len(rest)
    return {
        RATIO_CHECK: f"the {worst} deg target costs most ({per_target[worst]:.1f} deg); over the "
        f"others the error is {others:.1f} deg, {others / table1_unseen['combined']:.2f}x Table I"
    }


def _reach_cell(c: dict[str, Any] | None) -> str:
    if c is None:
        return "-"
    n = c["reachable"] + c["unreachable"]
    return f"{c['mean_error_reachable_deg']:.1f} ({c['reachable']}/{n})"


def _reach_lines(summary: dict[str, Any], part: str, label: str) -> list[str]:
    methods_ = list(summary["methods"])
    keys = list(next(iter(summary["methods"].values())).get(part, {}))
    if not keys:
        return []
    lines = ["", md_row(label, *methods_), "|---|" + "---|" * len(methods_)]
    for k in keys:
        cells = [_reach_cell(summary["methods"][m].get(part, {}).get(k)) for m in methods_]
        lines.append(md_row(k, *cells))
    return lines


def _with_interval(value: float, interval: list[float] | None, digits: str) -> str:
    return f"{digits.format(value)} {iv.fmt_interval(interval, digits)}"


def headline_lines(summary: dict[str, Any]) -> list[str]:
    """Per method: the error over all swings, the success rate and the in-hand-only error,
    each with its 95 % interval over the unseen objects."""
    n = summary.get("unseen_objects", 0)
    few = f", none below {iv.MIN_OBJECTS}" if n < iv.MIN_OBJECTS else ""
    lines = [
        f"95 % intervals over the unseen objects ({n}{few}; bootstrap, objects resampled). A "
        "dropped swing scores its whole target angle in the error over all swings; a success is a "
        f"swing that ended in hand within {SUCCESS_WITHIN_DEG:g} deg of its target.",
        "",
        md_row(
            "method", "error, all swings (deg)", "success", "error, in hand only (deg)", "dropped"
        ),
        "|---|---|---|---|---|",
    ]
    for m, s in summary["methods"].items():
        lines.append(
            md_row(
                m,
                "**" + _with_interval(s["error_all_deg"], s["error_all_deg_interval"], "{:.1f}")
                + "**",
                _with_interval(s["success_rate"], s["success_rate_interval"], "{:.0%}"),
                _with_interval(s["in_hand_error_deg"], s["in_hand_error_deg_interval"], "{:.1f}"),
                f"{s['dropped']} of {s['swings']}",
            )
        )  # fmt: skip
    return lines + [""]


def markdown(summary: dict[str, Any]) -> str:
    methods_ = list(summary["methods"])
    objects = list(next(iter(summary["methods"].values()))["per_object"])
    lines = ["# Table III: swing-up error on unseen objects (deg)", ""]
    lines += headline_lines(summary)
    reach = [
        (m, s["unreachable"], s["swings"], s.get("unreachable_beyond_data", 0))
        for m, s in summary["methods"].items()
    ]
    if any(u for _, u, _, _ in reach):
        lines += [
            "**Unreachable targets** (no candidate width's prediction within 15 deg): "
            + "; ".join(
                f"{m} {u} of {n} swings ({d} beyond what the training data reached, "
                f"{u - d} beyond the model's predictions)"
                for m, u, n, d in reach
            )
            + ". The error over reachable targets alone is below each table.",
            "",
        ]
    lines += ["In hand only: per object and target, over the swings that ended in hand.", ""]
    lines.append(md_row("object", *methods_))
    lines.append("|---|" + "---|" * len(methods_))
    for i, obj in enumerate(objects, 1):
        vals = [f"{summary['methods'][m]['per_object'][obj]:.1f}" for m in methods_]
        lines.append(md_row(f"{i}: {obj}", *vals))
    means = [f"**{summary['methods'][m]['mean_error_deg']:.1f}**" for m in methods_]
    lines.append(md_row("mean (in hand only)", *means))
    means_r = [
        f"{summary['methods'][m].get('mean_error_reachable_deg', float('nan')):.1f}"
        for m in methods_
    ]
    lines.append(md_row("mean over reachable targets", *means_r))
    drops = [str(summary["methods"][m]["dropped"]) for m in methods_]
    lines.append(md_row("dropped swings", *drops))
    targets = sorted(next(iter(summary["methods"].values()))["per_target"], key=float)
    lines += ["", md_row("target (deg)", *methods_)]
    lines.append("|---|" + "---|" * len(methods_))
    for t in targets:
        vals = [f"{summary['methods'][m]['per_target'][t]:.1f}" for m in methods_]
        lines.append(md_row(t, *vals))
    lines += [
        "",
        "Reachable targets only: mean error (reachable swings / all swings), per object and "
        "per target:",
    ]
    lines += _reach_lines(summary, "per_object_reach", "object")
    lines += _reach_lines(summary, "per_target_reach", "target (deg)")
    lines += ["", f"Paper (combined, real robot): {summary['paper_mean_deg']} deg.", ""]
    lines += ["", "## The rules", ""]
    lines += [f"- {m}: {text}" for m, text in summary.get("rules", {}).items()]
    lines += calibration_lines(summary.get("drop_calibration", {}))
    lines += ["", "## Checks (error over all swings, 95 % interval of the paired statistic)", ""]
    for k, v in summary["checks"].items():
        lines.append(f"- {k}: **{v}** ({summary.get('check_evidence', {}).get(k, '')})")
        if k in summary.get("why", {}):
            lines.append(f"  - why: {summary['why'][k]}")
    return "\n".join(lines) + "\n"


def calibration_lines(calibration: dict[str, Any]) -> list[str]:
    """The drop model's reliability on the unseen objects' collected trials, per model."""
    lines: list[str] = []
    for name, c in calibration.items():
        if not c.get("trials"):
            continue
        lines += [
            "",
            f"## The drop model's calibration ({name}): {c['trials']} collected trials of the "
            f"unseen objects, {c['drops']} dropped; Brier score {c['brier']:.3f} (the training "
            f"drop rate alone: {c['brier_base_rate']:.3f})",
            "",
            md_row("predicted P(drop)", "trials", "mean prediction", "observed drop rate"),
            "|---|---|---|---|",
        ]
        lines += [
            md_row(b["bin"], str(b["trials"]), f"{b['predicted']:.3f}", f"{b['observed']:.3f}")
            for b in c["bins"]
        ]
    return lines


def write_report(out: Path, rows: list[dict[str, Any]], summary: dict[str, Any]) -> None:
    write_rows(out / "swings.parquet", rows)
    write_json(out / "table3.json", summary)
    atomic_write_bytes(out / "table3.md", markdown(summary).encode())
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["method", "object_id", "mean_error_deg"])
    for m, s in summary["methods"].items():
        for obj, e in s["per_object"].items():
            w.writerow([m, obj, f"{e:.3f}"])
        w.writerow([m, "mean", f"{s['mean_error_deg']:.3f}"])
        w.writerow(
            [m, "mean over all swings (a drop scores its target)", f"{s['error_all_deg']:.3f}"]
        )
    atomic_write_bytes(out / "table3.csv", buf.getvalue().encode())


def table1_unseen(report: Path) -> dict[str, float] | None:
    """Table I's unseen column from an eval report, if there is one."""
    path = report / "report.json"
    if not path.is_file():
        return None
    unseen = json.loads(path.read_text()).get("table1", {}).get("unseen", {})
    return {k: float(v) for k, v in unseen.items() if isinstance(v, int | float)}
