"""Robot backends: the MuJoCo rig (`backends.sim`) and the real robot (`backends.hardware`).

A backend knows nothing of stages or learning: it offers the verbs of `backends.base.Backend`.
What both backends use lives here beside the interface (`objects.py`, the object catalogue;
`tactile_image.py`, drawing a gel frame): `sim/` and `hardware/` never import each other.
"""

from backends.base import (
    Backend,
    BackendError,
    ObjectSpec,
    TactileReading,
    Trajectory,
    TrajectoryResult,
)

__all__ = [
    "Backend",
    "BackendError",
    "ObjectSpec",
    "TactileReading",
    "Trajectory",
    "TrajectoryResult",
]
