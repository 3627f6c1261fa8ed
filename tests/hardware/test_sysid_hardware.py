"""The hardware path of `swingctl sysid` and `compare`: a dataset collected with the hardware
backend on the servo emulator (the real GelSight Mini video, rendered ArUco angle frames)
keeps its swing's series and goes through `compare` and a short `sysid` without error."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from swingctl.data import dataset
from tests.hardware.test_e2e_cli import OBJECT, lab, swingctl


@pytest.fixture
def hw_rig(tmp_path, emulator, gelsight_data):
    # the following-error guard has its own tests (test_safety); here a host stall on a
    # loaded machine (CI at load 4.5: the wrist 103 ticks behind, over the 98 allowed) must
    # not stop the collect whose dataset this test is about
    return lab(tmp_path, emulator, gelsight_data, max_following_error_rad=0.4)


def test_a_hardware_dataset_goes_through_compare_and_sysid(hw_rig, tmp_path):
    recipe, _, cwd = hw_rig
    data = tmp_path / "hw-data"
    r = swingctl("collect", str(recipe), "--objects", OBJECT, "--out", str(data), "--no-record",
                 "--json", cwd=cwd, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    s = dataset.read_swings(data)
    swung = [i for i, o in enumerate(s["outcome"]) if o == "ok"]
    assert swung, s["outcome"]
    for i in swung:  # the angle camera's readings and the servos' joints, per control sample
        t, angle = s["swing_time_s"][i], s["swing_angle_deg"][i]
        assert len(t) > 10 and len(angle) == len(t) and np.all(np.diff(t) > 0)
        assert s["swing_command"][i].shape == s["swing_measured"][i].shape == (len(t), 3)
        assert np.isfinite(s["swing_measured"][i]).all()

    res = swingctl("compare", str(data), "--recipe", str(recipe), "--json", cwd=cwd, timeout=300)
    assert res.returncode == 0, res.stderr
    gap = json.loads(res.stdout)
    assert gap["trials"] == len(swung)
    # recipes/hardware.toml's widths are the real gripper's (a 32 mm grasp, 35-39.7 mm swings)
    # and its [sim.physics] width_offset_mm (30: a 40 mm handle) runs them in the sim at the
    # same clearance to its 10 mm handle: every replay grasps and keeps the object
    assert gap["dropped"] == 0, gap
    assert math.isfinite(gap["final_mae_deg"]) and math.isfinite(gap["angle_rmse_deg"]), gap

    fit = tmp_path / "fit"
    res = swingctl(
        "sysid", str(data), "--recipe", str(recipe), "--out", str(fit),
        "--params", "foam_mu,angle_latency_s,gel_modulus_pa", "--max-iters", "1",
        "--gel-trials", "2", "--json", cwd=cwd, timeout=600,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    got = json.loads(res.stdout)
    assert [p["name"] for p in got["parameters"]] == [
        "foam_mu",
        "angle_latency_s",
        "gel_modulus_pa",
    ]
    assert got["heldout_after"]["dropped"] == 0, got["heldout_after"]
    for p in got["parameters"]:  # a finite estimate, an interval only where identifiable
        assert math.isfinite(p["estimate"]), p
        assert p["identifiable"] <= (p["interval95"] is not None), p
    for name in ("fitted.toml", "report.md", "fit.json", "sysid.rrd"):
        assert (fit / name).is_file(), name
