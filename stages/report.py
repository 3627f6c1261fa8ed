"""The evaluation report: Tables I and II beside the paper's numbers, findings, Fig. 6.

Input is plain numbers (see `Results`); this module only renders, it computes no metric.
"""

from __future__ import annotations

import csv
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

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
    seed_mae: dict[str, float] = field(default_factory=dict)  # combined unseen, by train seed
    notes: list[str] = field(default_factory=list)
    scale: dict[str, Any] = field(default_factory=dict)  # trials per object, combined's epochs


# Below these, a run shows that the pipeline works, not whether the paper's claims hold.
MIN_UNSEEN_OBJECTS = 2
MIN_TRAIN_OBJECTS = 8
MIN_TRIALS_PER_OBJECT = 20


def too_small(r: Results) -> list[str]:
    """Why this run is too small to test the paper's claims (empty: it is big enough)."""
    why = []
    unseen = r.split_sizes.get("unseen", {})
    n_test, n_train = unseen.get("test_objects"), unseen.get("train_objects")
    if n_test is not None and n_test < MIN_UNSEEN_OBJECTS:
        why.append(f"{n_test} unseen test object (a claim about new objects needs several)")
    if n_train is not None and n_train < MIN_TRAIN_OBJECTS:
        why.append(f"{n_train} training objects on the unseen split (too few to interpolate)")
    per = r.scale.get("trials_per_object")
    if per is not None and per < MIN_TRIALS_PER_OBJECT:
        why.append(f"{per} trials per object (the repeat spread alone is 3-10 deg)")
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


def _claim(text: str, holds: bool | None, evidence: str, why: str = "") -> dict[str, Any]:
    """One of the paper's claims; `why` says, where it fails, what in the numbers explains it."""
    return {"claim": text, "holds": holds, "evidence": evidence, "why": why if not holds else ""}


# The `_why_*` helpers give, where a claim fails, the measured numbers that bear on it; what
# they mean for this simulation is discussed in docs/results.md, not here.


