"""Reset via the recycle box: open the gripper, the object falls into the box, and the box
returns it to the pick-up pose (never exactly: the next `prepare` draws a new grasp offset)."""

from __future__ import annotations

from backends.base import Backend


def run(backend: Backend) -> bool:
    """Returns whether the object reached the box."""
    return backend.reset()
