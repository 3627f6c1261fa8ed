"""The gel-handle contact patch against closed forms: pressure under a flat face, the friction
limits of a circular patch (uniform pressure, Hertz: Lubkin), the slip zone under torsion, and
the net wrench held equal to the load."""

from __future__ import annotations

import numpy as np
import pytest

from backends.sim import contact, rig
from backends.sim.gelsight import GelSettings, Loads, MarkerModel

A = 0.008  # m: the circle's radius
MU, P = 0.4, 10.0


def circle(n: int = 161):
    """Cells of a fine grid inside a circle of radius A: (covered, rel_x, rel_z, r), each (1, N)."""
    xs = np.linspace(-A, A, n)
    x, z = (g.ravel() for g in np.meshgrid(xs, xs))
    inside = np.hypot(x, z) < A
    x, z = x[inside][None], z[inside][None]
    return np.ones_like(x), x, z, np.hypot(x, z)


def solve(pressure: np.ndarray, shear=(0.0, 0.0), torque=0.0, stiffness=None):
    covered, x, z, _ = circle()
    p = P * pressure / pressure.sum()
    return contact.traction(
        covered if stiffness is None else stiffness,
        MU * p,
        x,
        z,
        np.array([shear], float),
        np.array([torque], float),
    ), MU * p


def test_friction_limits_of_a_circle_uniform_and_hertz_lubkin():
    covered, x, z, r = circle()
    uniform = P * covered / covered.sum()
    assert (MU * uniform * r).sum() == pytest.approx(2 / 3 * MU * P * A, rel=0.01)
    hertz = np.sqrt(1 - (r / A) ** 2)
    hertz = P * hertz / hertz.sum()
    # Lubkin (1951): a Hertz contact turns in full slip at T = 3 pi / 16 mu P a
    assert (MU * hertz * r).sum() == pytest.approx(3 * np.pi / 16 * MU * P * A, rel=0.01)


@pytest.mark.parametrize("load", [0.8, 0.9, 0.95, 0.99])
def test_torsion_slips_from_the_rim_as_the_closed_form_says(load):
    """Uniform pressure and element stiffness (the model's thin-gel form): stuck, the traction
    grows as r; the rim reaches mu p first, at 3/4 of T_max, and then the stick radius is
    c / a = (4 (1 - T / T_max))^(1/3)."""
    covered, x, z, r = circle()
    t_max = 2 / 3 * MU * P * A
    (tx, tz), cap = solve(covered, torque=load * t_max)
    slipping = np.hypot(tx, tz) >= cap * (1 - 1e-6)
    c = r[~slipping].max()
    assert c / A == pytest.approx((4 * (1 - load)) ** (1 / 3), abs=0.03)
    assert r[slipping].min() >= c - 1e-4  # the slip zone is the annulus outside c


def test_below_three_quarters_of_the_limit_a_uniform_patch_sticks():
    covered, *_ = circle()
    (tx, tz), cap = solve(covered, torque=0.7 * 2 / 3 * MU * P * A)
    assert (np.hypot(tx, tz) < cap).all()


def test_at_the_friction_limit_the_whole_patch_slips():
    covered, *_ = circle()
    (tx, tz), cap = solve(covered, torque=1.2 * 2 / 3 * MU * P * A)
    # beyond the patch's limit (MuJoCo holds it at the corners) the limits scale to hold it
    slipping = np.hypot(tx, tz) >= cap * (1 - 1e-6) * 1.2 / contact.CAPACITY_MARGIN
    assert slipping.mean() > 0.95


@pytest.mark.parametrize("seed", range(4))
def test_the_net_wrench_is_the_load_and_no_cell_exceeds_its_limit(seed):
    rng = np.random.default_rng(seed)
    covered, x, z, r = circle()
    pressure = np.sqrt(1 - (r / A) ** 2) + 0.1
    shear = rng.normal(0, 1.0, 2)
    torque = rng.normal(0, 0.01)
    (tx, tz), cap = solve(pressure, shear, torque)
    hold = cap.sum(), (cap * r).sum()  # the patch's capacities in shear and torsion
    np.testing.assert_allclose([tx.sum(), tz.sum()], shear, rtol=0, atol=1e-6 * hold[0])
    assert (x * tz - z * tx).sum() == pytest.approx(torque, rel=0, abs=1e-6 * hold[1])
    ratio = contact.capacity_ratio(cap, x, z, shear[None], np.array([torque]))[0]
    assert np.hypot(tx, tz).max() <= cap.max() * max(1.0, ratio / contact.CAPACITY_MARGIN) + 1e-12


