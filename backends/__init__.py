"""Robot backends: the MuJoCo rig (`backends.sim`) and the real robot (`backends.hardware`).

A backend knows nothing of stages or learning: it offers the verbs of `backends.base.Backend`.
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
