"""The gel-handle contact patch: where the normal load presses, and where the contact sticks
or slips under the shear and the torsion.

MuJoCo gives the net wrench (normal force P, shear Q, torsion T); a gel sees its distribution.
The gel is a thin layer (h 1.5 mm) bonded to the sensor's rigid window, and the patch (16 x 18
mm) is many times wider than it, so the gel answers as a thin bonded layer, locally, not as a
half-space (whose rigid flat punch would load the patch's edges instead).

Pressure. A thin bonded compressible layer pressed by a flat face carries p = K delta / h in
its interior and none at the patch's free edge, where the layer bulges out; across a strip of
half width a, p(x) ~ 1 - cosh(x / L) / cosh(a / L) with L = h / sqrt(12 G / K) (bonded rubber
layers: Gent & Lindley 1959; compressible: Gent & Meinecke 1970; G, K the gel's shear and bulk
moduli). A surface layer of compliance C_l = h_l / E_l in series with the gel's C_g = h / K
shortens that edge zone to L / sqrt(1 + C_l / C_g): foam keeps its pressure nearer the edge,
plastic and tape (rigid next to the gel) let it fall off over L. The rectangle takes the
product of the two axes' profiles.

Traction. In shear a thin layer is local too: each covered cell is an elastic element that the
handle drags by its rigid displacement (u, the shear) and rotation (omega, the torsion) against
the gel's base (Kalker's simplified theory, the brush model behind FASTSIM): sticking, its
traction is w (u + omega x r), w its covered share; where that exceeds the local friction limit
mu p, the cell slips and its traction is mu p along the drag. (u, omega) are solved so that the
net shear and torsion equal MuJoCo's. With no cell at its limit this is the uniform shear plus
the torsional shear proportional to r of a fully stuck patch. Where the pressure falls to the
edge, the rim slips at any load, and the slip zone spreads inward as Q / (mu P) or T / T_max
nears 1 (Cattaneo-Mindlin; Lubkin for torsion): what GelSight slip detection reads (Yuan et
al., ICRA 2015). The element stiffness cancels: only the patch, the pressure and mu shape it.

MuJoCo puts a flat contact's friction at the patch's corners, so it can hold a torsion beyond
what a pressure patch holds (mu sum(p r)). Then the local limits scale up until the wrench is
just inside them: the patch is at (or near) full slip, and the net wrench stays MuJoCo's.
"""

from __future__ import annotations

import numpy as np

# The share of the capacity a load may reach before the limits scale up to hold it (see above):
# at exactly 1 the solution runs away (full slip has no finite drag); just below keeps it finite.
CAPACITY_MARGIN = 0.999
ITERATIONS = 40
TOLERANCE = 1e-7  # of the residual wrench, relative to the patch's capacity


def edge_length(
    gel_thickness_m: float,
    gel_modulus_pa: float,
    gel_poisson: float,
    layer_thickness_m: float,
    layer_modulus_pa: float,
) -> float:
    """The width (m) of the zone at the patch's edge over which the pressure falls to zero."""
    shear = gel_modulus_pa / (2 * (1 + gel_poisson))
    bulk = gel_modulus_pa / (3 * (1 - 2 * gel_poisson))
    gel_alone = gel_thickness_m / np.sqrt(12 * shear / bulk)
    layer_share = (layer_thickness_m / layer_modulus_pa) / (gel_thickness_m / bulk)
    return float(gel_alone / np.sqrt(1 + layer_share))


def pressure_share(covered: np.ndarray, edge_distances: np.ndarray, edge_m: float) -> np.ndarray:
    """(F, N) share of the normal load on each cell (rows sum to 1 where anything is covered).

    edge_distances: (F, N, 4) m, each cell's distance to the patch's edges (two per axis);
    edge_m: `edge_length` (0: uniform pressure)."""
    p = covered.copy()
    if edge_m > 0:
        d = np.maximum(edge_distances, 0.0) / edge_m
        for lo, hi in ((d[..., 0], d[..., 1]), (d[..., 2], d[..., 3])):
            # 1 - cosh(x / L) / cosh(a / L), with x = (lo - hi) / 2 and a = (lo + hi) / 2
            p *= 1 - (np.exp(-lo) + np.exp(-hi)) / (1 + np.exp(-(lo + hi)))
    return p / np.maximum(p.sum(-1, keepdims=True), 1e-300)


def capacity_ratio(
    cap: np.ndarray, rel_x: np.ndarray, rel_z: np.ndarray, shear: np.ndarray, torque: np.ndarray
) -> np.ndarray:
    """(F,) |Q| / (mu P) + |T| / (mu sum p r): at most 1 means the load is inside the friction
    limits (the set of holdable wrenches is convex and holds both extremes)."""
    lever = np.sqrt(rel_x * rel_x + rel_z * rel_z)
    hold_shear = np.maximum(cap.sum(-1), 1e-300)
    hold_torque = np.maximum((cap * lever).sum(-1), 1e-300)
    return np.hypot(shear[:, 0], shear[:, 1]) / hold_shear + np.abs(torque) / hold_torque


