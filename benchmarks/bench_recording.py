"""What recording costs a collect, per level: time overhead and kB per trial.

    python benchmarks/bench_recording.py                 # 33 paper trials (1 per object)
    python benchmarks/bench_recording.py --per-object 3  # 99 trials

Each level runs the same trials in-process (one worker, as `collect --workers 1`): without a
recording, then recording at that level, so the overhead is everything the level adds to the
command: the rendering and pose keeping that `full` asks of the sim, the logging, the writing.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from swingctl.config.recipe import load
from swingctl.record.recording import LEVELS, Recorder
from swingctl.rig.factory import make_backend
from swingctl.rig.pipeline import plan, run_trial

ROOT = Path(__file__).resolve().parents[1]


def run(recipe, trials, level: str | None, path: Path | None) -> tuple[float, float]:
    """(CPU seconds, wall seconds) for the trials, recording at `level` into `path` (None:
    no recording). CPU time counts every thread of this process, Rerun's encoder and writer
    threads included, and not what other processes on a shared machine take."""
    full = level == "full"
    backend = make_backend(recipe, record_poses=full, render_frames=full)
    run_trial(backend, recipe, trials[0])  # compile the first model outside the clock
    rec = Recorder("collect", path=path, recipe_name=recipe.name, level=level or "frames")
    t0, c0 = time.perf_counter(), time.process_time()
    for t in trials:
        res = run_trial(backend, recipe, t)
        rec.log_trial(res.row, res.stages)
    rec.close()
    return time.process_time() - c0, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--per-object", type=int, default=1)
    args = ap.parse_args()
    recipe = load(ROOT / "recipes" / "paper.toml")
    n = recipe.trials_per_object
    trials = [t for t in plan(recipe) if t.trial_id % n < args.per_object]
    print(f"{len(trials)} paper trials, one worker; CPU seconds (wall in brackets)")
    print(f"{'level':8} {'no recording':>16} {'recording':>16} {'overhead':>9} {'kB/trial':>9}")
    with tempfile.TemporaryDirectory() as tmp:
        for level in LEVELS:
            base, base_wall = run(recipe, trials, None, None)
            path = Path(tmp) / f"{level}.rrd"
            cpu, wall = run(recipe, trials, level, path)
            kb = path.stat().st_size / len(trials) / 1e3
            print(
                f"{level:8} {base:7.2f} ({base_wall:6.2f}) {cpu:7.2f} ({wall:6.2f})"
                f" {(cpu / base - 1) * 100:+8.0f}% {kb:9.0f}"
            )
    print(f"paper scale (1650 trials): x{1650 / len(trials):.0f} the sizes above")


if __name__ == "__main__":
    main()
