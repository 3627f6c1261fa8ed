"""Template objects (paper Fig. 5): a handle, the 15.6 g pole rack, and one disk on the rack.

The object frame's origin is the grasp point (the handle's centre); the rack hangs along -z.
Mass, centre of mass and moment of inertia follow from the geometry below, so the recipe
only names the material, the disk mass and the disk position.

Note on the paper's ranges: it quotes centres of mass of 77-134 mm and moments of inertia of
0.03-0.58 g·m². About the grasp point I >= m·com² (parallel axis theorem), and with the 15.6 g
rack alone m·com² >= 0.019 kg x (0.077 m)² = 0.11 g·m², so both ranges cannot hold about the
same point. We match the centre-of-mass range and report the moment of inertia about the grasp
point that follows from it (about 0.30-0.90 g·m²).
"""

from __future__ import annotations

from dataclasses import dataclass

from backends.base import ObjectSpec

# Handle: a box, held between the pads across its thickness (y). Every handle is drawn 10 mm
# thick outside, its coating included (the printed core is drawn thinner under a coating), so
# that a swing width means the same squeeze on every material.
HANDLE_HALF = (0.008, 0.005, 0.015)  # m: width (x), half-thickness (y), length (z)
HANDLE_MASS = 0.006  # kg
# Rack: a thin rod from the handle's lower end down to RACK_END.
RACK_MASS = 0.0156  # kg (paper)
RACK_START = 0.015  # m below the grasp point
RACK_END = 0.215
RACK_RADIUS = 0.003
# Disks: slotted weights on the rack, axis along the rack.
DISK_RADIUS = 0.015
DISK_HALF_THICKNESS = 0.002


@dataclass(frozen=True)
class Material:
    """A handle surface: its friction against the gel, how soft the contact is in MuJoCo, and
    the surface layer that shapes the pressure on the gel (backends.sim.contact)."""

    name: str
    mu: float
    solref_timeconst: float  # s: the nominal handle on the nominal gel (rig.contact_timeconst)
    layer_modulus_pa: float  # Young's modulus of the handle's surface layer
    layer_thickness_m: float
    coated: bool = True  # the layer is a coating on each face (False: the printed body itself)


# The layers (the gel: E 0.15 MPa, 1.5 mm, GelSettings):
# - foam: open-cell polyurethane foam tape, 1.6 mm (1/16 in, the common foam-tape gauge).
#   Gibson & Ashby, Cellular Solids (2nd ed., ch. 5): E_foam / E_solid ~ (rho_foam/rho_solid)^2;
#   at a relative density of 0.04 on a PU of E ~ 45 MPa that is 0.07 MPa, softer than the gel.
# - plastic: the printed handle itself (PLA, E ~ 3.5 GPa, datasheets); its thickness hardly
#   matters: next to the gel it is rigid.
# - tape: PTFE ("slick") tape, 0.08 mm on the plastic, E ~ 0.5 GPa (PTFE datasheets): rigid.
MATERIALS: dict[str, Material] = {
    "foam": Material("foam", 0.7, 0.008, layer_modulus_pa=7e4, layer_thickness_m=0.0016),
    "plastic": Material(
        "plastic", 0.5, 0.004, layer_modulus_pa=3.5e9, layer_thickness_m=0.005, coated=False
    ),
    "tape": Material("tape", 0.3, 0.004, layer_modulus_pa=5e8, layer_thickness_m=0.00008),
}


def _rod_inertia(mass: float, a: float, b: float) -> float:
    """Moment of inertia of a uniform thin rod from a to b about a perpendicular axis at 0."""
    return mass * (b**3 - a**3) / (3.0 * (b - a))


def object_id(material: str, disk_g: float, disk_mm: float) -> str:
    return f"{material}-{disk_g:g}g@{disk_mm:g}mm"


def make_object(material: str, disk_g: float, disk_mm: float) -> ObjectSpec:
    """The template object with the given handle material and disk, as drawn."""
    if material not in MATERIALS:
        raise ValueError(f"unknown handle material {material!r} (known: {', '.join(MATERIALS)})")
    disk_m, pos = disk_g / 1000.0, disk_mm / 1000.0
    if not RACK_START <= pos <= RACK_END:
        rack = f"{RACK_START * 1e3:g}-{RACK_END * 1e3:g} mm"
        raise ValueError(f"disk position {disk_mm:g} mm is off the rack ({rack})")
    oid = object_id(material, disk_g, disk_mm)
    return build_object(oid, material, MATERIALS[material].mu, disk_m, pos)


def build_object(
    oid: str,
    material: str,
    mu: float,
    disk_m: float,
    pos: float,
    handle_thickness_m: float = 2 * HANDLE_HALF[1],
) -> ObjectSpec:
    """An object's properties from its parts (drawn or as built: backends.sim.specimens)."""
    rack_com = 0.5 * (RACK_START + RACK_END)
    mass = HANDLE_MASS + RACK_MASS + disk_m
    com = (RACK_MASS * rack_com + disk_m * pos) / mass
    hx, _, hz = HANDLE_HALF
    handle_i = HANDLE_MASS * ((2 * hx) ** 2 + (2 * hz) ** 2) / 12.0
    disk_i = disk_m * (DISK_RADIUS**2 / 4 + (2 * DISK_HALF_THICKNESS) ** 2 / 12 + pos**2)
    moi = handle_i + _rod_inertia(RACK_MASS, RACK_START, RACK_END) + disk_i
    return ObjectSpec(
        object_id=oid,
        material=material,
        mu=mu,
        disk_mass_kg=disk_m,
        disk_pos_m=pos,
        mass_kg=mass,
        com_m=com,
        moi_kgm2=moi,
        handle_thickness_m=handle_thickness_m,
    )
