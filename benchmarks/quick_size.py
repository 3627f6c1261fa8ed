"""Which size of the quick recipe resolves Table I's main comparisons: chosen on training objects.

    python benchmarks/quick_size.py runs/paper/dataset --trials 20 --set '{"epochs": 30}' \
        [--seeds 0,1] [--variants shake]

The paper dataset's unseen test objects are dropped first and never looked at. Its 27 training
objects replay the unseen protocol as `dev_split.py` does (six of them held out, two materials
x three (mass, position) pairs, or `--held-out`'s), each cut to its first `--trials` trials:
the data a quick recipe of that size would collect. A dataset of the sister grids
(`sister_grid*.toml`, objects that no recipe tests) replays a candidate recipe whole.

Trains none, tilt, shake and combined at the given [train] settings and prints, on the
held-out objects, each variant's error and the comparisons the report decides (touch against
none, combined against each action) with their 95 % intervals and verdicts
(`swingctl/learn/intervals.py`: whole objects resampled, widened for few objects).
With several `--seeds` each variant is trained once per seed, as `reproduce` does with a
recipe's `training_seeds`: its error is their mean and every resample also draws the seed.
`--groups 2,3` decides the claims again on each run of K consecutive seeds, as K
`training_seeds` would, and counts the claims whose verdict differs between runs of one K.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from dev_split import HELD_OUT, held_out

from stages.train import angle_model, fit, predict_angles
from swingctl.learn import intervals as iv
from swingctl.learn.report import learned

VARIANTS = ("none", "tilt", "shake", "combined")
# (statistic, kind, a, b, line): the claim is that the statistic lies below the line
CLAIMS: tuple[tuple[str, iv.Kind, str, str, float], ...] = (
    ("combined - none", "difference", "combined", "none", 0.0),
    ("combined / none", "ratio", "combined", "none", 0.5),
    ("tilt / none", "ratio", "tilt", "none", 0.75),
    ("combined - tilt", "difference", "combined", "tilt", 0.0),
    ("combined - shake", "difference", "combined", "shake", 0.0),
)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset")
    ap.add_argument("--trials", type=int, default=20, help="trials per object")
    ap.add_argument("--seeds", default="0", help="training seeds, comma-separated")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--set", default="{}", help="[train] overrides as JSON")
    ap.add_argument(
        "--held-out",
        default=",".join(HELD_OUT),
        help="objects to hold out, comma-separated (default: dev_split.py's six)",
    )
    ap.add_argument(
        "--groups",
        default="",
        help="run sizes K, comma-separated: decide the claims again on each run of K "
        "consecutive seeds and count the verdicts that differ between runs of one size",
    )
    ap.add_argument("--save", help="an .npz of each variant's residuals, seed by seed")
    args = ap.parse_args()
    held = args.held_out.split(",")
    h = held_out(args.dataset, json.loads(args.set), args.trials, held=held)
    settings, split, arrays, test, truth = h.settings, h.split, h.arrays, h.test, h.truth
    val, val_truth = arrays.take(split.val), arrays.angle_deg[split.val]
    seeds = [int(k) for k in args.seeds.split(",")]
    variants = args.variants.split(",")
    print(f"{args.trials} trials per object: {h.describe()}", flush=True)
    codes, n = iv.object_codes(h.objects[split.test])
    draws = iv.draw(n)
    errors: dict[str, np.ndarray] = {}
    residuals: dict[str, list[np.ndarray]] = {}
    val_mae: dict[str, list[float]] = {}
    for variant in variants:
        rows, val_mae[variant] = [], []
        for seed in seeds:
            t0 = time.perf_counter()
            s = settings.model_copy(update={"seed": seed})
            run = fit(variant, arrays.take(split.train), val, s)
            model = angle_model(run.model)
            residuals.setdefault(variant, []).append(predict_angles(model, run.stats, test) - truth)
            rows.append(np.abs(residuals[variant][-1]))
            on_val = np.abs(predict_angles(model, run.stats, val) - val_truth).mean()
            val_mae[variant].append(float(on_val))
            print(f"  {variant:9s} seed {seed}: {rows[-1].mean():6.2f} deg", end="")
            print(f" (validation {on_val:.2f}, best epoch {run.best_epoch},", end="")
            print(f" {time.perf_counter() - t0:.0f} s)", flush=True)
        errors[variant] = np.stack(rows)
        interval = iv.interval(iv.resampled_means(errors[variant], codes, draws), n, iv.ERROR)
        print(f"  {variant:9s} {errors[variant].mean():6.2f} deg {iv.fmt_interval(interval)}")
    if args.save:
        np.savez(args.save, codes=codes, **{v: np.stack(r) for v, r in residuals.items()})
    print(f"seeds {args.seeds}:")
    _claims(errors, val_mae, list(range(len(seeds))), codes, draws, n)
    for k in [int(k) for k in args.groups.split(",") if k]:
        runs = []
        for g in [list(range(i, i + k)) for i in range(0, len(seeds) - k + 1, k)]:
            print(f"seeds {', '.join(str(seeds[i]) for i in g)}:")
            runs.append(_claims(errors, val_mae, g, codes, draws, n))
        differ = [c[0] for j, c in enumerate(CLAIMS) if len({r[j] for r in runs}) > 1]
        print(f"{len(runs)} runs of {k} seeds: the verdict differs between them on", end="")
        print(f" {len(differ)} of {len(CLAIMS)} claims {differ}", flush=True)


def _claims(
    errors: dict[str, np.ndarray],
    val_mae: dict[str, list[float]],
    group: list[int],
    codes: np.ndarray,
    draws: iv.Draws,
    n: int,
) -> list[str]:
    """Print and return each claim's verdict on the seeds `group`, as the report decides it,
    the rule for a model that learned nothing included (swingctl/learn/report.py)."""
    out = []
    for name, kind, a, b, line in CLAIMS:
        if a not in errors or b not in errors:
            out.append("")
            continue
        est = paired_claim(errors[a][group], errors[b][group], kind, codes, draws, n)
        verdict = iv.verdict(est, line)
        idle = [v for v in (a, b) if v != "none" and _learned_nothing(val_mae, v, group)]
        if idle:
            verdict = f"{iv.UNRESOLVED} ({', '.join(idle)} learned nothing)"
        print(f"  {name:17s} {est.point:+7.2f} {iv.fmt_interval(est.interval, '{:+.2f}')}", end="")
        print(f" below {line:g}: {verdict}")
        out.append(verdict)
    return out


def paired_claim(
    ea: np.ndarray, eb: np.ndarray, kind: iv.Kind, codes: np.ndarray, draws: iv.Draws, n: int
) -> iv.Estimate:
    """a / b or a - b of two variants' (seeds, trials) errors, with its interval over the
    resampled objects and seeds, as the report builds a claim's."""
    points = (float(ea.mean()), float(eb.mean()))
    samples = (iv.resampled_means(ea, codes, draws), iv.resampled_means(eb, codes, draws))
    return iv.paired(kind, points, samples, n)


def _learned_nothing(val_mae: dict[str, list[float]], variant: str, group: list[int]) -> bool:
    """No seed of `group` has a validation error that shows it learned (report.learned)."""
    if "none" not in val_mae:
        return False
    return not any(learned(val_mae[variant][i], val_mae["none"][i]) for i in group)


if __name__ == "__main__":
    main()
