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

The pressure profile and the per-frame solve are loops compiled by numba (cached beside this
file after a first compile of ~10 s): they run over every 5 ms sample of each reading
trajectory, and as array code they were 40 % of a collected trial.
"""

from __future__ import annotations

import numba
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


@numba.njit(cache=True)
def pressure_share(covered: np.ndarray, edge_distances: np.ndarray, edge_m: float) -> np.ndarray:
    """(F, N) share of the normal load on each cell (rows sum to 1 where anything is covered).

    edge_distances: (F, N, 4) m, each cell's distance to the patch's edges (two per axis);
    edge_m: `edge_length` (0: uniform pressure)."""
    p = covered.copy()
    frames, cells = covered.shape
    for f in range(frames):
        total = 0.0
        for i in range(cells):
            if edge_m > 0 and p[f, i] > 0:
                for lo, hi in ((0, 1), (2, 3)):
                    # 1 - cosh(x / L) / cosh(a / L), x = (d_lo - d_hi) / 2, a = (d_lo + d_hi) / 2
                    e_lo = np.exp(-max(edge_distances[f, i, lo], 0.0) / edge_m)
                    e_hi = np.exp(-max(edge_distances[f, i, hi], 0.0) / edge_m)
                    p[f, i] *= 1 - (e_lo + e_hi) / (1 + e_lo * e_hi)
            total += p[f, i]
        p[f] /= max(total, 1e-300)
    return p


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


@numba.njit(cache=True)
def _limited(w, c, rx, rz, x, tx, tz, mag, slip):
    """Each cell's traction capped at c (into tx, tz, mag, slip); returns the potential whose
    gradient it is (per cell |t|^2 / 2w stuck, c|t|/w - c^2/2w slipping: continuous, convex)
    and the wrench (shear x, z, torsion) the tractions add up to."""
    energy, fx, fz, torque = 0.0, 0.0, 0.0, 0.0
    for i in range(len(w)):
        sx = w[i] * (x[0] - x[2] * rz[i])
        sz = w[i] * (x[1] + x[2] * rx[i])
        m = np.sqrt(sx * sx + sz * sz)
        inv_w = 1.0 / max(w[i], 1e-300)
        slip[i] = m > c[i]
        if slip[i]:
            scale = c[i] / max(m, 1e-300)
            sx, sz = sx * scale, sz * scale
            energy += (c[i] * m - 0.5 * c[i] * c[i]) * inv_w
        else:
            energy += 0.5 * m * m * inv_w
        tx[i], tz[i], mag[i] = sx, sz, m
        fx, fz, torque = fx + sx, fz + sz, torque + rx[i] * sz - rz[i] * sx
    return energy, fx, fz, torque


@numba.njit(cache=True)
def _solve3(h, b):
    """h^-1 b for a symmetric positive definite 3 x 3 h (Gaussian elimination with pivoting)."""
    a = np.empty((3, 4))
    a[:, :3], a[:, 3] = h, b
    for col in range(3):
        pivot = col + np.argmax(np.abs(a[col:, col]))
        if pivot != col:
            row = a[col].copy()
            a[col], a[pivot] = a[pivot], row
        for r in range(col + 1, 3):
            a[r] -= a[r, col] / a[col, col] * a[col]
    out = np.empty(3)
    for r in range(2, -1, -1):
        out[r] = (a[r, 3] - (a[r, r + 1 : 3] * out[r + 1 :]).sum()) / a[r, r]
    return out


@numba.njit(cache=True)
def _solve(w, c, rx, rz, load, x0):
    """Damped Newton on the convex potential sum(phi) - load . x, frame by frame: each stops
    when its residual wrench is within TOLERANCE of the capacities (1-5 steps)."""
    frames, cells = w.shape
    out_x, out_z = np.empty_like(w), np.empty_like(w)
    mag, slip = np.empty(cells), np.empty(cells, dtype=np.bool_)
    h, residual = np.empty((3, 3)), np.empty(3)
    for f in range(frames):
        wf, cf, rxf, rzf, lf, x = w[f], c[f], rx[f], rz[f], load[f], x0[f].copy()
        tx, tz = out_x[f], out_z[f]
        norm = np.array([cf.sum(), cf.sum(), (cf * np.sqrt(rxf * rxf + rzf * rzf)).sum()])
        energy, fx, fz, torque = _limited(wf, cf, rxf, rzf, x, tx, tz, mag, slip)
        for _ in range(ITERATIONS):
            residual[0], residual[1], residual[2] = fx - lf[0], fz - lf[1], torque - lf[2]
            if (np.abs(residual) <= TOLERANCE * norm).all():
                break
            # Hessian w B^T D B, D = I stuck, scale (I - n n^T) slipping, B = [[1,0,-rz],[0,1,rx]]
            h[:] = 0.0
            for i in range(cells):
                k, nx, nz = wf[i], 0.0, 0.0
                if slip[i]:
                    k *= cf[i] / max(mag[i], 1e-300)
                    nx, nz = tx[i] / max(cf[i], 1e-300), tz[i] / max(cf[i], 1e-300)
                dxx, dzz, dxz = k * (1 - nx * nx), k * (1 - nz * nz), -k * nx * nz
                h[0, 0] += dxx
                h[1, 1] += dzz
                h[0, 1] += dxz
                h[0, 2] += dxz * rxf[i] - dxx * rzf[i]
                h[1, 2] += dzz * rxf[i] - dxz * rzf[i]
                h[2, 2] += dxx * rzf[i] ** 2 + dzz * rxf[i] ** 2 - 2 * dxz * rxf[i] * rzf[i]
            h[1, 0], h[2, 0], h[2, 1] = h[0, 1], h[0, 2], h[1, 2]
            trace = h[0, 0] + h[1, 1] + h[2, 2]
            for d in range(3):
                h[d, d] += 1e-12 * trace
            step = -_solve3(h, residual)
            objective = energy - (lf * x).sum()
            alpha = 1.0
            for _ in range(12):  # backtrack until the potential decreases (the full step, mostly)
                trial = x + alpha * step
                energy, fx, fz, torque = _limited(wf, cf, rxf, rzf, trial, tx, tz, mag, slip)
                if energy - (lf * trial).sum() <= objective + 1e-15 * abs(objective):
                    break
                alpha *= 0.5
            x = trial
    return out_x, out_z
