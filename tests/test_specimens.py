"""Objects are specimens: each deviates from its drawing by its tolerances, fixed per object
and lab seed, and the sim builds the specimen, not the drawing."""

from __future__ import annotations

import numpy as np
import pytest

from backends.objects import make_object
from backends.sim import rig, specimens
from backends.sim.backend import SimBackend, SimConfig, SimNoise
from backends.sim.specimens import Tolerances

FOAM = make_object("foam", 7.3, 115)
TAPE = make_object("tape", 14.5, 160)


def test_a_specimen_is_fixed_by_its_object_and_seed_alone() -> None:
    a = specimens.specimen(FOAM, 0)
    assert specimens.specimen(FOAM, 0) == a  # same object, same lab: the same specimen
    assert specimens.specimen(FOAM, 1) != a  # another lab's copy
    assert specimens.specimen(make_object("foam", 7.3, 160), 0).actual.mu != a.actual.mu
    assert a.nominal == FOAM and a.actual.object_id == FOAM.object_id


def test_deviations_have_the_sizes_their_sources_give() -> None:
    """Over many labs, each deviation's spread is the one written in Tolerances (sd = half the
    tolerance band; the scatters as given), and none is biased."""
    tol = Tolerances()
    draws = [specimens.specimen(FOAM, seed) for seed in range(600)]
    core = np.array([d.core_thickness_m for d in draws]) - (0.010 - 2 * 0.0016)
    coat = np.array([d.coating_thickness_m for d in draws]) / 0.0016 - 1
    mu = np.array([d.actual.mu for d in draws]) / FOAM.mu - 1
    pos = np.array([d.actual.disk_pos_m for d in draws]) - FOAM.disk_pos_m
    for values, sd in (
        (core, tol.core_thickness_m / 2),
        (coat, tol.coating_thickness_rel / 2),
        (mu, tol.mu_rel_sd),
        (pos, tol.disk_pos_m / 2),
    ):
        assert abs(values.std() / sd - 1) < 0.12  # 600 draws: the sd within ~6 % (2 sigma 12)
        assert abs(values.mean()) < 3 * sd / np.sqrt(len(values))
    gel = np.array([specimens.gel_modulus_factor(s) for s in range(600)])
    assert abs(gel.std() / tol.gel_modulus_rel_sd - 1) < 0.12


def test_the_actual_properties_follow_from_the_actual_parts() -> None:
    s = specimens.specimen(TAPE, 3)
    a = s.actual
    assert a.handle_thickness_m == pytest.approx(s.core_thickness_m + 2 * s.coating_thickness_m)
    # the centre of mass moves with the disk: m_disk * dpos / m
    expected = TAPE.com_m + TAPE.disk_mass_kg * (a.disk_pos_m - TAPE.disk_pos_m) / TAPE.mass_kg
    assert a.com_m == pytest.approx(expected, rel=1e-3)


def test_nominal_specimens_keep_the_drawing_and_the_measured_contact() -> None:
    for material, timeconst in (("foam", 0.008), ("tape", 0.004), ("plastic", 0.004)):
        ideal = specimens.nominal(make_object(material, 7.3, 115))
        assert ideal.actual == ideal.nominal
        assert ideal.actual.handle_thickness_m == pytest.approx(0.010)
        assert rig.contact_timeconst(ideal) == pytest.approx(timeconst, rel=1e-12)


def test_the_contact_softens_with_a_thicker_foam_and_a_softer_gel() -> None:
    ideal = specimens.nominal(FOAM)
    thick = specimens.Specimen(FOAM, FOAM, ideal.core_thickness_m, 0.0016 * 1.1)
    assert rig.contact_timeconst(thick) > rig.contact_timeconst(ideal)
    assert rig.contact_timeconst(ideal, gel_modulus_factor=0.9) > rig.contact_timeconst(ideal)
    # series compliance: squared time constants add; a rigid coating adds nothing
    tape = specimens.nominal(TAPE)
    assert rig.contact_timeconst(tape, 0.81) == pytest.approx(0.004 / 0.9)