def traction(
    covered: np.ndarray,
    cap: np.ndarray | None,
    rel_x: np.ndarray,
    rel_z: np.ndarray,
    shear: np.ndarray,
    torque: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Each cell's traction (x, z), (F, N) each, whose sum is `shear` (F, 2) and whose moment
    about the origin of rel_x, rel_z is `torque` (F,), with |traction| <= cap (N, (F, N);
    None: no limit, the fully stuck patch). rel_* are the cells' positions from the patch's
    centroid (covered-share weighted), which makes the stuck solution closed-form."""
    area = np.maximum(covered.sum(-1), 1e-300)
    polar = np.maximum((covered * (rel_x * rel_x + rel_z * rel_z)).sum(-1), 1e-300)
    x = np.stack([shear[:, 0] / area, shear[:, 1] / area, torque / polar], -1)  # stuck
    tx, tz = _drag(covered, rel_x, rel_z, x)
    if cap is None:
        return tx, tz
    over = (tx * tx + tz * tz > cap * cap).any(-1) & (cap.sum(-1) > 0)
    if not over.any():
        return tx, tz
    f = np.flatnonzero(over)
    w, rx, rz, c = covered[f], rel_x[f], rel_z[f], cap[f]
    load = np.c_[shear[f], torque[f]]
    ratio = capacity_ratio(c, rx, rz, shear[f], torque[f])
    c = c * np.maximum(1.0, ratio / CAPACITY_MARGIN)[:, None]
    sx, sz = _solve(w, c, rx, rz, load, x[f])
    tx[f], tz[f] = sx, sz
    return tx, tz


def _drag(w: np.ndarray, rx: np.ndarray, rz: np.ndarray, x: np.ndarray):
    """The stuck traction w (u + omega x r) for x = (u_x, u_z, omega) per frame."""
    return w * (x[:, :1] - x[:, 2:] * rz), w * (x[:, 1:2] + x[:, 2:] * rx)


def _limited(w, c, rx, rz, x):
    """Traction with each cell capped at c, and the potential whose gradient it is."""
    tx, tz = _drag(w, rx, rz, x)
    mag = np.sqrt(tx * tx + tz * tz)
    slip = mag > c
    scale = np.where(slip, c / np.maximum(mag, 1e-300), 1.0)
    inv_w = 1.0 / np.maximum(w, 1e-300)
    # per cell: |t|^2 / 2w stuck, c|t|/w - c^2/2w slipping (continuous, convex)
    energy = np.where(slip, c * mag - 0.5 * c * c, 0.5 * mag * mag) * inv_w
    return tx * scale, tz * scale, mag, slip, scale, energy.sum(-1)


def _solve(w, c, rx, rz, load, x):
    """Damped Newton on the convex potential sum(phi) - load . x, per frame."""
    lever = np.sqrt(rx * rx + rz * rz)
    norm = np.stack([c.sum(-1), c.sum(-1), (c * lever).sum(-1)], -1)  # the capacities
    state = _limited(w, c, rx, rz, x)
    for _ in range(ITERATIONS):
        tx, tz, mag, slip, scale, energy = state
        residual = np.stack([tx.sum(-1), tz.sum(-1), (rx * tz - rz * tx).sum(-1)], -1) - load
        if (np.abs(residual) <= TOLERANCE * norm).all():
            break
        # Hessian: w B^T D B, D = I stuck, scale (I - n n^T) slipping, B = [[1,0,-rz],[0,1,rx]]
        inv = np.where(slip, 1.0 / np.maximum(mag * scale, 1e-300), 0.0)
        nx, nz = tx * inv, tz * inv
        k = w * scale
        dxx, dzz, dxz = k * (1 - nx * nx), k * (1 - nz * nz), -k * nx * nz
        h = np.empty((len(w), 3, 3))
        h[:, 0, 0], h[:, 1, 1], h[:, 0, 1] = dxx.sum(-1), dzz.sum(-1), dxz.sum(-1)
        h[:, 0, 2] = (dxz * rx - dxx * rz).sum(-1)
        h[:, 1, 2] = (dzz * rx - dxz * rz).sum(-1)
        h[:, 2, 2] = (dxx * rz * rz + dzz * rx * rx - 2 * dxz * rx * rz).sum(-1)
        h[:, 1, 0], h[:, 2, 0], h[:, 2, 1] = h[:, 0, 1], h[:, 0, 2], h[:, 1, 2]
        h += 1e-12 * np.trace(h, axis1=1, axis2=2)[:, None, None] * np.eye(3)
        step = -np.linalg.solve(h, residual[..., None])[..., 0]
        objective = energy - (load * x).sum(-1)
        alpha = np.ones(len(w))
        for _ in range(12):  # backtrack until the potential decreases (the full step, mostly)
            trial = x + alpha[:, None] * step
            state = _limited(w, c, rx, rz, trial)
            worse = state[-1] - (load * trial).sum(-1) > objective + 1e-15 * np.abs(objective)
            if not worse.any():
                break
            alpha = np.where(worse, alpha * 0.5, alpha)
        x = trial
    return state[0], state[1]
