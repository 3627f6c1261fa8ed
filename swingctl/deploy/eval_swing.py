"""`swingctl eval-swing`: Table III on the unseen test objects (open loop, and with
`closed_loop` the feedback loop beside it), and the latency study, written to a report."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from stages.feedback import MAX_LATENCY_MS
from swingctl.common.errors import UserError
from swingctl.common.journal import Journal
from swingctl.common.run_meta import now, write_meta
from swingctl.config.recipe import Recipe
from swingctl.deploy import latency as latency_study
from swingctl.deploy import table3
from swingctl.deploy.swing_up import TARGETS_DEG, check_sensor
from swingctl.record.recording import Recorder


def swings(r: Recipe, runs: Path, trials: int, closed_loop: bool, sweep: int) -> int:
    """How many swings the evaluation will run (for the progress bar)."""
    per_method = len(r.splits.unseen_test_objects) * len(TARGETS_DEG) * trials
    return per_method * (len(table3.methods(runs, closed_loop, r.deploy.max_drop)) + sweep)


def evaluate(
    r: Recipe,
    runs: Path,
    report: Path,
    rec: Recorder,
    *,
    trials: int,
    closed_loop: bool,
    latencies_ms: list[float],
    rates_hz: list[float],
    on_swing: Callable[[], None],
    journal: Journal,
) -> dict[str, Any]:
    """Table III (and the latency study where latencies are given), written under REPORT;
    every swing goes to the journal first, so that `--resume` skips what is done."""
    started = now()
    if closed_loop:
        check_sensor(r, "--closed-loop")  # before the robot moves for the open-loop rows
    rows = table3.run_table3(
        r, runs, trials_per_target=trials, recorder=rec, on_swing=on_swing,
        closed_loop=closed_loop, journal=journal,
    )  # fmt: skip
    summary = table3.summarise(
        rows, table3.table1_unseen(report), table3.drop_calibration(r, runs), r.deploy.max_drop
    )
    table3.write_report(report, rows, summary)
    if latencies_ms:
        open_loop = [row for row in rows if row["method"] == "combined/closest"]
        study_rows = latency_study.run_study(
            r, runs, latencies_ms, rates_hz, open_loop, trials_per_target=trials, on_swing=on_swing,
            journal=journal,
        )  # fmt: skip
        study = latency_study.summarise(study_rows)
        latency_study.write(report, study_rows, study)
        latency_study.log_plot(rec, study)
        summary["latency_study"] = study
    write_meta(report, started, [rec.path], runs=str(runs))
    journal.finish()
    return summary


def study_grid(
    r: Recipe, latencies: str | None, rates: str | None
) -> tuple[list[float], list[float]]:
    """The latency study's latencies (ms) and rates (Hz) from the command line; checked
    against the recipe's sensor before anything runs."""
    if latencies is None:
        if rates is not None:
            raise UserError("--rates sets the latency study's rates; it needs --latency-sweep")
        return [], []
    check_sensor(r, "--latency-sweep")
    assert r.swing.feedback is not None
    lats = latency_study.parse_list(latencies, "--latency-sweep", 0.0, MAX_LATENCY_MS)
    hz = (
        latency_study.parse_list(rates, "--rates", 1e-3, r.swing.rate_hz)
        if rates
        else [r.swing.feedback.rate_hz]
    )
    return lats, hz


def render(summary: dict[str, Any]) -> str:
    """Table III's markdown, then the latency study's where one ran."""
    text = table3.markdown(summary)
    if "latency_study" in summary:
        text += "\n" + latency_study.markdown(summary["latency_study"])
    return text
