"""What `swingctl sysid` may fit: the [sim.physics] keys, where each lives, and its scale.

The optimisers work in value / scale (every coordinate of order 1, so that one finite-difference
step and one trust region suit all of them); the bounds are the recipe's own (PhysicsSettings).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from swingctl.common.errors import UserError
from swingctl.config.recipe import PhysicsSettings

Where = Literal["mujoco", "gel", "signal"]


@dataclass(frozen=True)
class FitParam:
    name: str  # the [sim.physics] key
    where: Where  # the MuJoCo model, the gel's marker model, or the measurement (a signal)
    scale: float  # a typical size: the optimiser's coordinate is value / scale

    @property
    def bounds(self) -> tuple[float, float]:
        lo = hi = None
        for m in PhysicsSettings.model_fields[self.name].metadata:
            lo = getattr(m, "ge", lo)
            hi = getattr(m, "le", hi)
        assert lo is not None and hi is not None, self.name
        return float(lo), float(hi)


_DEFAULTS = PhysicsSettings()
_MUJOCO = [
    *(f"{m}_mu" for m in ("foam", "plastic", "tape")),
    *(f"{m}_timeconst_s" for m in ("foam", "plastic", "tape")),
    "gel_timeconst_s",
    "wrist_z_kp",
    "wrist_z_kv",
    "wrist_angle_kp",
    "wrist_angle_kv",
    "pad_kp",
    "pad_kv",
]
PARAMS: dict[str, FitParam] = {
    **{n: FitParam(n, "mujoco", float(getattr(_DEFAULTS, n))) for n in _MUJOCO},
    "gel_modulus_pa": FitParam("gel_modulus_pa", "gel", 1.5e5),
    "gel_lag_s": FitParam("gel_lag_s", "gel", 0.03),
    "angle_latency_s": FitParam("angle_latency_s", "signal", 0.01),
}
# Not fitted by a least-squares replay: the trajectory errors are the spread of a distribution
# (each trial draws its own), not a value a trajectory shows; a replay draws its own errors.
NOT_FITTED = (
    "rate_error_sd",
    "gripper_lag_sd_s",
    "wrist_gain_error_sd",
    "servo_wander_sd_deg",
    "servo_wander_s",
)
# Measured on the rig, not fitted: the pads' width offset (calipers on the handle). A fit of it
# from 1.2 mm off stayed at its start, and 1.5 mm off dropped a whole object (docs/sysid.md).
MEASURED = ("width_offset_mm",)


# Materials whose friction the motion does not pin down: near its default the foam's swing
# hardly moves with mu, and fits of it missed the truth in every draw (docs/sysid.md); it is
# fitted only when asked for (--params foam_mu,...).
NOT_BY_DEFAULT = ("foam",)


def default_names(materials: list[str]) -> list[str]:
    """The default fit: each present material's friction (but foam's), the wrist rotation's
    servo gain, the angle camera's latency; the gel's modulus and lag."""
    mats = [
        f"{m}_mu" for m in ("foam", "plastic", "tape") if m in materials and m not in NOT_BY_DEFAULT
    ]
    return [*mats, "wrist_angle_kp", "angle_latency_s", "gel_modulus_pa", "gel_lag_s"]


def parse(names: str | None, materials: list[str]) -> list[FitParam]:
    """`--params a,b,...` (None: the default set), each known and fittable."""
    if names is None:
        chosen = default_names(materials)
    else:
        chosen = [n.strip() for n in names.split(",") if n.strip()]
    out = []
    for n in chosen:
        if n in NOT_FITTED:
            raise UserError(f"--params: {n} is a noise spread, which sysid does not fit")
        if n in MEASURED:
            raise UserError(f"--params: {n} is measured on the rig (docs/sysid.md), not fitted")
        if n not in PARAMS:
            raise UserError(f"--params: unknown parameter {n!r} (known: {', '.join(PARAMS)})")
        out.append(PARAMS[n])
    if not out:
        raise UserError("--params names no parameter")
    return out
