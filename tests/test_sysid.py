"""`swingctl sysid` and `compare`: a replay is faithful (a sim dataset replayed with its own
seeds at its own physics is itself, to float32), bad input is one line, and the fit recovers a
rig it does not know: [sim.physics] values drawn at random, a dataset collected with them, the
fit from the defaults, the true values inside the 95 % intervals of the identifiable
parameters, and the held-out final-angle error back at the repeat-noise floor."""

from __future__ import annotations

import json
import tomllib

import numpy as np

from swingctl.config.recipe import PhysicsSettings
from tests.conftest import RECIPES, run_cli


def recipe_text(trials: int, **physics: float) -> str:
    text = (RECIPES / "smoke.toml").read_text()
    text = text.replace("trials_per_object = 12", f"trials_per_object = {trials}")
    if physics:
        table = {**PhysicsSettings().model_dump(), **physics}
        text += "\n[sim.physics]\n" + "".join(f"{k} = {v!r}\n" for k, v in table.items())
    return text


def test_a_replay_at_the_datasets_own_physics_and_seeds_is_the_dataset(tiny_dataset, home):
    root, _ = tiny_dataset
    res = run_cli(
        ["compare", root, "--recipe", RECIPES / "smoke.toml", "--same-seeds", "--json"], home
    )
    assert res.returncode == 0, res.stderr
    got = json.loads(res.stdout)
    assert got["final_mae_deg"] == 0.0 and got["tactile_rmse"] == 0.0 and got["dropped"] == 0
    assert got["angle_rmse_deg"] < 1e-4  # the stored series are float32
    assert got["trials"] >= 12


def test_bad_input_is_one_line(tiny_dataset, tmp_path, home):
    root, _ = tiny_dataset
    full = tmp_path / "full"
    full.mkdir()
    (full / "x").write_text("")
    cases = [
        (["sysid", root, "--recipe", RECIPES / "smoke.toml"], "needs --out"),
        (["sysid", root, "--recipe", RECIPES / "smoke.toml", "--out", full], "not empty"),
        (["sysid", root, "--recipe", RECIPES / "smoke.toml", "--out", tmp_path / "f",
          "--params", "foam_mu,rate_error_sd"], "noise spread"),
        (["sysid", root, "--recipe", RECIPES / "smoke.toml", "--out", tmp_path / "f",
          "--params", "width_offset_mm"], "measured on the rig"),
        (["sysid", root, "--recipe", RECIPES / "smoke.toml", "--out", tmp_path / "f",
          "--heldout", "nope"], "does not hold"),
        (["compare", tmp_path, "--recipe", RECIPES / "smoke.toml"], "not a swingctl dataset"),
    ]  # fmt: skip
    for args, says in cases:
        res = run_cli(args, home)
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2, (args, res.stderr)
        assert len(lines) == 1 and lines[0].startswith("swingctl: error: ") and says in lines[0]


FITTED = ("tape_mu", "angle_latency_s")
HELDOUT = "tape-7.3g@115mm"


def draw_rig(seed: int) -> dict[str, float]:
    """A rig nobody here chose: the tape's friction 8-20 % off its default either way, the
    angle camera 5-30 ms late (foam's friction, which the swing hardly shows, is left out:
    docs/sysid.md)."""
    rng = np.random.default_rng(seed)
    return {
        "tape_mu": round(0.3 * (1 + float(rng.choice([-1, 1]) * rng.uniform(0.08, 0.20))), 4),
        "angle_latency_s": round(float(rng.uniform(0.005, 0.03)), 4),
    }


def tape_recipe(trials: int, **physics: float) -> str:
    """Three tape objects (one held out): the smoke recipe's two and a light disk far down."""
    text = recipe_text(trials, **physics).replace(
        'materials = ["foam", "tape"]', 'materials = ["tape"]'
    )
    text = text.replace(
        "disks = [[7.3, 115], [14.5, 160]]", "disks = [[7.3, 115], [14.5, 160], [3.7, 160]]"
    )
    return text.replace('unseen_test_objects = ["foam-14.5g@160mm"]', "unseen_test_objects = []")


