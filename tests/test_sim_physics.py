"""The recipe's [sim.physics] table: its defaults are the sim's physics before it existed (the
same trials to the bit, the same recipe digest), a changed value changes the physics, a value
out of bounds is refused before anything runs."""

from __future__ import annotations

import numpy as np
import pytest

from backends.objects import MATERIALS
from backends.sim import rig
from backends.sim.backend import SimConfig, SimNoise
from backends.sim.gelsight import GelSettings
from swingctl.common.errors import UserError
from swingctl.config import recipe as recipes
from swingctl.config.recipe import PhysicsSettings
from swingctl.data import dataset
from swingctl.rig.factory import physics_config
from tests.conftest import RECIPES, run_cli


def physics_table(**values: float) -> str:
    """A [sim.physics] TOML table: every key at its default, `values` replacing some."""
    table = {**PhysicsSettings().model_dump(), **values}
    return "\n[sim.physics]\n" + "".join(f"{k} = {v!r}\n" for k, v in table.items())


def test_defaults_are_the_constants_of_the_sim():
    config = SimConfig(**physics_config(PhysicsSettings()))
    assert config.noise == SimNoise()
    assert config.gains == rig.ServoGains()
    assert config.gel == GelSettings()
    assert config.gel_timeconst_s == rig.GEL_TIMECONST
    assert config.angle_latency_s == 0.0
    for name, mat in MATERIALS.items():
        assert config.material_mu[name] == mat.mu
        assert config.material_timeconst_s[name] == mat.solref_timeconst


def test_bounds_and_unknown_keys_are_refused(tmp_path):
    text = (RECIPES / "smoke.toml").read_text()
    for extra, where in [
        (physics_table(tape_mu=3.0), "sim.physics.tape_mu"),
        (physics_table(gel_lag_s=0.0), "sim.physics.gel_lag_s"),
        ("\n[sim.physics]\nfoam_friction = 0.7\n", "sim.physics.foam_friction: unknown field"),
    ]:
        path = tmp_path / "bad.toml"
        path.write_text(text + extra)
        with pytest.raises(UserError, match=where):
            recipes.load(path)


def test_the_digest_moves_only_with_the_physics(tmp_path):
    smoke = recipes.load(RECIPES / "smoke.toml")
    explicit = tmp_path / "explicit.toml"
    explicit.write_text((RECIPES / "smoke.toml").read_text() + physics_table())
    changed = tmp_path / "changed.toml"
    changed.write_text((RECIPES / "smoke.toml").read_text() + physics_table(pad_kp=5000.0))
    assert recipes.load(explicit).digest() == smoke.digest()
    assert recipes.load(changed).digest() != smoke.digest()


def test_an_explicit_default_table_collects_the_same_bytes(tmp_path, home):
    """`collect recipes/smoke.toml` with and without [sim.physics] at its defaults: the same
    trial rows, bit for bit (tensors included), and the same shards byte for byte."""
    explicit = tmp_path / "smoke.toml"
    explicit.write_text((RECIPES / "smoke.toml").read_text() + physics_table())
    outs = []
    for name, recipe in (("plain", RECIPES / "smoke.toml"), ("explicit", explicit)):
        out = tmp_path / name
        res = run_cli(["collect", recipe, "--out", out, "--no-record"], home)
        assert res.returncode == 0, res.stderr
        outs.append(out)
    a, b = (dataset.read_table(o) for o in outs)
    assert a.num_rows == b.num_rows == 48
    assert a.equals(b)
    for sa, sb in zip(*(sorted((o / "shards").glob("*.parquet")) for o in outs), strict=True):
        assert sa.read_bytes() == sb.read_bytes()


def test_a_changed_value_changes_the_physics(tmp_path, home):
    """A slicker tape on the rig: the same trials (seeds, widths) end elsewhere; the drawing's mu
    (what pp is given) stays the catalogue's, the specimen's is the rig's."""
    finals, actual = [], []
    for name, extra in (("nominal", ""), ("slick", physics_table(tape_mu=0.24))):
        recipe = tmp_path / f"{name}.toml"
        text = (
            (RECIPES / "smoke.toml")
            .read_text()
            .replace("trials_per_object = 12", "trials_per_object = 4")
        )
        recipe.write_text(text + extra)
        out = tmp_path / name
        res = run_cli(
            ["collect", recipe, "--out", out, "--no-record", "--objects", "tape-7.3g@115mm"], home
        )
        assert res.returncode == 0, res.stderr
        data = dataset.load(out)
        assert np.all(data["mu"] == MATERIALS["tape"].mu)
        finals.append(data["final_angle_deg"])
        actual.append(data["actual_mu"])
    assert np.allclose(actual[1] / actual[0], 0.24 / 0.3)
    assert not np.allclose(finals[0], finals[1], equal_nan=True)


def test_a_rig_s_widths_run_at_the_sim_s_clearance(tmp_path, home):
    """A rig whose pads stand 30 mm wider on its handle: its recipe's widths (each the smoke
    recipe's + 30 mm) with width_offset_mm = 30 run the same trials as the smoke recipe (the
    same angles and fields, to rounding), and the widths it reports are the rig's."""
    text = (
        (RECIPES / "smoke.toml")
        .read_text()
        .replace("[shake]\n", "[shake]\nloosen_width_mm = 39.2\n")
    )
    text += "\n[grasp]\nwidth_mm = 35.0\n\n[swing]\nwidth_range_mm = [35.0, 39.7]\n"
    rig_recipe = tmp_path / "rig.toml"
    rig_recipe.write_text(text + physics_table(width_offset_mm=30.0))
    outs = []
    for name, recipe in (("sim", RECIPES / "smoke.toml"), ("rig", rig_recipe)):
        out = tmp_path / name
        res = run_cli(
            ["collect", recipe, "--out", out, "--no-record", "--trials-per-object", "3"], home
        )
        assert res.returncode == 0, res.stderr
        outs.append(out)
    sim, rig_ = (dataset.load(o) for o in outs)
    assert np.allclose(rig_["width_mm"], sim["width_mm"] + 30.0, atol=1e-9)
    assert np.ptp(sim["final_angle_deg"]) > 20  # trials that differ, each reproduced
    assert np.allclose(rig_["final_angle_deg"], sim["final_angle_deg"], atol=1e-3)
    assert np.allclose(rig_.tilt, sim.tilt, atol=1e-6) and np.allclose(
        rig_.shake, sim.shake, atol=1e-6
    )
    a, b = (dataset.read_swings(o)["swing_measured"] for o in outs)
    for ma, mb in zip(a, b, strict=True):  # the measured pad width, in the rig's terms
        assert np.allclose(mb[:, 2], ma[:, 2] + 0.030, atol=1e-7)
        assert np.allclose(mb[:, :2], ma[:, :2], atol=1e-7)
