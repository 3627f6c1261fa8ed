"""The latency study (the paper's open question, Sec. V): how late may the in-hand angle
arrive for feedback to help? The closed-loop swing-up of Table III at each sensor latency
(and rate), beside the open loop on the same objects, targets and seeds.

"Feedback helps up to L ms" is read from the numbers: the largest latency of the sweep up to
which every closed-loop mean error is below the open loop's. Where the loop is worse than the
open loop, the report counts the swings, trial by trial, and names their targets."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from stages.feedback import FeedbackSettings
from swingctl.common.errors import UserError
from swingctl.common.journal import Journal
from swingctl.config.recipe import Recipe
from swingctl.data.dataset import atomic_write_bytes, write_json, write_rows
from swingctl.deploy.table3 import CLOSED_LOOP, run_table3
from swingctl.learn.report import md_row
from swingctl.record.recording import Recorder, log_xy_plot


def parse_list(text: str, what: str, low: float, high: float) -> list[float]:
    """'0,10,25' -> [0, 10, 25], each within [low, high]; a UserError names a bad entry."""
    values = []
    for part in text.split(","):
        try:
            v = float(part)
        except ValueError:
            raise UserError(f"{what}: {part.strip()!r} is not a number") from None
        if not low <= v <= high:
            raise UserError(f"{what}: {v:g} is outside {low:g}-{high:g}")
        values.append(v)
    return values


def with_sensor(r: Recipe, **update: float | str) -> Recipe:
    """The recipe with its feedback sensor changed (validated as a recipe table would be)."""
    fb = r.swing.feedback or FeedbackSettings()
    feedback = FeedbackSettings.model_validate(fb.model_dump() | update)
    swing = type(r.swing).model_validate(r.swing.model_dump() | {"feedback": feedback})
    return r.model_copy(update={"swing": swing})


def run_study(
    r: Recipe,
    runs: Path,
    latencies_ms: list[float],
    rates_hz: list[float],
    open_loop: list[dict[str, Any]],
    *,
    trials_per_target: int = 5,
    recorder: Recorder | None = None,
    on_swing: Callable[[], None] = lambda: None,
    journal: Journal | None = None,
) -> list[dict[str, Any]]:
    """The closed loop at every (rate, latency), beside `open_loop` (Table III's
    combined/closest rows: the same objects, targets and seeds): one row per swing."""
    found = [("combined", CLOSED_LOOP, runs / "combined-unseen")]
    rows = [row | {"latency_ms": None, "rate_hz": None} for row in open_loop]
    for rate in rates_hz:
        for latency in latencies_ms:
            swings = run_table3(
                with_sensor(r, latency_ms=latency, rate_hz=rate), runs, found=found,
                trials_per_target=trials_per_target, recorder=recorder, on_swing=on_swing,
                journal=journal, tag=f"latency/{rate:g}Hz/{latency:g}ms",
            )  # fmt: skip
            rows += [s | {"latency_ms": latency, "rate_hz": rate} for s in swings]
    return rows


def _mean_ok(rows: list[dict[str, Any]]) -> float:
    errs = [s["error_deg"] for s in rows if s["outcome"] == "ok"]
    return float(np.mean(errs)) if errs else float("nan")


WORSE_BY_DEG = 0.5  # a closed-loop swing this much further from the target than its twin


def _swing_number(row: dict[str, Any]) -> str:
    return str(row["key"]).rsplit("/", 1)[-1]  # the same trial in every method and latency


def worse_swings(rows: list[dict[str, Any]], open_loop: list[dict[str, Any]]) -> dict[str, Any]:
    """The closed-loop swings that ended further from the target than the open-loop swing of
    the same trial (by more than WORSE_BY_DEG): how many, their extra error, per target."""
    twin = {_swing_number(s): s for s in open_loop if s["outcome"] == "ok"}
    extra: dict[str, list[float]] = {}
    for s in rows:
        o = twin.get(_swing_number(s))
        if o is not None and s["outcome"] == "ok":
            d = s["error_deg"] - o["error_deg"]
            if d > WORSE_BY_DEG:
                extra.setdefault(f"{s['target_deg']:g}", []).append(d)
    return {
        "swings": sum(len(v) for v in extra.values()),
        "extra_deg": float(sum(sum(v) for v in extra.values())),
        "per_target": {t: len(v) for t, v in sorted(extra.items(), key=lambda kv: float(kv[0]))},
    }


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    baseline = [s for s in rows if s["latency_ms"] is None]
    open_loop = _mean_ok(baseline)
    curves: dict[str, dict[str, float]] = {}
    worse: dict[str, dict[str, dict[str, Any]]] = {}
    helps: dict[str, float | None] = {}
    for rate in dict.fromkeys(s["rate_hz"] for s in rows if s["rate_hz"] is not None):
        mine = [s for s in rows if s["rate_hz"] == rate]
        lats = sorted(dict.fromkeys(s["latency_ms"] for s in mine))
        at = {f"{lat:g}": [s for s in mine if s["latency_ms"] == lat] for lat in lats}
        curve = {lat: _mean_ok(swings) for lat, swings in at.items()}
        curves[f"{rate:g}"] = curve
        worse[f"{rate:g}"] = {lat: worse_swings(swings, baseline) for lat, swings in at.items()}
        up_to = None
        for lat in lats:
            if not curve[f"{lat:g}"] < open_loop:
                break
            up_to = lat
        helps[f"{rate:g}"] = up_to
    return {
        "open_loop_deg": open_loop,
        "closed_loop_deg": curves,
        "helps_up_to_ms": helps,
        "worse_than_open_loop": worse,
    }


def finding(summary: dict[str, Any]) -> str:
    lines = []
    for rate, up_to in summary["helps_up_to_ms"].items():
        if up_to is None:
            lines.append(f"at {rate} Hz, feedback does not beat the open loop at any latency")
        else:
            lats = [float(k) for k in summary["closed_loop_deg"][rate]]
            beyond = [lat for lat in lats if lat > up_to]
            tail = f"; from {min(beyond):g} ms on it does not" if beyond else ""
            lines.append(f"at {rate} Hz, feedback beats the open loop up to {up_to:g} ms{tail}")
        curve = summary["closed_loop_deg"][rate]
        worse = [lat for lat, err in curve.items() if err > summary["open_loop_deg"]]
        if worse:
            lines.append(f"at {rate} Hz it is worse than the open loop at {', '.join(worse)} ms")
    return "; ".join(lines)


def markdown(summary: dict[str, Any]) -> str:
    rates = list(summary["closed_loop_deg"])
    lats = list(next(iter(summary["closed_loop_deg"].values()), {}))
    lines = ["# Closed-loop swing-up against sensor latency (unseen objects, deg)", ""]
    lines.append(md_row("latency (ms)", *[f"closed loop at {r} Hz" for r in rates], "open loop"))
    lines.append("|---|" + "---|" * (len(rates) + 1))
    for lat in lats:
        cells = [f"{summary['closed_loop_deg'][r][lat]:.1f}" for r in rates]
        lines.append(md_row(lat, *cells, f"{summary['open_loop_deg']:.1f}"))
    lines += ["", f"Finding: {finding(summary)}.", ""]
    lines += [
        f"## Where the loop is worse than the open loop (a swing > {WORSE_BY_DEG:g} deg further"
        " from the target than the open-loop swing of the same trial)",
        "",
        md_row("rate (Hz)", "latency (ms)", "swings", "extra error (deg)", "per target (deg: n)"),
        "|---|---|---|---|---|",
    ]
    for rate, per_latency in summary["worse_than_open_loop"].items():
        for lat, w in per_latency.items():
            targets = ", ".join(f"{t}: {n}" for t, n in w["per_target"].items()) or "-"
            lines.append(md_row(rate, lat, w["swings"], f"{w['extra_deg']:.1f}", targets))
    lines.append("")
    return "\n".join(lines)


def plot(summary: dict[str, Any], path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 4))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for rate, curve in summary["closed_loop_deg"].items():
        ax.plot(
            [float(k) for k in curve],
            list(curve.values()),
            marker="o",
            label=f"closed loop, {rate} Hz",
        )
    ax.axhline(summary["open_loop_deg"], color="grey", linestyle="--", label="open loop")
    ax.set(
        xlabel="sensor latency (ms)", ylabel="swing-up error (deg)", title="Closed-loop swing-up"
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def log_plot(rec: Recorder, summary: dict[str, Any]) -> None:
    """The same chart in the recording (deploy/latency_study)."""
    curves = summary["closed_loop_deg"]
    lats = [float(k) for c in curves.values() for k in c]
    if not rec.enabled or not lats:
        return
    values = [v for c in curves.values() for v in c.values()] + [summary["open_loop_deg"]]
    top = float(np.nanmax(values)) * 1.1 + 1.0
    x = (0.0, max(lats) or 1.0)
    lines = {
        f"closed-{rate}Hz": (np.array([float(k) for k in c]), np.array(list(c.values())))
        for rate, c in curves.items()
    }
    lines["open-loop"] = (np.array(x), np.full(2, summary["open_loop_deg"]))
    log_xy_plot(
        rec,
        "deploy/latency_study",
        x_range=x,
        y_range=(0.0, top),
        lines=lines,
        x_unit="ms",
        y_unit="deg",
    )


def write(out: Path, rows: list[dict[str, Any]], summary: dict[str, Any]) -> None:
    write_rows(out / "latency_swings.parquet", rows)
    write_json(out / "latency.json", summary)
    atomic_write_bytes(out / "latency.md", markdown(summary).encode())
    plot(summary, out / "latency.png")
