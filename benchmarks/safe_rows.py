"""Table III's drop-model rows (`combined/closest-safe`, `combined/confident-safe`) run again on
a finished reproduce, beside its other rows: the same runs, objects, seeds and swings.

    .venv/bin/python benchmarks/safe_rows.py RECIPE REPRODUCE_DIR

Writes REPRODUCE_DIR/report-after/ (table3.md, swings.parquet...). Every run of it reads the
recipe's unseen test objects: add its row to docs/results.md's ledger.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pyarrow.parquet as pq

from swingctl.config import recipe as recipes
from swingctl.deploy import table3
from swingctl.learn.train import ENSEMBLE_DIR


def main(recipe: str, done: str) -> None:
    r = recipes.load(Path(recipe))
    runs, report = Path(done) / "runs", Path(done) / "report"
    found = [
        ("combined", "closest" + table3.SAFE, runs / "combined-unseen"),
        ("combined", "confident" + table3.SAFE, runs / ENSEMBLE_DIR),
    ]
    kept = [
        row
        for row in pq.read_table(report / "swings.parquet").to_pylist()
        if not row["method"].endswith(table3.SAFE)
    ]
    rows = kept + table3.run_table3(r, runs, found=[m for m in found if m[2].exists()])
    summary = table3.summarise(
        rows, table3.table1_unseen(report), table3.drop_calibration(r, runs), r.deploy.max_drop
    )
    out = Path(done) / "report-after"
    out.mkdir(exist_ok=True)
    table3.write_report(out, rows, summary)
    print(table3.markdown(summary))


if __name__ == "__main__":
    main(*sys.argv[1:3])
