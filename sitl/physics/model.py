"""The MuJoCo model of the docking world, built in code from the config (MJCF text, compiled once).

World ENU (z up, gravity -z), bodies FLU. Names are stable and part of the interface:

- ``ground`` (plane), ``obstacle_<i>`` (spheres of ``world.obstacles``, in order)
- per vehicle ``<name>`` in (``chaser``, ``target``): body ``<name>``; collision geoms ``<name>_body`` (central
  box) and ``<name>_rotor_<i>`` (rotor discs as cylinders, i = 0..3 in PX4 quad-X motor order); sites
  ``<name>_interface`` (docking interface) and ``<name>_rotor_site_<i>``
- a vehicle with ``dynamics = "rigid"``: free joint ``<name>_root``, actuators ``<name>_motor_<i>`` (rotor thrust
  in N along body z at the rotor, with its yaw reaction torque; first-order motor lag as MuJoCo ``filterexact``
  dynamics), driven by whatever flight controller sits above it
- a vehicle with ``dynamics = "kinematic"`` is a mocap body: a motion source (``sitl.physics.target_motion``) sets
  its pose every physics step
- equality ``capture_weld`` (chaser to target, inactive until capture latches it)

The planner builds its chaser-target signed distance from :func:`vehicle_collision_shapes`, so the primitives
are defined once, here. :class:`Physics` is the one thin adapter over the MuJoCo API: the rest of ``sitl``
touches MuJoCo only through it (and the numpy views of the state it exposes for the hot loop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from dockconfig.hull import hull_primitives
from dockconfig.hull import rotor_positions as hull_rotor_positions
from sitl.config import VEHICLE_NAMES, SitlConfig

__all__ = ["VEHICLES", "N_ROTORS", "ROTOR_YAW_SIGN", "CollisionShape", "VehicleInertia", "Physics", "build_mjcf",
           "interface_offset", "is_rigid", "max_rotor_thrust", "rigid_vehicles", "rotor_positions",
           "start_position", "starts_on_ground",
           "vehicle_collision_shapes", "vehicle_inertia"]

VEHICLES: tuple[str, ...] = VEHICLE_NAMES
N_ROTORS = 4
# PX4 quad X (FRD numbering; positions in dockconfig.hull): 1 front-right CCW, 2 rear-left CCW, 3 front-left CW,
# 4 rear-right CW. A CCW prop (seen from above) pushes the body to yaw clockwise: -z in FLU.
ROTOR_YAW_SIGN: tuple[float, ...] = (-1.0, -1.0, 1.0, 1.0)


@dataclass(frozen=True)
class CollisionShape:
    """One collision primitive of a vehicle, in its body FLU frame (MuJoCo size convention)."""

    name: str            # the MuJoCo geom name
    kind: str            # "box" (size = half extents) | "cylinder" (size = radius, half height)
    size: tuple[float, ...]
    pos: tuple[float, float, float]


@dataclass(frozen=True)
class VehicleInertia:
    mass: float
    diag_inertia: tuple[float, float, float]   # about the body FLU axes through the centre of mass, kg m^2


def rotor_positions(cfg: SitlConfig, name: str) -> np.ndarray:
    """(4, 3) rotor centres in body FLU, PX4 motor order."""
    return np.array(hull_rotor_positions(cfg.airframe, cfg.vehicle(name).arm_length_m))


def _body_half_extents(cfg: SitlConfig, name: str) -> tuple[float, float, float]:
    half_xy = cfg.airframe.body_half_xy_per_arm * cfg.vehicle(name).arm_length_m
    return (half_xy, half_xy, cfg.airframe.body_half_z)


def vehicle_collision_shapes(cfg: SitlConfig, name: str) -> tuple[CollisionShape, ...]:
    """The union of primitives that is the vehicle's collision hull (``dockconfig.hull``, shared with the planner)."""
    return tuple(CollisionShape(f"{name}_{p.part}", p.kind, p.size, p.pos)
                 for p in hull_primitives(cfg.airframe, cfg.vehicle(name).arm_length_m))


def vehicle_inertia(cfg: SitlConfig, name: str) -> VehicleInertia:
    """A realistic rigid body: a central box holding ``body_mass_fraction`` of the mass, motors as point masses
    at the rotor centres. (Example: 1.2 kg, 0.17 m arm -> about diag(0.0087, 0.0087, 0.0167) kg m^2.)"""
    v = cfg.vehicle(name)
    af = cfg.sitl.airframe
    m_body = v.mass_kg * af.body_mass_fraction
    m_motor = v.mass_kg * (1.0 - af.body_mass_fraction) / N_ROTORS
    wx, wy, wz = (2.0 * e for e in _body_half_extents(cfg, name))
    ixx = m_body / 12.0 * (wy * wy + wz * wz)
    iyy = m_body / 12.0 * (wx * wx + wz * wz)
    izz = m_body / 12.0 * (wx * wx + wy * wy)
    for x, y, z in rotor_positions(cfg, name):
        ixx += m_motor * (y * y + z * z)
        iyy += m_motor * (x * x + z * z)
        izz += m_motor * (x * x + y * y)
    return VehicleInertia(v.mass_kg, (float(ixx), float(iyy), float(izz)))