def test_sysid_recovers_a_rig_it_does_not_know(tmp_path, home):
    truth = draw_rig(36)
    rig_recipe = tmp_path / "rig.toml"
    rig_recipe.write_text(tape_recipe(6, **truth))
    start = tmp_path / "start.toml"
    start.write_text(tape_recipe(6))
    data = tmp_path / "rig-data"
    res = run_cli(["collect", rig_recipe, "--out", data, "--no-record"], home)
    assert res.returncode == 0, res.stderr
    fit = tmp_path / "fit"
    res = run_cli(
        ["sysid", data, "--recipe", start, "--out", fit, "--params", ",".join(FITTED),
         "--heldout", HELDOUT, "--max-iters", "4", "--json"], home, timeout=600
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    got = json.loads(res.stdout)
    est = {p["name"]: p for p in got["parameters"]}
    assert set(est) == set(FITTED)
    assert all(est[n]["identifiable"] for n in FITTED)
    for name in FITTED:
        lo, hi = est[name]["interval95"]
        assert lo <= truth[name] <= hi, (name, truth[name], est[name])
    # the held-out object, before and after, against the floor: the true rig replayed
    floor = run_cli(["compare", data, "--recipe", rig_recipe, "--heldout", HELDOUT, "--json"], home)
    assert floor.returncode == 0, floor.stderr
    floor_mae = json.loads(floor.stdout)["final_mae_deg"]
    before, after = got["heldout_before"]["final_mae_deg"], got["heldout_after"]["final_mae_deg"]
    assert after <= floor_mae * 1.25 + 1.0, (before, after, floor_mae)
    # the final-angle MAE before need not be above the floor (a replay's own noise can fall
    # nearer the rig's at the wrong physics: docs/sysid.md); the angle along the swing shows
    # the wrong latency and friction plainly
    rmse = got["heldout_before"]["angle_rmse_deg"], got["heldout_after"]["angle_rmse_deg"]
    assert rmse[1] < 0.5 * rmse[0], rmse
    fitted = tomllib.loads((fit / "fitted.toml").read_text())
    assert fitted["sim"]["physics"]["tape_mu"] == est["tape_mu"]["estimate"]
    report = (fit / "report.md").read_text()
    assert "95 % interval" in report and "Identifiability" in report
    assert (fit / "sysid.rrd").stat().st_size > 0


def test_resume_continues_a_fit_and_refuses_other_inputs(tiny_dataset, tmp_path, home):
    """A finished stage is read back, not fitted again (the same estimates), and a resume with
    other --params is refused with one line."""
    root, _ = tiny_dataset
    fit = tmp_path / "fit"
    args = ["sysid", root, "--recipe", RECIPES / "smoke.toml", "--out", fit,
            "--params", "tape_mu", "--max-iters", "1", "--no-record", "--json"]  # fmt: skip
    first = run_cli(args, home, timeout=600)
    assert first.returncode == 0, first.stderr
    state = json.loads((fit / ".sysid" / "state.json").read_text())
    assert "mujoco_done" in state and "mujoco_x" in state
    again = run_cli([*args, "--resume"], home, timeout=600)
    assert again.returncode == 0, again.stderr
    a, b = json.loads(first.stdout), json.loads(again.stdout)
    assert a["parameters"] == b["parameters"]
    assert b["seconds"]["mujoco"] < a["seconds"]["mujoco"]
    other = run_cli([*args[:-6], "--params", "foam_mu", "--max-iters", "1", "--resume"], home)
    assert other.returncode == 2 and "other inputs" in other.stderr, other.stderr


def test_ctrl_c_stops_a_fit_and_resume_finishes_it(tiny_dataset, tmp_path, home):
    """SIGINT during the least squares: exit 130, one line naming --resume, the journal kept;
    `--resume` then finishes from the journaled iterate."""
    import signal
    import subprocess
    import time

    from tests.conftest import SWINGCTL, as_in_a_terminal, clean_env

    root, _ = tiny_dataset
    fit = tmp_path / "fit"
    args = ["sysid", str(root), "--recipe", str(RECIPES / "smoke.toml"), "--out", str(fit),
            "--params", "tape_mu,angle_latency_s", "--max-iters", "3", "--no-record",
            "--json"]  # fmt: skip
    proc = subprocess.Popen(
        [*SWINGCTL, *args], env=clean_env(home), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, preexec_fn=as_in_a_terminal,
    )  # fmt: skip
    state = fit / ".sysid" / "state.json"
    deadline = time.monotonic() + 300
    while proc.poll() is None and time.monotonic() < deadline:
        if state.is_file() and "mujoco_x" in state.read_text():
            break
        time.sleep(0.2)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "--resume" in lines[0], err
    assert "mujoco_x" in json.loads(state.read_text())
    done = run_cli([*args, "--resume"], home, timeout=600)
    assert done.returncode == 0, done.stderr
    assert {p["name"] for p in json.loads(done.stdout)["parameters"]} == {
        "tape_mu",
        "angle_latency_s",
    }
