"""The rig compiles and steps for every template object, without warnings, NaNs or drift."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from backends.base import Trajectory
from backends.objects import make_object
from backends.sim import rig, specimens
from backends.sim.backend import SimBackend, SimConfig, SimNoise
from stages import grasp
from swingctl.config.recipe import load
from swingctl.rig.pipeline import plan, run_trial
from tests.conftest import RECIPES

PAPER = load(RECIPES / "paper.toml")


@pytest.mark.parametrize("spec", PAPER.object_specs(), ids=lambda s: s.object_id)
def test_every_object_compiles_and_steps_without_warnings(spec):
    model = rig.compile_model(specimens.specimen(spec, PAPER.seed))
    data = mujoco.MjData(model)
    backend = SimBackend(SimConfig(noise=SimNoise().scaled(0)))
    backend.prepare(spec, 0)
    result = grasp.run(backend, PAPER.grasp)
    mujoco.mj_step(model, data, 200)
    assert result.in_hand
    for d in (data, backend.data):
        assert all(w.number == 0 for w in d.warning), [w.number for w in d.warning]
        assert np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()
    # held firmly, the object stays put: in-hand angle within the grasp noise
    assert abs(np.rad2deg(backend.object_angle())) < 2.0


def test_template_objects_span_the_papers_centre_of_mass_range():
    coms = [s.com_m for s in PAPER.object_specs()]
    assert len(PAPER.object_specs()) == 33
    assert min(coms) == pytest.approx(0.077, abs=0.002)
    assert max(coms) == pytest.approx(0.134, abs=0.002)
    masses = sorted({round(s.disk_mass_kg * 1000, 1) for s in PAPER.object_specs()})
    assert masses == [3.7, 7.3, 14.5]


def test_object_properties_follow_from_geometry():
    o = make_object("plastic", 14.5, 210)
    # a point disk at 0.21 m dominates: I > m_disk * r^2 and com between rack's and disk's
    assert o.moi_kgm2 > 0.0145 * 0.21**2
    assert o.mass_kg == pytest.approx(0.006 + 0.0156 + 0.0145)
    assert 0.115 < o.com_m < 0.21


def test_same_seed_is_bit_identical_whatever_ran_before():
    trials = plan(PAPER)
    a_backend, b_backend = SimBackend(), SimBackend()
    run_trial(b_backend, PAPER, trials[700])  # another object and seed first
    a = run_trial(a_backend, PAPER, trials[3]).row
    b = run_trial(b_backend, PAPER, trials[3]).row
    for key in ("final_angle_deg", "steps", "grasp_offset_mm", "contact_mu"):
        assert a[key] == b[key] or (np.isnan(a[key]) and np.isnan(b[key]))
    assert np.array_equal(a["tilt"], b["tilt"]) and np.array_equal(a["shake"], b["shake"])


def test_different_seeds_differ():
    trials = plan(PAPER)
    backend = SimBackend()
    a = run_trial(backend, PAPER, trials[0]).row
    b = run_trial(backend, PAPER, trials[1]).row
    assert a["grasp_offset_mm"] != b["grasp_offset_mm"]
    assert a["contact_mu"] != b["contact_mu"]
    assert not np.array_equal(a["tilt"], b["tilt"])


def test_each_grasp_has_its_own_contact_friction_about_the_materials():
    backend = SimBackend()
    spec = make_object("plastic", 7.3, 115)
    mus = []
    for seed in range(40):
        backend.prepare(spec, seed)
        handle = backend._geom_handle
        mus.append(backend.contact_mu)
        # the grasp's friction is the one MuJoCo uses, torsion scaled with it
        assert backend.model.geom_friction[handle, 0] == backend.contact_mu
        assert backend.model.geom_friction[handle, 1] == pytest.approx(backend.contact_mu * 0.004)
    rel = np.array(mus) / spec.mu
    assert abs(rel.mean() - 1.0) < 0.03 and 0.03 < rel.std() < 0.08


def test_quasi_static_trajectories_take_the_coarse_step():
    backend = SimBackend()
    backend.prepare(make_object("tape", 3.7, 70), 0)
    n = 40
    slow = Trajectory(200.0, np.zeros(n), np.zeros(n), np.full(n, 0.005), np.full(n, 10.0))
    assert backend.execute(slow).steps == n * 5  # 1 ms
    coarse = dataclasses.replace(slow, quasi_static=True)
    assert backend.execute(coarse).steps == n * 2  # 2.5 ms
    assert backend.model.opt.timestep == pytest.approx(0.0025)
    assert backend.execute(slow).steps == n * 5 and backend.model.opt.timestep == 0.001
