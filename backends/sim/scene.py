"""The compiled rig's solids as plain shapes (backends.base.Shape), for the 3D recording:
read from the MJCF that is simulated, so the picture never drifts from the physics."""

from __future__ import annotations

import mujoco

from backends.base import Shape

_KINDS = {  # by int: MuJoCo's enum does not hash as the geom_type array's ints do
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
}


def shapes(m: mujoco.MjModel) -> tuple[Shape, ...]:
    """Every box, capsule and cylinder of `m` (other geoms have no solid to draw)."""

    def floats(a) -> tuple[float, ...]:
        return tuple(float(x) for x in a)

    return tuple(
        Shape(
            body="" if m.geom_bodyid[g] == 0 else m.body(m.geom_bodyid[g]).name,
            name=m.geom(g).name,
            kind=_KINDS[int(m.geom_type[g])],
            pos=floats(m.geom_pos[g]),
            size=floats(m.geom_size[g]),
            quat_wxyz=floats(m.geom_quat[g]),
            rgba=floats(m.geom_rgba[g]),
        )
        for g in range(m.ngeom)
        if int(m.geom_type[g]) in _KINDS
    )