def test_a_thin_bonded_gel_unloads_the_edges_and_a_soft_layer_keeps_them_loaded():
    """A long strip: across it a thin bonded layer carries 1 - cosh(x / L) / cosh(a / L) (Gent &
    Meinecke), L = h / sqrt(12 G / K); a compliant surface layer shortens the edge zone."""
    a = 0.008
    x = np.linspace(-a, a, 401)[1:-1]
    far = 1.0  # the strip's ends are far away
    edges = np.stack([a + x, a - x, np.full_like(x, far), np.full_like(x, far)], -1)[None]
    covered = np.ones((1, len(x)))
    gel = GelSettings()
    e, nu, h = gel.young_modulus_pa, gel.poisson, gel.thickness_m
    length = h / np.sqrt(12 * (e / (2 * (1 + nu))) / (e / (3 * (1 - 2 * nu))))
    rigid = contact.edge_length(h, e, nu, 0.005, 3.5e9)
    assert rigid == pytest.approx(length, rel=1e-3)  # the plastic is rigid next to the gel
    closed = 1 - np.cosh(x / rigid) / np.cosh(a / rigid)
    got = contact.pressure_share(covered, edges, rigid)[0]
    np.testing.assert_allclose(got, closed / closed.sum(), rtol=1e-6)
    np.testing.assert_allclose(contact.pressure_share(covered, edges, 0.0)[0], 1 / len(x))
    foam = contact.edge_length(h, e, nu, 0.0016, 7e4)
    assert foam < 0.5 * rigid
    near_edge = np.abs(x) > a - 0.001  # the last millimetre carries more on foam
    on_foam = contact.pressure_share(covered, edges, foam)[0]
    assert on_foam[near_edge].sum() > 1.3 * got[near_edge].sum()


def test_the_field_changes_shape_as_the_torsion_nears_the_limit():
    """Stuck, the field is linear in the load; as slip spreads in from the rim (where the
    pressure falls off) the field per unit torque moves away from the stuck one, further the
    nearer the limit. Without friction limits the model
    is the fully stuck patch at every load."""
    model = MarkerModel(rig.PAD_HALF[0], rig.PAD_HALF[2], GelSettings(noise=0.0, saturation=1e6))

    def field(torque: float, friction: float) -> np.ndarray:
        loads = Loads(
            normal=np.array([P]),
            tangential=np.zeros((1, 2)),
            torsion=np.array([torque]),
            handle_centre=np.zeros((1, 2)),
            handle_axes=np.eye(2)[None],
            handle_half=(0.008, 0.015),
            friction=friction,
            edge_m=0.00135,
        )
        return model.elastic_field(loads)[0]

    pressed = field(0.0, np.inf)  # the normal load's own field

    def per_torque(torque: float, friction: float) -> np.ndarray:
        return (field(torque, friction) - pressed) / torque

    stuck = per_torque(1e-5, np.inf)
    light = per_torque(1e-6, 0.3)  # only the cells with no pressure slip
    t_max = 0.3 * P * 0.007  # about mu sum(p r) of this patch
    change = [
        np.abs(per_torque(k * t_max, 0.3) - light).max() / np.abs(light).max()
        for k in (0.01, 0.5, 0.7, 0.8, 1.2)
    ]
    assert change[0] < 0.01
    assert all(b >= a - 1e-9 for a, b in zip(change, change[1:], strict=False))
    assert change[1] < change[2] < change[3] and change[-1] > 0.2  # at the limit: full slip
    np.testing.assert_allclose(per_torque(0.9 * t_max, np.inf), stuck, rtol=1e-6)
