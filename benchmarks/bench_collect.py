"""Collection speed: raw MuJoCo stepping vs the pipeline, with and without recording.

    python benchmarks/bench_collect.py            # 66 paper trials (2 per object), in-process
    python benchmarks/bench_collect.py --paper    # also the whole paper dataset, 2 workers

Raw stepping replays the very same trials' control sequences with nothing else in the loop:
one `mj_step` call per step (DESIGN.md's "raw stepping" in a Python loop), and one
`mj_step(nstep)` call per trajectory sample. The pipeline adds the tactile model, the
stages' bookkeeping and (optionally) the recording on top of the same physics. The four are
timed back to back per trial: this VM's speed drifts by up to 2x within minutes.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import threadpoolctl

from backends.sim.backend import SimBackend
from swingctl.config.recipe import load
from swingctl.record.recording import Recorder
from swingctl.rig.factory import make_backend
from swingctl.rig.pipeline import plan, run_trial

ROOT = Path(__file__).resolve().parents[1]


def replay(backend: SimBackend, trial, log, per_sample: bool) -> float:
    """Seconds to replay a trial's exact control sequences with nothing else in the loop:
    single `mj_step` calls, or `mj_step(nstep)` per sample (the pipeline's way)."""
    backend.prepare(trial.object, trial.seed)
    m, d = backend.model, backend.data
    t0 = time.perf_counter()
    for ctrl, force, nstep, timestep in log:
        m.opt.timestep = timestep
        for i in range(len(ctrl)):
            d.ctrl[:] = ctrl[i]
            m.actuator_forcerange[2:4] = (-force[i], force[i])
            if per_sample:
                mujoco.mj_step(m, d, nstep)
            else:
                for _ in range(nstep):
                    mujoco.mj_step(m, d)
    return time.perf_counter() - t0


def measure(recipe, trials, record: Path) -> dict[str, float]:
    """Per trial, back to back: the pipeline, the pipeline with recording, and the two raw
    replays of its control sequences, so that the machine's drift (large on a shared VM)
    hits all four alike."""
    backend = make_backend(recipe)
    run_trial(backend, recipe, trials[0])  # warm: compile the first model outside the clock
    rec = Recorder("bench", path=record, recipe_name=recipe.name)
    out = dict.fromkeys(("pipeline", "recorded", "raw_step", "raw_nstep", "steps"), 0.0)
    for t in trials:
        backend.control_log = []
        t0 = time.perf_counter()
        res = run_trial(backend, recipe, t)
        out["pipeline"] += time.perf_counter() - t0
        log, backend.control_log = backend.control_log, None
        t0 = time.perf_counter()
        again = run_trial(backend, recipe, t)
        rec.log_trial(again.row, again.stages)
        out["recorded"] += time.perf_counter() - t0
        out["raw_step"] += replay(backend, t, log, per_sample=False)
        out["raw_nstep"] += replay(backend, t, log, per_sample=True)
        out["steps"] += res.row["steps"]
    t0 = time.perf_counter()
    rec.close()  # what the recording stream still had to write
    out["recorded"] += time.perf_counter() - t0
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--paper", action="store_true", help="also collect the whole paper dataset")
    ap.add_argument("--per-object", type=int, default=2)
    args = ap.parse_args()
    recipe = load(ROOT / "recipes" / "paper.toml")
    n = recipe.trials_per_object
    trials = [t for t in plan(recipe) if t.trial_id % n < args.per_object]
    # one BLAS thread, as every collect worker has (swingctl.rig.collect)
    with threadpoolctl.threadpool_limits(1), tempfile.TemporaryDirectory() as tmp:
        rec_path = Path(tmp) / "bench.rrd"
        m = measure(recipe, trials, rec_path)
        size = rec_path.stat().st_size
    steps, n = m["steps"], len(trials)
    raw_rate, rate = steps / m["raw_step"], steps / m["pipeline"]
    print(f"trials                        {n} ({steps / n:.0f} steps each)")
    print(f"raw replay, mj_step per step  {raw_rate:10.0f} steps/s")
    print(f"raw replay, mj_step(nstep)    {steps / m['raw_nstep']:10.0f} steps/s")
    print(f"pipeline, no recording        {rate:10.0f} steps/s   {rate / raw_rate:.2f}x raw")
    print(
        f"pipeline, recording           {steps / m['recorded']:10.0f} steps/s"
        f"   +{(m['recorded'] / m['pipeline'] - 1) * 100:.0f}% time"
    )
    per_trial = m["pipeline"] / n
    print(
        f"per trial                     {per_trial * 1000:.1f} ms, recorded {size / n / 1e3:.0f} kB"
    )
    print(f"paper scale, estimated        {per_trial * 1650 / 2:.0f} s on 2 workers")
    if args.paper:
        with tempfile.TemporaryDirectory() as tmp:
            cmd = [
                sys.executable,
                "-m",
                "swingctl",
                "collect",
                str(ROOT / "recipes" / "paper.toml"),
                "--out",
                f"{tmp}/paper",
                "--workers",
                "2",
                "--no-record",
                "--json",
            ]
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            print(
                f"paper dataset (1650 trials) {time.perf_counter() - t0:.1f} s wall,"
                " 2 workers, no recording"
            )


if __name__ == "__main__":
    main()
