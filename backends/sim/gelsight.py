"""The GelSight marker model: contact forces between the pad and the handle -> marker field.

The marker displacement at each grid point superposes, over the contact points on the gel,
the surface solutions of an elastic half-space (Johnson, Contact Mechanics, 3.2 and 3.4):
- Cerruti, a tangential point load Q:  u = (1+v)/(pi E) [(1-v) Q/r + v (Q.d) d/r^3]
- Boussinesq, a normal point load P, in-plane part: u = -(1-2v)(1+v) P/(2 pi E) d/r^2
- a torsional contact torque T about the normal: u = T/(4 pi G) perp(d)/r^3
with r regularised by the gel's thickness (a point load on a layer has no singularity).
On top of the ideal solid comes what the gel itself does: a lagging (viscoelastic) response,
saturation of large displacements, and marker-tracking noise. This is the idea of Taxim's
marker model: superposition of (here analytic, not calibrated) kernels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from backends.base import FIELD_COLS, FIELD_ROWS


@dataclass(frozen=True)
class Loads:
    """Point loads on the gel face, per frame F and contact K (absent contacts carry zero)."""

    points: np.ndarray  # (F, K, 2) x, z on the gel face, m
    tangential: np.ndarray  # (F, K, 2) N, on the gel
    normal: np.ndarray  # (F, K) N, > 0 presses into the gel
    torsion: np.ndarray  # (F, K) N m about the gel's normal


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
        self.pitch_x = 2 * half_x / FIELD_COLS
        self.pitch_z = 2 * half_z / FIELD_ROWS
        # marker centres on the gel face; row 0 is the top of the pad (largest z)
        xs = -half_x + self.pitch_x * (np.arange(FIELD_COLS) + 0.5)
        zs = half_z - self.pitch_z * (np.arange(FIELD_ROWS) + 0.5)
        self.marker_x, self.marker_z = np.meshgrid(xs, zs)  # (H, W)
        self.state = np.zeros((FIELD_ROWS, FIELD_COLS, 2))
        self.time = 0.0

    def reset(self, time: float = 0.0) -> None:
        self.state[:] = 0.0
        self.time = time

    def elastic_field(self, loads: Loads) -> np.ndarray:
        """Instantaneous displacement (m), (F, H, W, 2), of the gel face under `loads`."""
        s = self.settings
        e, nu = s.young_modulus_pa, s.poisson
        g = e / (2 * (1 + nu))
        p, q = loads.points[:, None, None], loads.tangential[:, None, None]  # (F, 1, 1, K, 2)
        dx = self.marker_x[None, ..., None] - p[..., 0]  # (F, H, W, K)
        dz = self.marker_z[None, ..., None] - p[..., 1]
        r2 = dx * dx + dz * dz + s.thickness_m**2
        r3 = r2 * np.sqrt(r2)
        qx, qz = q[..., 0], q[..., 1]
        qd = qx * dx + qz * dz
        c = (1 + nu) / (np.pi * e)
        r = np.sqrt(r2)
        b = -(1 - 2 * nu) * (1 + nu) * loads.normal[:, None, None] / (2 * np.pi * e) / r2
        t = loads.torsion[:, None, None] / (4 * np.pi * g) / r3
        ux = c * ((1 - nu) * qx / r + nu * qd * dx / r3) + b * dx - t * dz
        uz = c * ((1 - nu) * qz / r + nu * qd * dz / r3) + b * dz + t * dx
        return np.stack([ux.sum(-1), uz.sum(-1)], axis=-1)

    def read(self, loads: Loads, times: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The fields the camera sees at `times` (float32, F x H x W x 2, marker pitches).

        Image convention: the last axis is (right, down) on the gel image, so rows grow
        downward (gel -z) as in a camera frame. The lag runs frame to frame from the state
        left by the previous read."""
        s = self.settings
        u = self.elastic_field(loads)
        target = np.stack([u[..., 0] / self.pitch_x, -u[..., 1] / self.pitch_z], axis=-1)
        out = np.empty_like(target)
        for i, t in enumerate(times):
            alpha = 1.0 - np.exp(-max(t - self.time, 0.0) / s.lag_s)
            self.state += alpha * (target[i] - self.state)
            self.time = t
            out[i] = self.state
        mag = np.linalg.norm(out, axis=-1, keepdims=True)
        gain = s.saturation * np.tanh(mag / s.saturation) / np.maximum(mag, 1e-12)
        seen = out * gain + rng.normal(0.0, s.noise, out.shape)
        return seen.astype(np.float32)
