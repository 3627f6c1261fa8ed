"""Builds the backend a command asked for from the recipe (and, for hardware, its options)."""

from __future__ import annotations

from backends.base import Backend
from backends.sim.backend import SimBackend, SimConfig, SimNoise
from swingctl.errors import UserError
from swingctl.recipe import Recipe


def sim_config(
    recipe: Recipe, *, record_poses: bool = False, render_frames: bool = False
) -> SimConfig:
    return SimConfig(
        noise=SimNoise().scaled(recipe.sim.noise_scale),
        render_frames=recipe.sim.render_frames or render_frames,
        record_poses=record_poses,
    )


def make_backend(recipe: Recipe, name: str | None = None, **options) -> Backend:
    name = name or recipe.backend
    if name == "sim":
        return SimBackend(
            sim_config(
                recipe,
                record_poses=options.get("record_poses", False),
                render_frames=options.get("render_frames", False),
            )
        )
    if name == "hardware":
        try:
            from backends.hardware.backend import HardwareBackend, HardwareConfig
        except ImportError as exc:  # pragma: no cover - the hardware backend ships with swingctl
            raise UserError(f"hardware backend unavailable ({exc})") from None
        return HardwareBackend(
            HardwareConfig(
                **{
                    k: v
                    for k, v in options.items()
                    if v is not None and k not in ("record_poses", "render_frames")
                }
            )
        )
    raise UserError(f"unknown backend {name!r} (sim or hardware)")
