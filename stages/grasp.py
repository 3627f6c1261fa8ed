"""Grasp: close the gripper on the handle at the pick-up pose (current-based position mode)."""

from __future__ import annotations

from dataclasses import dataclass

from pydantic import Field

from backends.base import Backend, TrajectoryResult
from stages.settings import Settings


class GraspSettings(Settings):
    width_mm: float = Field(5.0, gt=0, description="goal width: below the handle's thickness")
    force_n: float = Field(10.0, gt=0, description="the gripper's force (current) limit")


@dataclass
class GraspResult:
    in_hand: bool
    measured: TrajectoryResult


def run(backend: Backend, settings: GraspSettings) -> GraspResult:
    measured = backend.grasp(settings.width_mm / 1000.0, settings.force_n)
    return GraspResult(in_hand=measured.in_hand, measured=measured)
