"""The backend conformance check (backends.check) on both backends: the sim, and the hardware
backend driving the Protocol 2.0 servo emulator with the GelSight Mini video as its camera."""

from __future__ import annotations

import sys
from collections.abc import Iterator

import numpy as np
import pytest

from backends.base import Backend, BackendError, Trajectory
from backends.check import ConformanceError, check_backend, check_result
from backends.sim.backend import SimBackend, SimTrajectoryResult
from stages import tilt
from swingctl.rig.factory import sim_config


def test_the_sim_conforms(smoke_recipe) -> None:
    r = smoke_recipe
    w, f = r.grasp.width_mm / 1000.0, r.grasp.force_n
    first = check_backend(
        lambda: SimBackend(sim_config(r, render_frames=True)),
        r.object_specs()[0],
        tilt.trajectory(r.tilt, w, f),
        width_m=w,
        force_n=f,
        seed=3,
    )
    assert first.state.steps > 0 and np.isfinite(first.state.contact_mu)
    assert all(t.frame is not None for t in first.measured.tactile)


@pytest.fixture
def _quick_thread_switches() -> Iterator[None]:
    old = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)  # the SDK busy-polls the port: let the emulator answer
    yield
    sys.setswitchinterval(old)


@pytest.mark.usefixtures("_quick_thread_switches")
def test_the_hardware_backend_conforms_on_the_emulator() -> None:
    from backends.hardware.backend import HardwareBackend
    from backends.hardware.calibration import Calibration
    from backends.hardware.emulator import ServoBusEmulator, rx150_servos
    from tests.hardware.support import DATA
    from tests.hardware.test_backend import FORCE, OBJ, OBSTACLE_M, WIDTH, config
    from tests.hardware.test_backend import tilt as hw_tilt

    video = DATA / "mini_example.avi"
    if not video.is_file():
        pytest.skip(f"GelSight Mini data not found at {DATA}")
    with ServoBusEmulator(rx150_servos()) as emu:
        emu.servos[6].obstacle_tick = Calibration().gripper.width_to_tick(OBSTACLE_M)
        first = check_backend(
            lambda: HardwareBackend(config(emu, camera=str(video))),
            OBJ,
            hw_tilt(),
            width_m=WIDTH,
            force_n=FORCE,
            # real time: a busy host reads a sample a period late, or (seen at a load of 8 on
            # the 2 cores) three: 0.075 rad apart in the tilt's fastest move
            atol=0.1,
            exact_tactile=False,  # a camera's frames are not replayed by a seed
        )
    assert first.state.steps == 0 and np.isnan(first.state.grasp_offset_mm)


class _Broken(SimBackend):
    """A backend that reports millimetres where metres are due, and never refuses."""

    def execute(self, traj: Trajectory, feedback=None) -> SimTrajectoryResult:
        r = super().execute(traj, feedback)
        r.wrist_z = r.wrist_z * 1000.0 + 1.0
        return r


def test_the_check_catches_wrong_units(smoke_recipe) -> None:
    r = smoke_recipe
    w, f = r.grasp.width_mm / 1000.0, r.grasp.force_n
    traj = tilt.trajectory(r.tilt, w, f)
    with pytest.raises(ConformanceError, match="wrist_z beyond"):
        check_backend(
            lambda: _Broken(sim_config(r)), r.object_specs()[0], traj, width_m=w, force_n=f
        )


def test_use_after_close_is_refused_and_close_is_idempotent(smoke_recipe) -> None:
    r = smoke_recipe
    backend: Backend = SimBackend(sim_config(r))
    backend.close()
    backend.close()
    with pytest.raises(BackendError, match="closed; cannot prepare"):
        backend.prepare(r.object_specs()[0], 0)
    with pytest.raises(BackendError, match="closed"), backend:
        pass


def test_a_result_of_the_wrong_length_is_caught(smoke_recipe) -> None:
    r = smoke_recipe
    w, f = r.grasp.width_mm / 1000.0, r.grasp.force_n
    traj = tilt.trajectory(r.tilt, w, f)
    with SimBackend(sim_config(r)) as backend:
        backend.prepare(r.object_specs()[0], 0)
        backend.grasp(w, f)
        result = backend.execute(traj)
    result.wrist_angle = result.wrist_angle[:-1]
    with pytest.raises(ConformanceError, match="wrist_angle is not"):
        check_result(result, traj, "execute")
