"""The MJCF of the SwingBot rig: a wrist, a two-pad gripper (one pad the GelSight), a template
object held by its handle, and the recycle box below.

Frames: world z up; the grasp axis (the pads' normal) is y; the object swings in the x-z plane.
The hand's joints are the wrist's vertical slide and its rotation about the grasp axis, each
driven by a servo-like position actuator (gains, torque limit). Each pad is a slide joint along
y with a position actuator whose force range is the gripper's current limit, which makes the
pair behave like a Dynamixel in current-based position mode: a goal width and a force limit.

Contact choices follow what was measured on MuJoCo 4.0.1: a box handle with condim 4 and
elliptic cones at a 1 ms step gives a final angle that is smooth and monotonic in the width.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco

from backends import objects as obj
from backends.sim.specimens import Specimen

TIMESTEP = 0.001
# The step of quasi-static trajectories (grasp, tilt, release, the fall into the box): measured
# on 6 objects x 8 seeds, the tilt fields move by 5% of their between-object spread and the
# final angles by 1-3 deg (sd, trial by trial) against 1 ms, at 40% of the steps; 5 ms moved the
# 45° torsion by a third of its spread. The shake (stick-slip) and the swing keep 1 ms: at
# 2.5 ms the shake's fields shrank by 18%.
COARSE_TIMESTEP = 0.0025
HOME_Z = 0.35  # m: the grasp point's height above the recycle box floor at home
PAD_HALF = (0.0105, 0.002, 0.009)  # m: the pad's face is 21 x 18 mm (x by z)
PAD_MASS = 0.02
HAND_MASS = 0.35
GEL_GEOM = "gel_pad"
RIGID_GEOM = "rigid_pad"
HANDLE_GEOM = "handle"
GEL_CONTACTS = 8  # contacts the gel sensor reports (box-box gives at most 8)
CONTACT_FIELDS = 16  # found, force(3), torque(3), pos(3), normal(3), tangent(3)


@dataclass(frozen=True)
class ServoGains:
    """Position-servo gains and limits of the rig's actuators."""

    wrist_z_kp: float = 6000.0  # N/m
    wrist_z_kv: float = 90.0  # N s/m
    wrist_z_force: float = 80.0  # N
    wrist_angle_kp: float = 40.0  # N m/rad
    wrist_angle_kv: float = 0.5  # N m s/rad
    wrist_angle_torque: float = 4.0  # N m
    pad_kp: float = 4000.0  # N/m per pad: squeeze = kp x (half thickness - half goal width)
    pad_kv: float = 6.0  # N s/m
    gel_solref: tuple[float, float] = (0.006, 1.0)  # the GelSight pad is the soft one
    rigid_solref: tuple[float, float] = (0.002, 1.0)


def _v(*xs: float) -> str:
    return " ".join(f"{x:.6g}" for x in xs)


def handle_friction(mu: float) -> tuple[float, float, float]:
    """The handle's (sliding, torsional, rolling) friction: torsion scales with sliding."""
    return (mu, mu * 0.004, 0.0001)


# s: the handle contact's time constant of a rigid handle on the nominal gel. The handle has the
# higher priority, so MuJoCo takes its solref for both pads' contacts with it.
GEL_TIMECONST = 0.004


def contact_timeconst(
    specimen: Specimen,
    gel_modulus_factor: float = 1.0,
    material_timeconst: float | None = None,
    gel_timeconst: float = GEL_TIMECONST,
) -> float:
    """The handle contact's solref time constant: the gel in series with the handle's coating.

    MuJoCo's contact stiffness goes as 1/timeconst^2, so compliances in series add as squared
    time constants. The gel's compliance goes as 1/E; a coating's (h/E per unit area) as its
    thickness. The nominal material's time constant fixes the nominal coating's share, so an
    object as drawn on the nominal gel keeps the time constant measured before specimens.
    `material_timeconst`, `gel_timeconst`: this rig's (the recipe's [sim.physics]; None: the
    material's catalogue value)."""
    mat = specimen.material
    nominal = mat.solref_timeconst if material_timeconst is None else material_timeconst
    gel_sq = gel_timeconst**2 / gel_modulus_factor
    coat_sq = (nominal**2 - gel_timeconst**2) * (specimen.layer_thickness_m / mat.layer_thickness_m)
    return math.sqrt(gel_sq + coat_sq)


