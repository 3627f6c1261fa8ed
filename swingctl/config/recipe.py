"""Recipes: TOML experiment descriptions, validated with errors that name the field.

A recipe names the template objects, the trials, the splits, and the settings of every stage.
A bad recipe is refused before anything moves (`load` raises `UserError`).
"""

from __future__ import annotations

import difflib
import hashlib
import json
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, ValidationError, model_validator

from backends.base import ObjectSpec
from backends.hardware.config import HardwareConfig
from backends.objects import MATERIALS, make_object, object_id
from stages.deploy import DeploySettings
from stages.grasp import GraspSettings
from stages.settings import Settings
from stages.shake import ShakeSettings
from stages.swing import SwingSettings
from stages.tilt import TiltSettings
from stages.train_settings import TrainSettings
from swingctl.common.errors import UserError
from swingctl.config.sweep_table import SweepSettings


def close_matches(name: str, known: Sequence[str], n: int = 3) -> list[str]:
    """The ids most like `name`: by difflib, else by a shared material (`foam-7g` -> foam-...)."""
    found = difflib.get_close_matches(name, known, n=n, cutoff=0.5)
    if not found:
        head = name.split("@")[0].split("-")[0]
        found = [k for k in known if k.startswith(head)][:n]
    return found


def unknown_object_message(name: str, known: Sequence[str], recipe_name: str) -> str:
    near = close_matches(name, known)
    hint = f"; did you mean {' or '.join(near)}?" if near else ""
    return (
        f"unknown object {name!r} in recipe {recipe_name!r}{hint} "
        f"(`swingctl objects RECIPE` lists all {len(known)})"
    )


class ObjectSet(Settings):
    """The template objects: every handle material with every (disk mass, disk position)."""

    materials: list[str] = Field(min_length=1)
    disks: list[tuple[float, float]] = Field(min_length=1, description="[disk grams, disk mm]")
    exclude: list[str] = Field(default_factory=list, description="object ids left out")

    @model_validator(mode="after")
    def _known(self) -> ObjectSet:
        for m in self.materials:
            if m not in MATERIALS:
                raise ValueError(f"unknown material {m!r} (known: {', '.join(MATERIALS)})")
        ids = {object_id(m, g, p) for m in self.materials for g, p in self.disks}
        for x in self.exclude:
            if x not in ids:
                raise ValueError(f"exclude names unknown object {x!r}")
        return self

    def specs(self) -> list[ObjectSpec]:
        out = []
        for m in self.materials:
            for g, p in self.disks:
                if object_id(m, g, p) not in self.exclude:
                    out.append(make_object(m, g, p))
        return out


class Splits(Settings):
    seen_test_fraction: float = Field(0.1, gt=0, lt=1)
    unseen_test_objects: list[str] = Field(default_factory=list)


