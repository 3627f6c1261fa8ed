"""How often `swingctl sysid` recovers a rig it does not know, and what it cannot identify.

    python benchmarks/sysid_recovery.py [--draws 5] [--trials 8] [--params foam_mu,tape_mu,...]

Each draw: [sim.physics] values drawn at random (seeded by the draw's number: each material's
friction 8-20 % off its default either way, the angle camera 5-30 ms late, and any other
--params key uniformly within +-25 % of its default, inside its bounds), `swingctl collect`
of the smoke recipe's objects with them (--trials per object), `swingctl sysid` from the
defaults with the tape 7.3 g object held out, and `swingctl compare` at the true values (the
held-out repeat-noise floor). Prints per parameter how often the truth fell inside the 95 %
interval (cluster-robust, and mujoco.sysid's iid one) and how often it was called identifiable,
the held-out final-angle MAE before / after / floor, and the time of each step.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from swingctl.config.recipe import PhysicsSettings  # noqa: E402
from swingctl.sysid.params import PARAMS  # noqa: E402

HELDOUT = "tape-7.3g@115mm"


def draw(seed: int, names: list[str]) -> dict[str, float]:
    rng = np.random.default_rng([36, seed])
    d = PhysicsSettings()
    out = {}
    for n in names:
        lo, hi = PARAMS[n].bounds
        if n.endswith("_mu"):
            v = getattr(d, n) * (1 + rng.choice([-1, 1]) * rng.uniform(0.08, 0.20))
        elif n == "angle_latency_s":
            v = rng.uniform(0.005, 0.03)
        else:
            v = getattr(d, n) * rng.uniform(0.75, 1.25)
        out[n] = round(float(min(max(v, lo), hi)), 6)
    return out


def recipe(trials: int, physics: dict[str, float]) -> str:
    text = (ROOT / "recipes" / "smoke.toml").read_text()
    text = text.replace("trials_per_object = 12", f"trials_per_object = {trials}")
    if physics:
        table = {**PhysicsSettings().model_dump(), **physics}
        text += "\n[sim.physics]\n" + "".join(f"{k} = {v!r}\n" for k, v in table.items())
    return text


def cli(*args: object) -> tuple[dict, float]:
    t0 = time.perf_counter()
    res = subprocess.run(
        [sys.executable, "-m", "swingctl", *map(str, args)], capture_output=True, text=True
    )
    if res.returncode != 0:
        raise SystemExit(res.stderr)
    dt = time.perf_counter() - t0
    return (json.loads(res.stdout) if "--json" in args else {}), dt


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--draws", type=int, default=5)
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--params", default="foam_mu,tape_mu,angle_latency_s")
    ap.add_argument("--max-iters", default="5")
    a = ap.parse_args()
    names = a.params.split(",")
    cover = {n: 0 for n in names}
    cover_iid = {n: 0 for n in names}
    ident = {n: 0 for n in names}
    rows = []
    for k in range(a.first, a.first + a.draws):
        truth = draw(k, names)
        with tempfile.TemporaryDirectory() as tmp:
            t = Path(tmp)
            (t / "rig.toml").write_text(recipe(a.trials, truth))
            (t / "start.toml").write_text(recipe(a.trials, {}))
            _, t_collect = cli("collect", t / "rig.toml", "--out", t / "data", "--no-record")
            fit, t_fit = cli(
                "sysid", t / "data", "--recipe", t / "start.toml", "--out", t / "fit",
                "--params", a.params, "--heldout", HELDOUT, "--max-iters", a.max_iters,
                "--no-record", "--json",
            )  # fmt: skip
            floor, _ = cli(
                "compare", t / "data", "--recipe", t / "rig.toml", "--heldout", HELDOUT, "--json"
            )
        line = [f"draw {k}:"]
        for p in fit["parameters"]:
            n = p["name"]
            iv = p["interval95"]
            inside = iv is not None and iv[0] <= truth[n] <= iv[1]
            h = p["iid_half_width95"]
            inside_iid = h is not None and abs(p["estimate"] - truth[n]) <= h
            cover[n] += inside
            cover_iid[n] += inside_iid
            ident[n] += p["identifiable"]
            ivs = "unbounded" if iv is None else f"[{iv[0]:.4g}, {iv[1]:.4g}]"
            flag = "in" if inside else "OUT"
            line.append(f"{n} true {truth[n]:.4g} est {p['estimate']:.4g} {ivs} {flag}"
                        f"{'' if p['identifiable'] else ' (not identifiable)'};")  # fmt: skip
        b, af = fit["heldout_before"]["final_mae_deg"], fit["heldout_after"]["final_mae_deg"]
        line.append(f"held-out MAE {b:.2f} -> {af:.2f} (floor {floor['final_mae_deg']:.2f}) deg;")
        line.append(f"collect {t_collect:.0f} s, sysid {t_fit:.0f} s ({fit['seconds']})")
        print(" ".join(line), flush=True)
        rows.append((b, af, floor["final_mae_deg"], t_fit))
    n = len(rows)
    print(f"\n{n} draws, {a.trials} trials per object, params {a.params}")
    for name in names:
        print(
            f"{name}: truth inside the 95 % interval {cover[name]}/{n} "
            f"(iid interval {cover_iid[name]}/{n}); identifiable {ident[name]}/{n}"
        )
    arr = np.array(rows)
    print(
        "held-out final-angle MAE: before {:.2f}, after {:.2f}, floor {:.2f} deg (means); "
        "sysid {:.0f} s per draw".format(*arr.mean(0))
    )


if __name__ == "__main__":
    main()
