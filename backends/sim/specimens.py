"""Objects as specimens: each template object as a lab would have built it, not as drawn.

A printed handle core, a strip of foam tape, a disk on a printed seat: each real object differs
from its drawing by its tolerances, and each gel from the next by its cure. The paper's PP
baseline sees the drawing ("the ideal physical model"); the rig, and so the tactile signal,
meets the specimen. A specimen is fixed by its object id and the recipe's seed: the same in
every trial of it, in every worker, in every recipe with that seed (the lab's one set of
objects). The per-grasp variation (`SimNoise`) comes on top of it.

Every magnitude below is a tolerance or a scatter from a source, chosen before any run, none
from a result. One rule turns them into draws: a tolerance band +-T (what parts are made
within) is a normal with standard deviation T/2 (95 % of parts inside the band); a scatter
reported as a range of relative standard deviations is drawn at the range's middle.

- Printed core thickness +-0.25 mm: FDM parts hold +-0.2-0.3 mm on a printed dimension
  (what 3D-printing services state for FDM; the middle of that range).
- Foam and PTFE tape thickness +-10 %: pressure-sensitive tapes are sold to a gauge with
  +-10 % (tape makers' datasheets; ASTM D3652 is how it is measured). Both faces of one handle
  come off one roll: one draw per handle.
- Friction, specimen to specimen, 10 % (relative sd): tribometer scatter between specimens of
  one material pair is typically 5-15 % (ASTM G115's guide to friction measurement; the
  ASTM G219 interlaboratory study of friction of materials; Blau, Friction Science and
  Technology, 2nd ed., ch. 2). The middle of that range, beside the 5 % per grasp.
- Disk mass +-0.005 g: the disks are weighed on a 0.01 g scale (the paper's masses are quoted
  to 0.1 g); what remains is the scale's half step.
- Disk position +-1 mm: the disk sits on a printed seat on the rack (the FDM tolerance above,
  plus how it is glued; +-1 mm).
- Gel modulus, per gel (one per collection), 7.5 % (relative sd): a cast silicone's modulus
  moves with its mixing ratio and cure (for PDMS: Johnston et al., J. Micromech. Microeng. 24,
  035017, 2014, across cure temperatures; Seghir & Arscott, Sens. Actuators A 230, 2015, across
  ratios); between gels cast to one recipe it varies by 5-10 %, drawn at the middle. It scales
  the gel's compliance in the contact and its marker field.
- Gel wear over trials: no source for its size was found here, so it is not modelled.

The handle's section: every handle is drawn 10 mm thick outside (`objects.HANDLE_HALF`), so
that a swing width means the same squeeze on every material; the printed core is drawn
thinner by the coating it carries (foam 2 x 1.6 mm, PTFE tape 2 x 0.08 mm). The coating is
compliance in series with the gel (`rig.contact_timeconst`) and the layer of the contact
patch (`contact.edge_length`).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from backends import objects as obj
from backends.base import ObjectSpec


@dataclass(frozen=True)
class Tolerances:
    """How far a specimen may be from its drawing (see the module's sources and rule)."""

    core_thickness_m: float = 0.25e-3  # +- band, printed core
    coating_thickness_rel: float = 0.10  # +- band, foam and PTFE tape gauge
    mu_rel_sd: float = 0.10  # specimen-to-specimen friction scatter
    disk_mass_kg: float = 0.005e-3  # +- band, the scale's half step
    disk_pos_m: float = 1.0e-3  # +- band, the printed seat
    gel_modulus_rel_sd: float = 0.075  # gel to gel (PDMS cure)


@dataclass(frozen=True)
class Specimen:
    """One object as built: its nominal description, its actual properties (an ObjectSpec of
    the same id, with the actual mu, disk, mass, centre of mass, inertia and thickness), and
    the handle's section."""

    nominal: ObjectSpec
    actual: ObjectSpec
    core_thickness_m: float  # the printed core
    coating_thickness_m: float  # each face's coating (0 on a bare plastic handle)

    @property
    def material(self) -> obj.Material:
        return obj.MATERIALS[self.nominal.material]

    @property
    def half_thickness_m(self) -> float:
        return self.actual.handle_thickness_m / 2

    @property
    def layer_thickness_m(self) -> float:
        """The surface layer the gel presses on (contact.edge_length): the coating, or on a bare
        handle the printed body itself (rigid next to the gel whatever its thickness)."""
        return self.coating_thickness_m if self.material.coated else self.core_thickness_m / 2


def nominal(spec: ObjectSpec) -> Specimen:
    """The object exactly as drawn (specimens off: the ideal objects)."""
    mat = obj.MATERIALS[spec.material]
    coat = mat.layer_thickness_m if mat.coated else 0.0
    return Specimen(spec, spec, spec.handle_thickness_m - 2 * coat, coat)


def _rng(seed: int, object_id: str) -> np.random.Generator:
    """A generator fixed by the recipe's seed and the object's id alone (not by the trial, the
    worker or the order objects are met in)."""
    digest = hashlib.sha256(f"specimen:{seed}:{object_id}".encode()).digest()
    return np.random.default_rng([seed, int.from_bytes(digest[:8], "little")])


def specimen(spec: ObjectSpec, seed: int, tol: Tolerances = Tolerances()) -> Specimen:
    """The specimen of `spec` in the lab of `seed`: each deviation drawn once, in a fixed order."""
    ideal = nominal(spec)
    rng = _rng(seed, spec.object_id)
    band = rng.normal(0.0, 0.5, 4)  # tolerance bands: sd = half the band
    core = ideal.core_thickness_m + band[0] * tol.core_thickness_m
    coat = ideal.coating_thickness_m * (1.0 + band[1] * tol.coating_thickness_rel)
    disk_kg = spec.disk_mass_kg + band[2] * tol.disk_mass_kg
    pos = float(np.clip(spec.disk_pos_m + band[3] * tol.disk_pos_m, obj.RACK_START, obj.RACK_END))
    mu = spec.mu * max(0.5, 1.0 + rng.normal(0.0, tol.mu_rel_sd))
    actual = obj.build_object(
        spec.object_id, spec.material, mu, disk_kg, pos, handle_thickness_m=core + 2 * coat
    )
    return Specimen(spec, actual, core, coat)


def gel_modulus_factor(seed: int, tol: Tolerances = Tolerances()) -> float:
    """The collection's gel: its Young's modulus over the nominal one (one gel per lab seed)."""
    return float(max(0.5, 1.0 + _rng(seed, "gel").normal(0.0, tol.gel_modulus_rel_sd)))
