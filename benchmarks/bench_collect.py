"""Collection speed: raw MuJoCo stepping vs the pipeline, with and without recording.

    python benchmarks/bench_collect.py            # 66 paper trials (2 per object), in-process
    python benchmarks/bench_collect.py --paper    # also the whole paper dataset, 2 workers

Raw stepping replays the very same trials' control sequences with nothing else in the loop:
one `mj_step` call per step (DESIGN.md's "raw stepping" in a Python loop), and one
`mj_step(nstep)` call per trajectory sample. The pipeline adds the tactile model, the
stages' bookkeeping and (optionally) the recording on top of the same physics.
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
from swingctl.backend_factory import make_backend
from swingctl.pipeline import plan, run_trial
from swingctl.recipe import load
from swingctl.recording import Recorder

ROOT = Path(__file__).resolve().parents[1]


def pipeline(recipe, trials, record: Path | None) -> tuple[float, int]:
    backend = make_backend(recipe)
    run_trial(backend, recipe, trials[0])  # warm: compile the first model outside the clock
    rec = Recorder("bench", path=record, recipe_name=recipe.name)
    t0 = time.perf_counter()
    steps = 0
    for t in trials:
        res = run_trial(backend, recipe, t)
        steps += res.row["steps"]
        rec.log_trial(res.row, res.stages)
    rec.close()
    return time.perf_counter() - t0, steps


def raw(recipe, trials) -> tuple[float, float, int]:
    """Replay each trial's exact control sequences with nothing else: once in a Python loop
    of single `mj_step` calls, once with `mj_step(nstep)` per sample (the pipeline's way)."""
    backend = SimBackend()
    single_s = sample_s = 0.0
    steps = 0
    for t in trials:
        backend.control_log = []
        run_trial(backend, recipe, t)
        log = backend.control_log
        backend.control_log = None
        for per_sample in (False, True):
            backend.prepare(t.object, t.seed)
            m, d = backend.model, backend.data
            t0 = time.perf_counter()
            for ctrl, force, nstep in log:
                for i in range(len(ctrl)):
                    d.ctrl[:] = ctrl[i]
                    m.actuator_forcerange[2:4] = (-force[i], force[i])
                    if per_sample:
                        mujoco.mj_step(m, d, nstep)
                    else:
                        for _ in range(nstep):
                            mujoco.mj_step(m, d)
            dt = time.perf_counter() - t0
            if per_sample:
                sample_s += dt
            else:
                single_s += dt
                steps += sum(len(c) * k for c, _, k in log)
    return single_s, sample_s, steps


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--paper", action="store_true", help="also collect the whole paper dataset")
    ap.add_argument("--per-object", type=int, default=2)
    args = ap.parse_args()
    recipe = load(ROOT / "recipes" / "paper.toml")
    n = recipe.trials_per_object
    trials = [t for t in plan(recipe) if t.trial_id % n < args.per_object]
    # one BLAS thread, as every collect worker has (swingctl.collect)
    with threadpoolctl.threadpool_limits(1), tempfile.TemporaryDirectory() as tmp:
        wall, steps = pipeline(recipe, trials, None)
        rec_path = Path(tmp) / "bench.rrd"
        wall_rec, _ = pipeline(recipe, trials, rec_path)
        size = rec_path.stat().st_size
        py_s, c_s, raw_steps = raw(recipe, trials)
    raw_rate, c_rate, rate = raw_steps / py_s, raw_steps / c_s, steps / wall
    print(f"trials                      {len(trials)} ({steps / len(trials):.0f} steps each)")
    print(f"raw replay, mj_step per step  {raw_rate:10.0f} steps/s  ({raw_steps} steps)")
    print(f"raw replay, mj_step(nstep)    {c_rate:10.0f} steps/s")
    print(f"pipeline, no recording      {rate:10.0f} steps/s   {rate / raw_rate:.2f}x raw")
    print(
        f"pipeline, recording         {steps / wall_rec:10.0f} steps/s"
        f"   +{(wall_rec / wall - 1) * 100:.0f}% time"
    )
    print(
        f"per trial                   {wall / len(trials) * 1000:.1f} ms,"
        f" recorded {size / len(trials) / 1e3:.0f} kB"
    )
    print(f"paper scale, estimated      {wall / len(trials) * 1650 / 2:.0f} s on 2 workers")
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