def max_rotor_thrust(cfg: SitlConfig, name: str) -> float:
    """Per-rotor thrust limit, N: four of them give collective max thrust / mass = ``max_thrust_per_mass``."""
    v = cfg.vehicle(name)
    return v.mass_kg * v.max_thrust_per_mass / N_ROTORS


def is_rigid(cfg: SitlConfig, name: str) -> bool:
    """True for a vehicle flown through its rotors; False for a kinematic motion source."""
    return cfg.vehicle(name).dynamics == "rigid"


def rigid_vehicles(cfg: SitlConfig) -> tuple[str, ...]:
    """The rotor-driven vehicles, in config order (the order of their joints and actuators in the model)."""
    return tuple(name for name in VEHICLES if is_rigid(cfg, name))


def starts_on_ground(cfg: SitlConfig, name: str) -> bool:
    """True for a vehicle that boots resting on the ground, motors off: one flown by a real PX4, which boots
    disarmed on the ground and cannot take over a vehicle in the air. Every other vehicle boots airborne at its
    scenario start (the emulated flight controller boots armed in Hold)."""
    return cfg.vehicle(name).autopilot == "px4"


def start_position(cfg: SitlConfig, name: str) -> tuple[float, float, float]:
    """Where the body's origin is at boot: the scenario start, or for a vehicle that :func:`starts_on_ground`
    that start's x/y with the hull's lowest point 1 mm above the ground plane (it settles in the first steps)."""
    start = cfg.scenario.chaser_start if name == "chaser" else cfg.scenario.target_start
    x, y, z = (float(v) for v in start)
    if starts_on_ground(cfg, name):
        bottom = max(s.size[-1] - s.pos[2] for s in vehicle_collision_shapes(cfg, name))
        z = bottom + 0.001
    return (x, y, z)


def interface_offset(cfg: SitlConfig, name: str) -> tuple[float, float, float]:
    """The docking interface of a vehicle of the docking pair, body FLU (the chaser's underside, the target's top)."""
    offsets = {"chaser": cfg.docking.chaser_interface, "target": cfg.docking.target_interface}
    x, y, z = offsets[name]
    return (float(x), float(y), float(z))


def _fmt(values) -> str:
    return " ".join(f"{float(x):.9g}" for x in values)


def _yaw_quat(yaw_deg: float) -> tuple[float, float, float, float]:
    half = math.radians(yaw_deg) / 2.0
    return (math.cos(half), 0.0, 0.0, math.sin(half))


def _vehicle_xml(cfg: SitlConfig, name: str, start, rgba: str) -> str:
    inertia = vehicle_inertia(cfg, name)
    interface = interface_offset(cfg, name)
    rigid = is_rigid(cfg, name)
    mocap = "" if rigid else ' mocap="true"'
    joint = f'<freejoint name="{name}_root"/>' if rigid else ""
    lines = [
        f'<body name="{name}" pos="{_fmt(start)}" quat="{_fmt(_yaw_quat(cfg.scenario.yaw_deg))}"{mocap}>',
        joint,
        f'<inertial pos="0 0 0" mass="{inertia.mass:.9g}" diaginertia="{_fmt(inertia.diag_inertia)}"/>',
    ]
    for s in vehicle_collision_shapes(cfg, name):
        lines.append(
            f'<geom name="{s.name}" type="{s.kind}" size="{_fmt(s.size)}" pos="{_fmt(s.pos)}" rgba="{rgba}"/>'
        )
    lines.append(f'<site name="{name}_interface" pos="{_fmt(interface)}" size="0.015" rgba="1 1 0 1"/>')
    for i, p in enumerate(rotor_positions(cfg, name)):
        lines.append(f'<site name="{name}_rotor_site_{i}" pos="{_fmt(p)}" size="0.005"/>')
    lines.append("</body>")
    return "\n".join(line for line in lines if line)


