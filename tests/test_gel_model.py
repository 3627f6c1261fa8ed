"""The GelSight marker model: superposed half-space solutions, and a lag over the load history."""

from __future__ import annotations

import numpy as np
import pytest

from backends.sim import rig
from backends.sim.gelsight import GelSettings, Loads, MarkerModel

QUIET = GelSettings(noise=0.0, saturation=1e6)


def loads(n: int, normal=0.0, shear=(0.0, 0.0), torsion=0.0) -> Loads:
    """`n` frames of one load on a centred, upright handle that covers the whole face."""
    return Loads(
        normal=np.full(n, normal),
        tangential=np.tile(np.asarray(shear, float), (n, 1)),
        torsion=np.full(n, torsion),
        handle_centre=np.zeros((n, 2)),
        handle_axes=np.tile(np.eye(2), (n, 1, 1)),
        handle_half=(0.02, 0.02),
    )


@pytest.fixture
def model() -> MarkerModel:
    return MarkerModel(rig.PAD_HALF[0], rig.PAD_HALF[2], QUIET)


def test_shear_moves_markers_along_it_linearly_and_torsion_turns_them(model):
    one = model.elastic_field(loads(1, shear=(0.1, 0.0)))[0]
    two = model.elastic_field(loads(1, shear=(0.2, 0.0)))[0]
    np.testing.assert_allclose(two, 2 * one, rtol=1e-12)
    assert (one[..., 0] > 0).all() and abs(one[..., 1]).max() < 0.2 * one[..., 0].min()
    turn = model.elastic_field(loads(1, torsion=0.005))[0]
    rel = np.stack([model.marker_x, model.marker_z], -1)
    curl = rel[..., 0] * turn[..., 1] - rel[..., 1] * turn[..., 0]
    assert (curl[np.hypot(*np.moveaxis(rel, -1, 0)) > 0.003] > 0).all()  # counter-clockwise


def test_a_read_shows_the_recent_load_history_not_the_instant(model):
    """A load that jumps at the read frame shows by 1 - exp(-dt/lag) of the jump."""
    n, dt = 200, 0.005  # a second of history: the start has died out
    times = np.arange(1, n + 1) * dt
    history = loads(n, shear=(0.1, 0.0))
    history.tangential[-1] = (0.3, 0.0)
    rng = np.random.default_rng(0)
    got = model.read(history, times, rng, reads=np.array([n - 1]))[0]
    before = model.elastic_field(loads(1, shear=(0.1, 0.0)))[0]
    after = model.elastic_field(loads(1, shear=(0.3, 0.0)))[0]
    share = 1 - np.exp(-dt / QUIET.lag_s)
    pitch = np.array([model.pitch_x, -model.pitch_z])
    expected = (before + share * (after - before)) / pitch
    np.testing.assert_allclose(got, expected, rtol=1e-4, atol=1e-6)
    # given the read frame alone, after a gap, it would have snapped to the instant's load
    model.reset()
    alone = model.read(loads(1, shear=(0.3, 0.0)), times[-1:], rng)[0]
    np.testing.assert_allclose(alone, after / pitch, rtol=1e-4)
