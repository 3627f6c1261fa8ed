"""Power and coverage of the findings, on objects that no recipe tests: how often each claim is
decided, and how often its 95 % interval holds the truth, by test objects and trials each.

    python benchmarks/power.py collect /tmp/power/pool            # 8 x 9 specimens, 40 trials
    python benchmarks/power.py train /tmp/i33/sister45 /tmp/power/pool /tmp/power/pred \
        --variants none,pp,tilt --seeds 0,1,2,3    # (and shake,combined in a second process)
    python benchmarks/power.py simulate /tmp/power/pred --reps 200

The sister grid at the quick recipe's size (`sister_grid_45.toml`, specimens of seed 0) trains
every variant of Table I on its 36 objects, the nine NINE held out, with each of `--seeds`,
at the quick recipe's [train]. The pool is the NINE objects built again as other specimens in
the same lab (`[sim] specimen_seed` 900-907: 72 objects, each a specimen that no recipe holds),
40 trials each. `simulate` draws many experiments from the pool: n test objects without
replacement, each its first t trials, K of the trained seeds; it decides Table I's claims as
the report does (the ensemble's error, its interval over objects and seeds, Holm over a family
of `--family` claims: Tables II and III count in it but are not simulated, so they are never
decided here and the adjusted figures are conservative), and scores each statistic's 95 %
interval against the pool's truth (every pool object, all 40 trials, the mean over every
K-subset of the seeds). Training stays the sister grid's: the test side alone is varied.
"""

from __future__ import annotations

import argparse
import itertools
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from dev_split import first_trials, held_out  # noqa: E402

from stages.train import fit, predict_angles  # noqa: E402
from swingctl.learn import family as fam  # noqa: E402
from swingctl.learn import intervals as iv  # noqa: E402
from swingctl.learn import metrics  # noqa: E402
from swingctl.learn.report import ANGLE_CLAIMS, learned  # noqa: E402
from swingctl.learn.train import load_dataset, to_arrays  # noqa: E402

GRID = ROOT / "benchmarks" / "sister_grid_45.toml"
NINE = [
    "foam-9g@130mm", "plastic-9g@130mm", "foam-13g@175mm", "plastic-13g@175mm", "foam-5g@205mm",
    "plastic-5g@205mm", "tape-9g@175mm", "tape-13g@130mm", "tape-5g@175mm",
]  # fmt: skip
POOL_SEEDS = tuple(range(900, 908))  # specimen seeds used nowhere else
POOL_TRIALS = 40
TRAIN = {"epochs": 30, "patience": 30, "batch_size": 32}  # the quick recipe's [train]
LEARNED = ("none", "pp", "tilt", "shake", "combined")


def collect(pool: Path) -> None:
    """The pool: NINE built as other specimens, one dataset per specimen seed."""
    pool.mkdir(parents=True, exist_ok=True)
    for seed in POOL_SEEDS:
        out = pool / f"specimens-{seed}"
        if (out / "manifest.json").is_file():
            continue
        recipe = pool / f"recipe-{seed}.toml"
        recipe.write_text(GRID.read_text() + f"\n[sim]\nspecimen_seed = {seed}\n")
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "swingctl", "collect", str(recipe), "--out", str(out),
             "--objects", ",".join(NINE), "--trials-per-object", str(POOL_TRIALS),
             "--workers", "2", "--no-record"],
            check=True, stdout=subprocess.DEVNULL,
        )  # fmt: skip
        print(f"specimens {seed}: {time.perf_counter() - t0:.0f} s", flush=True)


def _pool_arrays(pool: Path):
    """Every pool dataset's arrays, in seed order, with each trial's pool object and order."""
    parts = []
    for seed in POOL_SEEDS:
        data = load_dataset(pool / f"specimens-{seed}")
        parts.append((seed, data, to_arrays(data)))
    return parts