def test_the_sim_holds_the_specimen_and_reports_it() -> None:
    """The compiled handle is the specimen's thickness, its disk where the specimen's is; the
    trial state carries the actual properties; with specimens off, the drawing."""
    quiet = SimNoise().scaled(0.0)
    on = SimBackend(SimConfig(noise=quiet, specimen_seed=0))
    off = SimBackend(SimConfig(noise=quiet))
    s = specimens.specimen(FOAM, 0)
    for backend, expect in ((on, s.actual), (off, FOAM)):
        backend.prepare(FOAM, 5)
        m = backend.model
        handle = m.geom(rig.HANDLE_GEOM)
        disk = m.geom("disk")
        assert 2 * handle.size[1] == pytest.approx(expect.handle_thickness_m)
        assert -disk.pos[2] == pytest.approx(expect.disk_pos_m)
        assert m.geom_friction[handle.id][0] == pytest.approx(expect.mu)  # no per-grasp noise
        assert backend.trial_state().actual == expect
    assert on.gel.young_modulus_pa == pytest.approx(
        off.gel.young_modulus_pa * specimens.gel_modulus_factor(0)
    )


def _swing_angle(backend: SimBackend, width_mm: float) -> float:
    from stages import grasp, swing
    from swingctl.config.recipe import load
    from tests.conftest import RECIPES

    paper = load(RECIPES / "paper.toml")
    g = paper.grasp
    backend.prepare(TAPE, 0)
    grasp.run(backend, g)
    result = swing.run(backend, paper.swing, width_mm, g.width_mm / 1000.0, g.force_n)
    assert result.outcome == "ok"
    return result.final_angle_deg


def test_the_handles_thickness_moves_the_final_angle_as_much_as_the_width_does() -> None:
    """What the thickness tolerance does on the rig, measured (docs/physics.md, physics 7): on
    the same tape object with the noise off, a handle 0.4-0.5 mm thicker than drawn ends higher
    at every width, and one as much thinner ends lower, by more than the robot's repeat spread:
    a tolerance of that size hides as much of the outcome from pp as a few tenths of a mm of
    width. (It acts against the naive squeeze: see docs/physics.md.)"""
    only_core = Tolerances(0.8e-3, 0.0, 0.0, 0.0, 0.0, 0.0)  # a wide band, nothing else varies
    thickness = {
        s: specimens.specimen(TAPE, s, only_core).actual.handle_thickness_m for s in range(300)
    }
    thick = next(s for s, t in thickness.items() if t > 10.4e-3)
    thin = next(s for s, t in thickness.items() if t < 9.6e-3)
    quiet = SimNoise().scaled(0.0)
    drawn = SimBackend(SimConfig(noise=quiet))
    for width in (6.5, 8.0):
        base = _swing_angle(drawn, width)
        up = _swing_angle(
            SimBackend(SimConfig(quiet, specimen_seed=thick, tolerances=only_core)), width
        )
        down = _swing_angle(
            SimBackend(SimConfig(quiet, specimen_seed=thin, tolerances=only_core)), width
        )
        assert up - base > 3.0 and base - down > 3.0, (width, down, base, up)


def test_a_recipes_specimen_seed_builds_other_specimens_in_the_same_lab() -> None:
    """[sim] specimen_seed: new specimens of the same objects; the gel stays the lab's (the
    recipe's seed), and a recipe without it is built exactly as before."""
    from swingctl.config.recipe import Recipe
    from swingctl.rig.factory import sim_config

    base = {"seed": 4, "objects": {"materials": ["foam"], "disks": [[7.3, 115]]}}
    plain = sim_config(Recipe.model_validate(base))
    other = sim_config(Recipe.model_validate(base | {"sim": {"specimen_seed": 9}}))
    assert plain.specimen(FOAM) == specimens.specimen(FOAM, 4)
    assert other.specimen(FOAM) == specimens.specimen(FOAM, 9) != plain.specimen(FOAM)
    assert other.gel_modulus_factor == plain.gel_modulus_factor == specimens.gel_modulus_factor(4)