class PhysicsSettings(Settings):
    """The sim's physical parameters, what a lab fits to its rig (`swingctl sysid`). The
    defaults are the sim's constants before this table existed (physics 7), so a recipe
    without it collects the same data to the bit. Each key: its unit, and where its default
    and its bounds come from (docs/physics.md, docs/sysid.md)."""

    # Each material's sliding friction against the gel, as this rig's handles have it (-).
    # Default: backends/objects.py's catalogue (foam 0.7, plastic 0.5, PTFE tape 0.3); bounds:
    # the range of dry elastomer-on-solid friction (0.1 for PTFE to 1.5 for tacky silicone).
    foam_mu: float = Field(0.7, ge=0.1, le=1.5)
    plastic_mu: float = Field(0.5, ge=0.1, le=1.5)
    tape_mu: float = Field(0.3, ge=0.1, le=1.5)
    # The handle contact's MuJoCo solref time constant per material on the nominal gel (s;
    # stiffness ~ 1/timeconst^2). Default: backends/objects.py (foam 8 ms, rigid 4 ms); bounds:
    # 2 ms (two 1 ms steps, MuJoCo's stability floor) to 30 ms (a grip that sinks in visibly).
    foam_timeconst_s: float = Field(0.008, ge=0.002, le=0.03)
    plastic_timeconst_s: float = Field(0.004, ge=0.002, le=0.03)
    tape_timeconst_s: float = Field(0.004, ge=0.002, le=0.03)
    # The gel's share of every handle contact's time constant (s). Default:
    # backends/sim/rig.py GEL_TIMECONST; bounds as above.
    gel_timeconst_s: float = Field(0.004, ge=0.002, le=0.03)
    # The gel model (backends/sim/gelsight.py GelSettings): the silicone's Young's modulus (Pa;
    # soft silicone 0.15 MPa; bounds: GelSight elastomers, 0.05-0.5 MPa) and its first-order
    # viscoelastic lag (s; 30 ms; bounds 5-100 ms).
    gel_modulus_pa: float = Field(1.5e5, ge=5e4, le=5e5)
    gel_lag_s: float = Field(0.03, ge=0.005, le=0.1)
    # The servos (backends/sim/rig.py ServoGains): position gains of the wrist's slide (N/m,
    # N s/m), of its rotation (N m/rad, N m s/rad) and of each pad (N/m, N s/m). Bounds: a
    # quarter to four times the default (an XM430's P gain is set over that range).
    wrist_z_kp: float = Field(6000.0, ge=1500.0, le=24000.0)
    wrist_z_kv: float = Field(90.0, ge=22.5, le=360.0)
    wrist_angle_kp: float = Field(40.0, ge=10.0, le=160.0)
    wrist_angle_kv: float = Field(0.5, ge=0.125, le=2.0)
    pad_kp: float = Field(4000.0, ge=1000.0, le=16000.0)
    pad_kv: float = Field(6.0, ge=1.5, le=24.0)
    # Trajectory errors, per trajectory (backends/sim/backend.py SimNoise; the paper's timing
    # errors): the speed error's sd (relative), the gripper channel's lag sd (s), the wrist's
    # gain error sd (relative), the wrist's slow tracking error sd (deg) and its correlation
    # time (s). [sim] noise_scale multiplies the first four. Bounds: zero to 5x the default.
    rate_error_sd: float = Field(0.02, ge=0.0, le=0.1)
    gripper_lag_sd_s: float = Field(0.003, ge=0.0, le=0.015)
    wrist_gain_error_sd: float = Field(0.02, ge=0.0, le=0.1)
    servo_wander_sd_deg: float = Field(0.2, ge=0.0, le=1.0)
    servo_wander_s: float = Field(0.05, ge=0.005, le=0.25)
    # The in-hand angle camera's latency (s): each measured angle shows the object this long
    # before. Default 0 (the sim reads the object's pose); bounds: 0-100 ms, a USB camera's
    # exposure to delivery (docs/closed-loop.md measures the loop's tolerance over that range).
    angle_latency_s: float = Field(0.0, ge=0.0, le=0.1)
    # The rig's pads against the sim's (mm): how much wider the rig's pads stand than the
    # sim's at the same squeeze of a handle. A width the recipe asks for runs in the sim at
    # width - offset, and a width the sim measures is reported + offset, so a rig's recipe
    # (its widths are its gripper's) replays at the clearance it has on its own handle.
    # Default 0: a sim recipe's widths are the sim's. On a rig: its handle's thickness across
    # its pads (calipers) minus the sim's 10 mm. Bounds: the RX150's stock pads span 30-74 mm
    # and the sim's 0-30 mm, so a handle between them sits -20 to 70 mm off.
    width_offset_mm: float = Field(0.0, ge=-20.0, le=70.0)

    def is_default(self) -> bool:
        return self == PhysicsSettings()


class SimSettings(Settings):
    """The simulated robot's imperfections. noise_scale multiplies every actuation noise;
    specimens: each object as a lab built it, within its tolerances (backends.sim.specimens),
    fixed by the recipe's seed; false: every object exactly as drawn (the ideal objects);
    specimen_seed: builds the specimens from another seed than the recipe's, in the same lab
    (its gel and its trials' noise stay the recipe seed's): a recipe whose test objects no
    other recipe holds, or another set of specimens of the same objects (docs/results.md);
    physics: the rig's physical parameters (`PhysicsSettings`)."""

    noise_scale: float = Field(1.0, ge=0)
    render_frames: bool = False
    specimens: bool = True
    specimen_seed: int | None = None
    physics: PhysicsSettings = Field(default_factory=PhysicsSettings)


COLLECTION_FIELDS = {
    "seed",
    "backend",
    "trials_per_object",
    "objects",
    "sim",
    "grasp",
    "tilt",
    "shake",
    "swing",
}


