"""Does a short sweep's recipe do at least as well on the unseen objects as the default one?

    .venv/bin/python benchmarks/sweep_vs_default.py [--dataset data/paper] [--trials 10]
        [--recipe recipes/paper.toml] [--out runs/bench-sweep] [--threads 1]

1. A short model sweep (`--trials`, 3 object folds) on the recipe's CV objects: the unseen
   test objects are dropped before the sweep sees the dataset. The epochs stay the recipe's
   (early stopping decides), unless `--epochs LOW,HIGH` searches them: a cheap sweep, but an
   unfair one. Measured (10 trials, epochs 5-12, 1 thread, 20 min): the tuned recipe stopped
   at 6 epochs and scored 29.9 deg on the unseen objects against 8.2 for the default's 40, so
   a sweep budget below the default's epochs picks settings that are good only at that budget.
   Measured again with the recipe's epochs (5 trials, the first being the recipe's own settings,
   2 threads, runs/paper/dataset): CV 28.1 deg for the recipe's settings, 25.7 for the best
   trial, whose unseen-object MAE was 13.2 deg against the default's 8.4: 3-fold CV over 27
   objects (18 per fold's training) ranks settings too noisily for 5 trials to help. Hence
   best.toml's one-standard-error rule (swingctl.sweep.study.choose). Measured with it, on the
   current physics (6 trials, 2 threads, 27 min): CV 22.9 for the recipe's settings, 21.6 for
   the best trial (1.30 better per object, SE 1.33): best.toml kept the recipe's settings,
   11.1 deg on the unseen objects for both; the lowest-CV trial would have scored 8.3.
2. Only after it: the default recipe's [train], the tuned OUT/best.toml's [train] and the
   lowest-CV trial's each train `combined` on the unseen split (27 training objects, early
   stopping on whole objects) and are scored on the 6 unseen test objects. The MAEs are
   printed, and written to OUT/result.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import optuna
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stages.train import TrainSettings, fit, predict_angles  # noqa: E402
from swingctl.config import recipe as recipes  # noqa: E402
from swingctl.data.splits import make_split  # noqa: E402
from swingctl.learn.metrics import mae  # noqa: E402
from swingctl.learn.train import load_dataset, to_arrays  # noqa: E402
from swingctl.sweep import study as sw  # noqa: E402

SHORT = """
[sweep]
folds = 3

[sweep.model]
epochs = {epochs}
"""


def unseen_mae(dataset: Path, settings: TrainSettings, variant: str) -> tuple[float, dict]:
    data = load_dataset(dataset)
    split = make_split(data, "unseen", settings.val_objects_fraction)
    a = to_arrays(data)
    t = time.perf_counter()
    result = fit(variant, a.take(split.train), a.take(split.val), settings)
    test = a.take(split.test)
    err = mae(predict_angles(result.model, result.stats, test), test.angle_deg)
    info = {
        "epochs": len(result.history),
        "best_epoch": result.best_epoch,
        "seconds": round(time.perf_counter() - t, 1),
        "test_trials": len(split.test),
    }
    return err, info


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", type=Path, default=Path("data/paper"))
    ap.add_argument("--recipe", type=Path, default=Path("recipes/paper.toml"))
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--out", type=Path, default=Path("runs/bench-sweep"))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--study", default=f"bench-{int(time.time())}")
    ap.add_argument("--epochs", default=None, help="LOW,HIGH: search the epochs (cheaper)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    sweep_recipe = args.out / "sweep-recipe.toml"
    epochs = str(recipes.load(args.recipe).train.epochs)
    if args.epochs:
        low, high = args.epochs.split(",")
        epochs = f"{{low = {int(low)}, high = {int(high)}}}"
    sweep_recipe.write_text(args.recipe.read_text() + SHORT.format(epochs=epochs))
    base = recipes.load(sweep_recipe)

    t0 = time.perf_counter()

    def log_progress(done: int, total: int) -> None:
        print(f"[{time.perf_counter() - t0:7.0f} s] sweep: {done}/{total} finished", flush=True)

    req = sw.SweepRequest(
        recipe_path=sweep_recipe,
        study=args.study,
        trials=args.trials,
        dataset=args.dataset,
        space="model",
        out=args.out,
        record=False,
    )
    result = sw.run(req, sw.Hooks(on_progress=log_progress))
    sweep_s = time.perf_counter() - t0
    print(json.dumps({k: result[k] for k in ("states", "best", "top")}, indent=2), flush=True)
    tuned = recipes.load(args.out / "best.toml")
    variant = base.sweep.variant
    lowest = optuna.load_study(study_name=args.study, storage=result["storage"]).best_trial
    candidates = {
        "default": base.train,
        "tuned": tuned.train,  # best.toml: the one-SE rule's choice
        "lowest_cv": sw.best_recipe(base, "model", lowest).train,  # for comparison only
    }

    # The sweep is over: from here on the unseen test objects are used, for scoring only.
    rows: dict[str, dict] = {}
    scored: dict[str, dict] = {}
    for name, settings in candidates.items():
        key = settings.model_dump_json()
        if key not in scored:  # the same settings train the same model: score them once
            err, info = unseen_mae(args.dataset, settings, variant)
            scored[key] = {"unseen_test_mae_deg": round(err, 2), **info}
        rows[name] = scored[key]
        print(f"{name:9s} unseen test MAE {rows[name]['unseen_test_mae_deg']:6.2f} deg", flush=True)
    payload = {
        "variant": variant,
        "trials": args.trials,
        "sweep_seconds": round(sweep_s, 1),
        "chosen": result["best"],
        "lowest_cv": {"number": lowest.number, "value": lowest.value, "params": lowest.params},
        **rows,
        "tuned_not_worse": rows["tuned"]["unseen_test_mae_deg"]
        <= rows["default"]["unseen_test_mae_deg"],
    }
    (args.out / "result.json").write_text(json.dumps(payload, indent=2) + "\n")
    print(json.dumps(payload, indent=2))


if __name__ == "__main__":
    main()