def train(dataset: str, pool: Path, pred: Path, variants: list[str], seeds: list[int]) -> None:
    pred.mkdir(parents=True, exist_ok=True)
    h = held_out(dataset, TRAIN, 15, held=NINE)
    train_arrays, val = h.arrays.take(h.split.train), h.arrays.take(h.split.val)
    val_truth = h.arrays.angle_deg[h.split.val]
    parts = _pool_arrays(pool)
    if not (pred / "pool.npz").is_file():
        objects, order, width, truth = [], [], [], []
        for seed, data, arrays in parts:
            ids = np.array([f"{o}#{seed}" for o in data["object_id"]])
            objects.append(ids)
            order.append(np.asarray(data["trial_id"]))
            width.append(arrays.width_mm)
            truth.append(arrays.angle_deg)
        np.savez(
            pred / "pool.npz",
            objects=np.concatenate(objects),
            trial_id=np.concatenate(order),
            width=np.concatenate(width),
            truth=np.concatenate(truth),
        )
    for variant in variants:
        for seed in seeds:
            out = pred / f"{variant}-{seed}.npz"
            if out.is_file():
                continue
            t0 = time.perf_counter()
            run = fit(variant, train_arrays, val, h.settings.model_copy(update={"seed": seed}))
            angles = np.concatenate([predict_angles(run.model, run.stats, a) for _, _, a in parts])
            on_val = float(np.abs(predict_angles(run.model, run.stats, val) - val_truth).mean())
            np.savez(out, angles=angles, val_mae=on_val)
            print(
                f"{variant} seed {seed}: validation {on_val:.2f} deg, best epoch "
                f"{run.best_epoch}, {time.perf_counter() - t0:.0f} s",
                flush=True,
            )


def simulate(pred: Path, reps: int, ks: list[int], ns: list[int], ts: list[int], m: int) -> None:
    pool = np.load(pred / "pool.npz")
    objects, trial_id, width, truth = (pool[k] for k in ("objects", "trial_id", "width", "truth"))
    angles: dict[str, np.ndarray] = {}
    val: dict[str, np.ndarray] = {}
    for v in LEARNED:
        files = sorted(pred.glob(f"{v}-*.npz"), key=lambda p: int(p.stem.split("-")[1]))
        angles[v] = np.stack([np.load(f)["angles"] for f in files])
        val[v] = np.array([float(np.load(f)["val_mae"]) for f in files])
        print(f"{v}: {len(files)} seeds, validation {np.round(val[v], 2).tolist()}")
    names = np.unique(objects)
    print(f"pool: {len(names)} objects, {len(objects)} trials")
    rng = np.random.default_rng(35)
    results = []
    for t, k in itertools.product(ts, ks):
        keep_t = first_trials(objects, trial_id, t)
        floor = np.full(len(objects), np.nan)
        floor[keep_t] = metrics.noise_floor(objects, width, truth, np.flatnonzero(keep_t))[1]
        subsets = list(itertools.combinations(range(len(angles["none"])), k))
        # the truth: over every pool object, its first t trials, the mean over every K-subset
        cell_truth = {
            v: np.mean([iv.ensemble_errors(angles[v][list(s)][:, keep_t], truth[keep_t]).mean()
                        for s in subsets])
            for v in LEARNED
        }  # fmt: skip
        cell_truth["noise-floor"] = float(np.abs(floor[keep_t] - truth[keep_t]).mean())
        for n in ns:
            t0 = time.perf_counter()
            tally = _experiments(objects, keep_t, truth, floor, angles, val, subsets, names,
                                 n, reps, rng, cell_truth, m)  # fmt: skip
            results.append({"t": t, "k": k, "n": n, "trials": n * t, **tally})
            print(_row(results[-1]) + f"  ({time.perf_counter() - t0:.0f} s)", flush=True)
    (pred / "power.json").write_text(json.dumps(results, indent=1) + "\n")