def build_xml(
    specimen: Specimen,
    gains: ServoGains = ServoGains(),
    gel_modulus_factor: float = 1.0,
    material_timeconst: float | None = None,
    gel_timeconst: float = GEL_TIMECONST,
) -> str:
    """The rig's MJCF, with `specimen` seated at the pick-up pose (in-hand angle 0)."""
    spec = specimen.actual
    hx, _, hz = obj.HANDLE_HALF
    hy = specimen.half_thickness_m
    px, py, pz = PAD_HALF
    g = gains
    timeconst = contact_timeconst(specimen, gel_modulus_factor, material_timeconst, gel_timeconst)
    solref_handle = _v(timeconst, 1.0)
    return f"""
<mujoco model="swingbot_rig">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{TIMESTEP}" integrator="implicitfast" cone="elliptic" gravity="0 0 -9.81"/>
  <size memory="4M"/>
  <default>
    <geom contype="0" conaffinity="0" condim="3" solref="0.004 1"/>
    <default class="box">
      <geom contype="2" conaffinity="2" rgba="0.55 0.5 0.4 1"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 -1 1.5" dir="0 1 -1"/>
    <geom name="box_floor" class="box" type="box" size="0.25 0.25 0.005" pos="0 0 -0.005"/>
    <geom name="box_wall_px" class="box" type="box" size="0.005 0.25 0.08" pos="0.25 0 0.08"/>
    <geom name="box_wall_nx" class="box" type="box" size="0.005 0.25 0.08" pos="-0.25 0 0.08"/>
    <geom name="box_wall_py" class="box" type="box" size="0.25 0.005 0.08" pos="0 0.25 0.08"/>
    <geom name="box_wall_ny" class="box" type="box" size="0.25 0.005 0.08" pos="0 -0.25 0.08"/>
    <body name="hand" pos="0 0 {HOME_Z}" gravcomp="1">
      <joint name="wrist_z" type="slide" axis="0 0 1" range="-0.2 0.2" damping="0.5"/>
      <joint name="wrist_angle" type="hinge" axis="0 1 0" range="-3.2 3.2" damping="0.002"/>
      <inertial pos="0 0 0.03" mass="{HAND_MASS}" diaginertia="4e-4 4e-4 2e-4"/>
      <geom name="palm" type="box" size="0.02 0.03 0.01" pos="0 0 0.035" rgba="0.2 0.2 0.25 1"/>
      <body name="gel_body" gravcomp="1">
        <joint name="grip_gel" type="slide" axis="0 -1 0" range="0.001 0.03" damping="0.2"/>
        <inertial pos="0 {-py} 0" mass="{PAD_MASS}" diaginertia="1e-6 1e-6 1e-6"/>
        <geom name="{GEL_GEOM}" type="box" size="{_v(px, py, pz)}" pos="0 {-py} 0"
              contype="1" conaffinity="1" condim="4" solref="{_v(*g.gel_solref)}"
              solimp="0.9 0.97 0.002" friction="1 0.004 0.0001" rgba="0.85 0.85 0.9 1"/>
      </body>
      <body name="rigid_body" gravcomp="1">
        <joint name="grip_rigid" type="slide" axis="0 1 0" range="0.001 0.03" damping="0.2"/>
        <inertial pos="0 {py} 0" mass="{PAD_MASS}" diaginertia="1e-6 1e-6 1e-6"/>
        <geom name="{RIGID_GEOM}" type="box" size="{_v(px, py, pz)}" pos="0 {py} 0"
              contype="1" conaffinity="1" condim="4" solref="{_v(*g.rigid_solref)}"
              friction="1 0.004 0.0001" rgba="0.3 0.3 0.35 1"/>
      </body>
    </body>
    <body name="object" pos="0 0 {HOME_Z}">
      <freejoint name="object_free"/>
      <geom name="{HANDLE_GEOM}" type="box" size="{_v(hx, hy, hz)}" mass="{obj.HANDLE_MASS}"
            contype="3" conaffinity="3" condim="4" priority="1"
            friction="{_v(*handle_friction(spec.mu))}" solref="{solref_handle}"
            rgba="0.9 0.55 0.2 1"/>
      <geom name="rack" type="capsule" fromto="0 0 {-obj.RACK_START} 0 0 {-obj.RACK_END}"
            size="{obj.RACK_RADIUS}" mass="{obj.RACK_MASS}" contype="2" conaffinity="2"
            rgba="0.7 0.7 0.7 1"/>
      <geom name="disk" type="cylinder" size="{_v(obj.DISK_RADIUS, obj.DISK_HALF_THICKNESS)}"
            pos="0 0 {-spec.disk_pos_m}" mass="{spec.disk_mass_kg}" contype="2" conaffinity="2"
            rgba="0.2 0.45 0.8 1"/>
    </body>
  </worldbody>
  <actuator>
    <position name="wrist_z" joint="wrist_z" kp="{g.wrist_z_kp}" kv="{g.wrist_z_kv}"
              forcerange="{-g.wrist_z_force} {g.wrist_z_force}" ctrlrange="-0.2 0.2"/>
    <position name="wrist_angle" joint="wrist_angle" kp="{g.wrist_angle_kp}"
              kv="{g.wrist_angle_kv}" ctrlrange="-3.2 3.2"
              forcerange="{-g.wrist_angle_torque} {g.wrist_angle_torque}"/>
    <position name="grip_gel" joint="grip_gel" kp="{g.pad_kp}" kv="{g.pad_kv}"
              ctrlrange="0 0.03" forcerange="-10 10"/>
    <position name="grip_rigid" joint="grip_rigid" kp="{g.pad_kp}" kv="{g.pad_kv}"
              ctrlrange="0 0.03" forcerange="-10 10"/>
  </actuator>
  <sensor>
    <!-- the marker model's input, computed in C at each step: the gel's and the handle's frames
         (position, then the x, y, z axes), and every gel-handle contact -->
    <framepos objtype="geom" objname="{GEL_GEOM}"/>
    <framexaxis objtype="geom" objname="{GEL_GEOM}"/>
    <frameyaxis objtype="geom" objname="{GEL_GEOM}"/>
    <framezaxis objtype="geom" objname="{GEL_GEOM}"/>
    <framepos objtype="geom" objname="{HANDLE_GEOM}"/>
    <framexaxis objtype="geom" objname="{HANDLE_GEOM}"/>
    <frameyaxis objtype="geom" objname="{HANDLE_GEOM}"/>
    <framezaxis objtype="geom" objname="{HANDLE_GEOM}"/>
    <contact name="gel_contacts" geom1="{GEL_GEOM}" geom2="{HANDLE_GEOM}" num="{GEL_CONTACTS}"
             data="found force torque pos normal tangent" reduce="maxforce"/>
  </sensor>
</mujoco>
"""


def compile_model(
    specimen: Specimen,
    gains: ServoGains = ServoGains(),
    gel_modulus_factor: float = 1.0,
    material_timeconst: float | None = None,
    gel_timeconst: float = GEL_TIMECONST,
) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(
        build_xml(specimen, gains, gel_modulus_factor, material_timeconst, gel_timeconst)
    )