def build_mjcf(cfg: SitlConfig) -> str:
    """MJCF text of the whole world."""
    g = cfg.world.gravity
    af = cfg.sitl.airframe
    obstacles = "\n".join(
        f'<geom name="obstacle_{i}" type="sphere" pos="{_fmt(o.center)}" size="{o.radius:.9g}" rgba="1 0 0 0.4"/>'
        for i, o in enumerate(cfg.world.obstacles)
    )
    if af.motor_tau_s > 0:
        dyn = f'dyntype="filterexact" dynprm="{af.motor_tau_s:.9g}"'
    else:
        dyn = 'dyntype="none"'
    motors = "\n".join(
        f'<general name="{name}_motor_{i}" site="{name}_rotor_site_{i}" {dyn} gainprm="1" ctrllimited="true" '
        f'ctrlrange="0 {max_rotor_thrust(cfg, name):.9g}" '
        f'gear="0 0 1 0 0 {ROTOR_YAW_SIGN[i] * af.yaw_torque_per_thrust:.9g}"/>'
        for name in rigid_vehicles(cfg)
        for i in range(N_ROTORS)
    )
    return f"""<mujoco model="dronedock">
<compiler angle="radian" autolimits="true"/>
<option timestep="{cfg.sitl.physics_dt:.9g}" gravity="0 0 {-g:.9g}" integrator="Euler">
  <flag energy="disable"/>
</option>
<worldbody>
<geom name="ground" type="plane" size="20 20 0.1" rgba="0.5 0.5 0.5 1"/>
{obstacles}
{_vehicle_xml(cfg, "chaser", start_position(cfg, "chaser"), "0 0.8 0.8 1")}
{_vehicle_xml(cfg, "target", start_position(cfg, "target"), "0.6 0.2 0.8 1")}
</worldbody>
<equality>
<weld name="capture_weld" body1="chaser" body2="target" active="false" solref="0.004 1" solimp="0.95 0.99 0.001"/>
</equality>
<actuator>
{motors}
</actuator>
</mujoco>
"""


class Physics:
    """The compiled world: model + data, name lookups, stepping, signed distance and the capture weld.

    The numpy views ``qpos``, ``qvel``, ``qacc``, ``ctrl``, ``act``, ``actuator_force``, ``xfrc_applied``,
    ``mocap_pos`` and ``mocap_quat`` are MuJoCo's own buffers (writes go straight into the simulation).
    """

    def __init__(self, cfg: SitlConfig) -> None:
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(cfg))
        self.data = mujoco.MjData(self.model)
        m, d = self.model, self.data
        self.timestep = float(m.opt.timestep)
        self.qpos, self.qvel, self.qacc = d.qpos, d.qvel, d.qacc
        self.ctrl, self.act, self.actuator_force = d.ctrl, d.act, d.actuator_force
        self.xfrc_applied, self.mocap_pos, self.mocap_quat = d.xfrc_applied, d.mocap_pos, d.mocap_quat
        self.geom_body = m.geom_bodyid.tolist()
        self.geom_names = [m.geom(i).name for i in range(m.ngeom)]
        self._step = mujoco.mj_step
        self._distance = mujoco.mj_geomDistance
        self._badqacc = d.warning[mujoco.mjtWarning.mjWARN_BADQACC]   # a live view (the lookup chain costs ~3 us)

    def body_id(self, name: str) -> int:
        return self._id(mujoco.mjtObj.mjOBJ_BODY, name)

    def geom_id(self, name: str) -> int:
        return self._id(mujoco.mjtObj.mjOBJ_GEOM, name)

    def joint_qpos_adr(self, joint_name: str) -> int:
        return int(self.model.jnt_qposadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, joint_name)])

    def joint_dof_adr(self, joint_name: str) -> int:
        return int(self.model.jnt_dofadr[self._id(mujoco.mjtObj.mjOBJ_JOINT, joint_name)])

    def actuator_id(self, name: str) -> int:
        return self._id(mujoco.mjtObj.mjOBJ_ACTUATOR, name)

    def mocap_index(self, body_name: str) -> int:
        return int(self.model.body_mocapid[self.body_id(body_name)])

    def _id(self, kind: mujoco.mjtObj, name: str) -> int:
        idx = mujoco.mj_name2id(self.model, kind, name)
        if idx < 0:
            raise KeyError(f"the model has no {kind.name[6:].lower()} named {name!r}")
        return int(idx)

    def forward(self) -> None:
        mujoco.mj_forward(self.model, self.data)

    def step(self) -> None:
        self._step(self.model, self.data)

    def contacts(self) -> list[tuple[int, int, float]]:
        """(geom1, geom2, signed distance) of this step's contacts."""
        n = self.data.ncon
        if not n:
            return []
        c = self.data.contact
        return list(zip(c.geom1[:n].tolist(), c.geom2[:n].tolist(), c.dist[:n].tolist()))

    def geom_distance(self, geom1: int, geom2: int, distmax: float) -> float:
        """Signed distance between two geoms at the current poses (negative = penetration), capped at distmax."""
        return float(self._distance(self.model, self.data, geom1, geom2, distmax, None))

    def activate_weld(self, name: str, relpos, relquat) -> None:
        """Switch the weld equality ``name`` on, holding body2 at ``relpos``/``relquat`` in body1's frame."""
        eq = self._id(mujoco.mjtObj.mjOBJ_EQUALITY, name)
        self.model.eq_data[eq, 0:3] = 0.0
        self.model.eq_data[eq, 3:6] = relpos
        self.model.eq_data[eq, 6:10] = relquat
        self.data.eq_active[eq] = 1

    def instability_count(self) -> int:
        """How often MuJoCo reset the state because the accelerations blew up."""
        return int(self._badqacc.number)