class Recipe(Settings):
    name: str = "recipe"
    seed: int = 0
    backend: Literal["sim", "hardware"] = "sim"
    trials_per_object: int = Field(50, ge=1)
    # Every learned variant is trained on the unseen split with this many seeds ([train] seed
    # and the next ones), so that each finding's interval covers how training fell and not
    # only which objects were held out: with one seed, another seed flipped a verdict
    # (docs/first-hour.md). Table I's unseen row is their ensemble's error.
    training_seeds: int = Field(2, ge=1, le=16)
    objects: ObjectSet
    splits: Splits = Field(default_factory=Splits)
    sim: SimSettings = Field(default_factory=SimSettings)
    # the real rig (`--backend hardware`): one definition, backends/hardware/config.py
    hardware: HardwareConfig = Field(default_factory=HardwareConfig)
    grasp: GraspSettings = Field(default_factory=GraspSettings)
    tilt: TiltSettings = Field(default_factory=TiltSettings)
    shake: ShakeSettings = Field(default_factory=ShakeSettings)
    swing: SwingSettings = Field(default_factory=SwingSettings)
    train: TrainSettings = Field(default_factory=TrainSettings)
    deploy: DeploySettings = Field(default_factory=DeploySettings)
    sweep: SweepSettings = Field(default_factory=SweepSettings)

    @property
    def specimen_seed(self) -> int:
        """The seed that builds this recipe's specimens: [sim] specimen_seed, else its seed."""
        return self.seed if self.sim.specimen_seed is None else self.sim.specimen_seed

    @model_validator(mode="after")
    def _splits(self) -> Recipe:
        ids = {s.object_id for s in self.objects.specs()}
        named: set[str] = set()
        for x in self.splits.unseen_test_objects:
            if x not in ids:
                raise ValueError(f"splits.unseen_test_objects names unknown object {x!r}")
            if x in named:  # it would run with one test object fewer than written
                raise ValueError(f"splits.unseen_test_objects names {x!r} twice")
            named.add(x)
        return self

    def object_specs(self) -> list[ObjectSpec]:
        return self.objects.specs()

    def training_specs(self) -> list[ObjectSpec]:
        """The objects that are not unseen test objects: where the sim and the loop are
        designed and measured before the test objects are read."""
        unseen = set(self.splits.unseen_test_objects)
        return [s for s in self.object_specs() if s.object_id not in unseen]

    def object(self, object_id_: str) -> ObjectSpec:
        for s in self.object_specs():
            if s.object_id == object_id_:
                return s
        known = [s.object_id for s in self.object_specs()]
        raise UserError(unknown_object_message(object_id_, known, self.name))

    def as_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json")

    def digest(self) -> str:
        """A hash of what shapes the collected data: equal digests collect equal datasets.

        Learning, deploy and sweep settings are left out, so that tuning them (or a new
        setting with a default) never orphans a dataset."""
        data = self.model_dump(mode="json", include=COLLECTION_FIELDS)
        data["swing"].pop("feedback", None)  # the closed loop's sensor: deploy, not collection
        if self.sim.physics.is_default():  # today's physics: the digest it had before the table
            data["sim"].pop("physics", None)
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


def _describe(err: ValidationError, source: str) -> str:
    e = err.errors()[0]
    where = ".".join(str(p) for p in e["loc"]) or "recipe"
    msg = e["msg"].removeprefix("Value error, ")
    if e["type"] in ("extra_forbidden", "unexpected_keyword_argument"):
        msg = "unknown field"
    more = f" (and {len(err.errors()) - 1} more)" if len(err.errors()) > 1 else ""
    return f"{source}: {where}: {msg}{more}"


def from_dict(data: dict[str, Any], source: str = "recipe") -> Recipe:
    try:
        return Recipe.model_validate(data)
    except ValidationError as err:
        raise UserError(_describe(err, source)) from None


def load(path: Path | str) -> Recipe:
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such recipe file")
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise UserError(f"{path}: not a valid TOML recipe ({exc})") from None
    return from_dict(resolve_paths(data, path.parent), str(path))


HARDWARE_PATHS = ("calibration", "camera", "angle_camera")


def _is_file_path(value: object) -> bool:
    """A relative file name, not a device index ("0"), a device ("/dev/video2") or a URL."""
    if not isinstance(value, str) or not value or value.isdigit() or "://" in value:
        return False
    return not Path(value).is_absolute()


def resolve_paths(data: dict[str, Any], folder: Path) -> dict[str, Any]:
    """Relative file paths in the [hardware] table, against the recipe's own folder."""
    hw = data.get("hardware")
    if not isinstance(hw, dict):
        return data
    fixed = {
        k: str((folder / v).resolve()) if k in HARDWARE_PATHS and _is_file_path(v) else v
        for k, v in hw.items()
    }
    return {**data, "hardware": fixed}