def _why_pp(r: Results) -> str:
    share = r.diagnostics.get("trial_state_share")
    if share is None or not np.isfinite(share):
        return ""
    # With the scatter's share s known exactly, its standard deviation (and so an error that
    # follows it) shrinks by 1 - sqrt(1 - s): the most touch could gain over pp from the state.
    gain = 1.0 - np.sqrt(1.0 - min(max(share, 0.0), 1.0))
    why = (
        f"the per-trial state (grasp offset, contact friction) explains {share:.1%} of the "
        f"trials' scatter about their object's mean curve: read perfectly, {gain:.0%} off the "
        "error at most"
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
    return f"pp, given the exact properties, is {pp / floor:.2f}x the floor on unseen objects"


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


def findings(r: Results) -> list[dict[str, Any]]:
    """Each of the paper's claims, tested against our numbers (None: not testable here)."""
    u = r.table1.get("unseen", {})
    out = []
    learned = {k: u[k] for k in ("none", "pp", "tilt", "shake", "combined") if k in u}
    comb = u.get("combined")
    if comb is None or len(learned) < 2:
        out.append(
            _claim("Combined has the lowest unseen error", None, "needs combined and another")
        )
    else:
        best = min(learned, key=lambda k: learned[k])
        out.append(
            _claim(
                "Combined has the lowest unseen error",
                best == "combined",
                f"lowest is {best} at {learned[best]:.1f} deg; combined {comb:.1f}",
                _why_pp(r) if best == "pp" else "",
            )
        )
    for text, other, factor, key, why in (
        ("Combined unseen error is at most half of None's", "none", 0.5, "none", ""),
        ("Combined beats PP (true properties) on unseen objects", "pp", 1.0, "pp", _why_pp(r)),
        (
            "Combined unseen error is within 1.5x the noise floor",
            "noise-floor",
            1.5,
            "noise-floor",
            _why_floor(r),
        ),
    ):
        ref = u.get(key)
        if comb is None or ref is None:
            out.append(_claim(text, None, f"needs combined and {other}"))
            continue
        holds = comb <= factor * ref if factor != 1.0 else comb < ref
        out.append(
            _claim(
                text,
                bool(holds),
                f"combined {comb:.1f} vs {factor:g} x {other} {ref:.1f} = {factor * ref:.1f} deg",
                why,
            )
        )
    t2 = r.table2.get("unseen", {})
    tilt, shake = t2.get("tilt"), t2.get("shake")
    if tilt is None or shake is None:
        out.append(_claim("Tilt beats shake on mass and centre of mass", None, "needs tilt, shake"))
        out.append(_claim("Shake beats tilt on friction", None, "needs tilt and shake"))
    else:
        holds = tilt["mass_kg"] < shake["mass_kg"] and tilt["com_m"] < shake["com_m"]
        out.append(
            _claim(
                "Tilt beats shake on mass and centre of mass (unseen)",
                bool(holds),
                f"mass {tilt['mass_kg']:.3f} vs {shake['mass_kg']:.3f}, "
                f"com {tilt['com_m']:.3f} vs {shake['com_m']:.3f} (tilt vs shake, 0-1 error)",
                _why_tilt(r),
            )
        )
        out.append(
            _claim(
                "Shake beats tilt on friction (unseen)",
                bool(shake["friction_acc"] > tilt["friction_acc"]),
                f"accuracy shake {shake['friction_acc']:.1%} vs tilt {tilt['friction_acc']:.1%}",
            )
        )
    return out


def _fmt(x: float | None, pct: bool = False) -> str:
    if x is None:
        return "-"
    return f"{x:.1%}" if pct else f"{x:.3f}" if abs(x) < 1 else f"{x:.1f}"


def table1_rows(r: Results) -> list[dict[str, Any]]:
    rows = []
    for name in TABLE1_ROWS:
        row: dict[str, Any] = {"variant": name}
        for s in SPLITS:
            row[f"{s}_mae_deg"] = _get(r.table1, s, name)
            row[f"{s}_paper_deg"] = PAPER_TABLE1[s][name]
        rows.append(row)
    return rows


def table2_rows(r: Results) -> list[dict[str, Any]]:
    rows = []
    for s in SPLITS:
        for name in TABLE2_ROWS:
            row: dict[str, Any] = {"split": s, "model": name}
            paper = PAPER_TABLE2[s][name]
            for i, col in enumerate(TABLE2_COLS):
                row[col] = _get(r.table2, s, name, col)
                row[f"{col}_paper"] = paper[i]
            rows.append(row)
    return rows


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
        "## Table I: final-angle error (MAE, degrees; paper in brackets)",
        "",
        md_row("split", *TABLE1_ROWS),
        "|---" * (len(TABLE1_ROWS) + 1) + "|",
    ]
    for s in SPLITS:
        cells = [f"{_fmt(_get(r.table1, s, n))} ({_fmt(PAPER_TABLE1[s][n])})" for n in TABLE1_ROWS]
        lines.append(md_row(s, *cells))
    lines += [
        "",
        "noise-floor: per object, a leave-one-out local-linear smooth of angle on width "
        "(an oracle that knows each object's mean response); the paper reports none.",
        "",
    ]
    if r.seed_mae:
        each = ", ".join(f"seed {k} {v:.1f}" for k, v in r.seed_mae.items())
        lines += [
            f"combined, unseen, by training seed (the ensemble's runs): {each}; mean "
            f"{np.mean(list(r.seed_mae.values())):.1f}. Table I shows the recipe's seed.",
            "",
        ]
    lines += [
        "## Table II: disentanglement (friction accuracy; 0-1 normalised error)",
        "",
        "| split | model | friction | mass | com | moi |",
        "|---|---|---|---|---|---|",
    ]
    for row in table2_rows(r):
        pct = {c: c == "friction_acc" for c in TABLE2_COLS}
        cells = [f"{_fmt(row[c], pct[c])} ({_fmt(row[c + '_paper'], pct[c])})" for c in TABLE2_COLS]
        lines.append(md_row(row["split"], row["model"], *cells))
    lines += ["", "## Findings", ""]
    for f in findings(r):
        mark = {True: "holds", False: "does NOT hold", None: "not tested"}[f["holds"]]
        lines.append(f"- {f['claim']}: **{mark}** ({f['evidence']})")
        if f["why"]:
            lines.append(f"  - measured: {f['why']}")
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
    payload = {
        **asdict(r),
        "table1_rows": table1_rows(r),
        "table2_rows": table2_rows(r),
        "findings": findings(r),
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