def _experiments(objects, keep_t, truth, floor, angles, val, subsets, names, n, reps, rng,
                 cell_truth, m) -> dict:  # fmt: skip
    decided = {c.statistic: [0, 0] for c in ANGLE_CLAIMS}  # raw, Holm
    covered = {c.statistic: 0 for c in ANGLE_CLAIMS} | {"combined": 0}
    for rep in range(reps):
        chosen = rng.choice(names, n, replace=False)
        rows = np.flatnonzero(keep_t & np.isin(objects, chosen))
        seeds = list(subsets[rng.integers(len(subsets))])
        codes, n_obj = iv.object_codes(objects[rows])
        draws = iv.draw(n_obj, seed=rep)
        y = truth[rows]
        preds = {v: angles[v][seeds][:, rows] for v in LEARNED} | {"noise-floor": floor[rows][None]}
        point = {v: float(iv.ensemble_errors(p, y).mean()) for v, p in preds.items()}
        boot = {v: iv.resampled_ensemble_means(p, y, codes, draws) for v, p in preds.items()}
        got = iv.interval(boot["combined"], n_obj, iv.ERROR)
        covered["combined"] += got is not None and got[0] <= cell_truth["combined"] <= got[1]
        claims = []
        for c in ANGLE_CLAIMS:
            a, b = c.rows
            samples = iv.combine(c.kind, boot[a], boot[b])
            est = iv.paired(c.kind, (point[a], point[b]), (boot[a], boot[b]), n_obj)
            true = float(iv.combine(c.kind, cell_truth[a], cell_truth[b]))
            covered[c.statistic] += est.interval is not None and (
                est.interval[0] <= true <= est.interval[1]
            )
            test = iv.Test.of(c.kind, est.point, samples, n_obj, c.line, c.margin)
            idle = [r for r in (a, b) if r in val and r != "none"
                    and not any(learned(val[r][s], val["none"][s]) for s in seeds)]  # fmt: skip
            claims.append(fam.Claim(c.statistic, test, "idle" if idle else ""))
        claims += [fam.Claim("not simulated", None)] * (m - len(claims))
        for c, v in zip(claims, fam.holm(claims), strict=False):
            if c.test is None:
                continue
            decided[c.text][0] += v["raw"] != iv.UNRESOLVED
            decided[c.text][1] += v["adjusted"] != iv.UNRESOLVED
    return {
        "decided_raw": {k: d[0] / reps for k, d in decided.items()},
        "decided_holm": {k: d[1] / reps for k, d in decided.items()},
        "coverage": {k: c / reps for k, c in covered.items()},
        "reps": reps,
    }


def _row(r: dict) -> str:
    short = {c.statistic: c.statistic.replace("combined", "C").replace("noise-floor", "floor")
             for c in ANGLE_CLAIMS}  # fmt: skip
    dec = " ".join(f"{short[k]} {r['decided_raw'][k]:.2f}/{r['decided_holm'][k]:.2f}"
                   for k in short)  # fmt: skip
    cov = " ".join(f"{v:.2f}" for v in r["coverage"].values())
    return f"n {r['n']:2d} t {r['t']:2d} K {r['k']}: decided raw/Holm {dec} | coverage {cov}"


def main() -> None:
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect")
    c.add_argument("pool", type=Path)
    t = sub.add_parser("train")
    t.add_argument("dataset")
    t.add_argument("pool", type=Path)
    t.add_argument("pred", type=Path)
    t.add_argument("--variants", default=",".join(LEARNED))
    t.add_argument("--seeds", default="0,1,2,3")
    s = sub.add_parser("simulate")
    s.add_argument("pred", type=Path)
    s.add_argument("--reps", type=int, default=200)
    s.add_argument("--k", default="2,3", help="training seeds per experiment")
    s.add_argument("--n", default="6,9,12,18,24", help="test objects per experiment")
    s.add_argument("--t", default="10,20,40", help="trials per test object")
    s.add_argument("--family", type=int, default=13, help="claims in the Holm family")
    a = ap.parse_args()
    if a.cmd == "collect":
        collect(a.pool)
    elif a.cmd == "train":
        seeds = [int(x) for x in a.seeds.split(",")]
        train(a.dataset, a.pool, a.pred, a.variants.split(","), seeds)
    else:
        ints = [[int(x) for x in v.split(",")] for v in (a.k, a.n, a.t)]
        simulate(a.pred, a.reps, *ints, a.family)


if __name__ == "__main__":
    main()
