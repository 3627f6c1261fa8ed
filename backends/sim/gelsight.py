"""The GelSight marker model: the handle's load on the pad -> marker field.

MuJoCo resolves a flat box-on-box contact into a few corner points whose share of the load
jumps from step to step; a gel sees a pressure patch instead. So the model takes from the
contacts only what is physical and robust, the net wrench (normal force, shear, and torque
about the pad's normal), and distributes it over the contact patch (backends.sim.contact: the
pressure of a thin bonded gel layer, stick and slip under local friction limits). The gel is
discretised at the marker pitch, and each cell's load displaces the markers by the surface
solutions of an elastic half-space (Johnson, Contact Mechanics, 3.2 and 3.4):
- Cerruti, a tangential point load Q:  u = (1+v)/(pi E) [(1-v) Q/r + v (Q.d) d/r^3]
- Boussinesq, a normal point load P, in-plane part: u = -(1-2v)(1+v) P/(2 pi E) d/r^2
with r regularised by the gel's thickness (a point load on a layer has no singularity). The
kernels depend only on the grid, so a frame's field is one matrix product. On top of the
ideal solid comes what the gel itself does: a lagging (viscoelastic) response, saturation of
large displacements, and marker-tracking noise. This is the idea of Taxim's marker model:
superposition of (here analytic, not calibrated) kernels.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from backends.base import FIELD_COLS, FIELD_ROWS
from backends.sim import contact


@dataclass(frozen=True)
class Loads:
    """The handle's net load on the gel per frame F, in the pad's frame (x, z span the face)."""

    normal: np.ndarray  # (F,) N, > 0 presses into the gel
    tangential: np.ndarray  # (F, 2) N, on the gel
    torsion: np.ndarray  # (F,) N m about the pad's normal, taken at the handle's centre
    handle_centre: np.ndarray  # (F, 2) m, on the gel face
    handle_axes: np.ndarray  # (F, 2, 2) rows: the handle's width and length axes on the face
    handle_half: tuple[float, float]  # m: the handle face's half width and half length
    friction: float = np.inf  # the contact's sliding friction (inf: the patch never slips)
    edge_m: float = 0.0  # where the pressure falls off at the patch's edge (contact.edge_length)

    def take(self, frames: np.ndarray) -> Loads:
        """The loads of the given frames."""
        return replace(
            self,
            normal=self.normal[frames],
            tangential=self.tangential[frames],
            torsion=self.torsion[frames],
            handle_centre=self.handle_centre[frames],
            handle_axes=self.handle_axes[frames],
        )


# How far back (in lag time constants) a read looks: older loads weigh < exp(-10) = 5e-5, far below
# the marker noise's share of a field.
MEMORY = 10.0


@dataclass(frozen=True)
class GelSettings:
    young_modulus_pa: float = 1.5e5  # soft silicone
    poisson: float = 0.45
    thickness_m: float = 0.0015  # regularises r near a load
    lag_s: float = 0.03  # first-order viscoelastic time constant
    saturation: float = 1.5  # marker pitches: displacements beyond this saturate
    noise: float = 0.01  # marker pitches, standard deviation per marker and frame


class MarkerModel:
    """Turns the gel's contact loads into the H x W x 2 marker field, in marker pitches."""

    def __init__(self, half_x: float, half_z: float, settings: GelSettings = GelSettings()):
        self.settings = settings
        self.half_x, self.half_z = half_x, half_z
        self.pitch_x = 2 * half_x / FIELD_COLS
        self.pitch_z = 2 * half_z / FIELD_ROWS
        # marker centres on the gel face; row 0 is the top of the pad (largest z)
        xs = -half_x + self.pitch_x * (np.arange(FIELD_COLS) + 0.5)
        zs = half_z - self.pitch_z * (np.arange(FIELD_ROWS) + 0.5)
        self.marker_x, self.marker_z = np.meshgrid(xs, zs)  # (H, W)
        self.cells = np.stack([self.marker_x.ravel(), self.marker_z.ravel()], axis=-1)  # (N, 2)
        # one matrix from a frame's cell loads (shear x, z per cell, then pressure per cell)
        # to its flat marker displacement field: a batch of frames is one BLAS product
        self.kernel = np.ascontiguousarray(np.hstack(self._kernels()).T)  # (3N, 2N)
        self.state = np.zeros(3 * len(self.cells))  # the lagged cell loads
        self.time = 0.0

    @property
    def kernel_shape(self) -> tuple[int, int, int]:
        """A field's shape: (H, W, 2)."""
        return (FIELD_ROWS, FIELD_COLS, 2)

    def reset(self, time: float = 0.0) -> None:
        self.state[:] = 0.0
        self.time = time

    def _kernels(self) -> tuple[np.ndarray, np.ndarray]:
        """Displacement (m) of every marker per unit load on every cell, as matrices from loads
        to the flat field (marker, u axis): (2N, 2N) for tangential loads (cell, load axis),
        (2N, N) for normal ones."""
        s = self.settings
        e, nu = s.young_modulus_pa, s.poisson
        d = self.cells[:, None, :] - self.cells[None, :, :]  # (marker, cell, 2)
        r2 = (d * d).sum(-1) + s.thickness_m**2
        r = np.sqrt(r2)
        c = (1 + nu) / (np.pi * e)
        eye = np.eye(2)[None, None]
        cerruti = c * (
            (1 - nu) * eye / r[..., None, None]
            + nu * d[..., :, None] * d[..., None, :] / (r2 * r)[..., None, None]
        )
        boussinesq = -(1 - 2 * nu) * (1 + nu) / (2 * np.pi * e) * d / r2[..., None]
        n = len(self.cells)
        q = np.ascontiguousarray(cerruti.transpose(0, 2, 1, 3).reshape(2 * n, 2 * n))
        return q, np.ascontiguousarray(boussinesq.transpose(0, 2, 1).reshape(2 * n, n))

    def _along(self, loads: Loads) -> list[np.ndarray]:
        """(F, N) each cell's distance from the handle's centre along its width and length."""
        dx = self.cells[:, 0] - loads.handle_centre[:, :1]  # (F, N)
        dz = self.cells[:, 1] - loads.handle_centre[:, 1:]
        out = []
        for k in range(2):
            t = dx * loads.handle_axes[:, k, :1]
            t += dz * loads.handle_axes[:, k, 1:]
            out.append(t)
        return out

    def coverage(self, loads: Loads, along: list[np.ndarray] | None = None) -> np.ndarray:
        """(F, N) share of each gel cell under the handle's face, with soft edges one pitch
        wide, so the patch moves smoothly with the grasp offset and the in-hand angle."""
        w = None
        # per handle axis k (width, length): clip((half - |distance along k|) / pitch + 0.5),
        # in place: this runs on every 5 ms sample of a reading trajectory
        pitches = (self.pitch_x, self.pitch_z)
        for t, half, pitch in zip(
            along or self._along(loads), loads.handle_half, pitches, strict=True
        ):
            t = np.abs(t)
            np.subtract(half, t, out=t)
            t /= pitch
            t += 0.5
            np.minimum(np.maximum(t, 0.0, out=t), 1.0, out=t)
            w = t if w is None else np.multiply(w, t, out=w)
        assert w is not None  # two handle axes
        return w

    def edge_distances(self, loads: Loads, along: list[np.ndarray] | None = None) -> np.ndarray:
        """(F, N, 4) m: each cell's distance to the contact patch's edges, two per axis: the
        handle's width edges or the pad's side edges, the pad's top and bottom edges or the
        handle's ends, whichever is nearer (the patch is where the two faces overlap)."""
        along = along or self._along(loads)
        out = np.empty((*along[0].shape, 4))
        pad = (self.half_x, self.half_z)
        for k, t in enumerate(along):
            half = loads.handle_half[k]
            np.minimum(half + t, pad[k] + self.cells[:, k], out=out[..., 2 * k])
            np.minimum(half - t, pad[k] - self.cells[:, k], out=out[..., 2 * k + 1])
        return out

    def cell_loads(self, loads: Loads) -> np.ndarray:
        """The net wrench distributed over the contact patch, per frame: (F, 3N), each cell's
        shear (x, z) then each cell's pressure (backends.sim.contact: a thin bonded layer,
        stick and slip under the friction limits)."""
        along = self._along(loads)
        w = self.coverage(loads, along)
        n = w.shape[1]
        share = w / np.maximum(w.sum(-1, keepdims=True), 1e-12)
        centroid = share @ self.cells
        rel_x = self.cells[:, 0] - centroid[:, :1]  # (F, N)
        rel_z = self.cells[:, 1] - centroid[:, 1:]
        # torque about the centroid: the net shear acts at the handle's centre
        arm = loads.handle_centre - centroid
        shear = loads.tangential
        torque = loads.torsion + arm[:, 0] * shear[:, 1] - arm[:, 1] * shear[:, 0]
        pressure = contact.pressure_share(w, self.edge_distances(loads, along), loads.edge_m)
        pressure *= np.maximum(loads.normal, 0.0)[:, None]
        cap = None if np.isinf(loads.friction) else loads.friction * pressure
        out = np.empty((len(w), 3 * n))
        out[:, 0 : 2 * n : 2], out[:, 1 : 2 * n : 2] = contact.traction(
            w, cap, rel_x, rel_z, shear, torque
        )
        out[:, 2 * n :] = pressure
        return out

    def _field(self, cell_loads: np.ndarray) -> np.ndarray:
        """(F, 3N) cell loads -> (F, H, W, 2) displacement (m) of the gel face."""
        return (cell_loads @ self.kernel).reshape(len(cell_loads), FIELD_ROWS, FIELD_COLS, 2)

    def elastic_field(self, loads: Loads) -> np.ndarray:
        """Instantaneous displacement (m), (F, H, W, 2), of the gel face under `loads`."""
        return self._field(self.cell_loads(loads))

    def rotation(self, field: np.ndarray) -> float:
        """The in-plane rotation (rad) that best explains a field (H x W x 2, marker pitches,
        image convention) about the pad's centre: least squares of a rigid turn of the markers.
        It reads the gel's elastic twist, so it follows the handle only while the handle sticks."""
        x, z = self.marker_x, self.marker_z
        dx = field[..., 0] * self.pitch_x
        dz = -field[..., 1] * self.pitch_z  # image rows grow downward
        return float((x * dz - z * dx).sum() / (x * x + z * z).sum())

    def read(
        self,
        loads: Loads,
        times: np.ndarray,
        rng: np.random.Generator,
        reads: np.ndarray | None = None,
    ) -> np.ndarray:
        """The fields the camera sees at `reads` of the load history `loads` at `times`
        (float32, R x H x W x 2, marker pitches; `reads` None: at every time).

        Image convention: the last axis is (right, down) on the gel image, so rows grow
        downward (gel -z) as in a camera frame. The lag runs through every given time from the
        state left by the previous call: given the loads at the reads alone, the first read
        after a gap would snap to that instant's load instead of the recent history's. It
        lags the cell loads, which the field follows linearly, so that only the reads need
        the (larger) field."""
        s = self.settings
        frames = len(times)
        if frames == 0:
            return np.zeros((0, FIELD_ROWS, FIELD_COLS, 2), np.float32)
        # The first-order lag state += alpha_j (load_j - state), solved in closed form at the
        # reads and at the last frame (the state the next call starts from): load j weighs
        # alpha_j exp(-(T_i - T_j) / lag) at frame i >= j, and the old state exp(-T_i / lag).
        rows = np.append(np.arange(frames) if reads is None else np.asarray(reads), frames - 1)
        elapsed = np.cumsum(np.maximum(np.diff(times, prepend=self.time), 0.0))
        alphas = -np.expm1(-np.diff(elapsed, prepend=0.0) / s.lag_s)
        age = elapsed[rows, None] - elapsed[None, :]
        weights = alphas * np.exp(-np.maximum(age, 0.0) / s.lag_s)
        weights[np.arange(frames)[None, :] > rows[:, None]] = 0.0  # a read sees no future
        # a load older than MEMORY lags before every read weighs < exp(-MEMORY): left out
        recent = np.flatnonzero(((age >= 0) & (age <= MEMORY * s.lag_s)).any(0))
        lagged = weights[:, recent] @ self.cell_loads(loads.take(recent))
        lagged += np.exp(-elapsed[rows] / s.lag_s)[:, None] * self.state
        self.state, self.time = lagged[-1].copy(), float(times[-1])
        u = self._field(lagged[:-1])
        out = np.stack([u[..., 0] / self.pitch_x, -u[..., 1] / self.pitch_z], axis=-1)
        mag = np.sqrt(out[..., :1] * out[..., :1] + out[..., 1:] * out[..., 1:])  # = norm
        gain = s.saturation * np.tanh(mag / s.saturation) / np.maximum(mag, 1e-12)
        seen = out * gain + rng.normal(0.0, s.noise, out.shape)
        return seen.astype(np.float32)
