"""Rotor wake and proximity: one vehicle's downwash on a vehicle below it, and ground effect (``[sitl.wake]``,
``[sitl.ground_effect]``; both off by default).

Model, per rotor j of the upper vehicle (thrust T_j, disc radius R = ``airframe.rotor_radius_per_arm * arm``,
disc area A = pi R^2, air density rho):

1. Induced velocity at the disc, momentum theory (Leishman, *Principles of Helicopter Aerodynamics*, 2nd ed.,
   ch. 2): v_h = sqrt(T_j / (2 rho A)). The slipstream contracts to radius R/sqrt(2) and doubles its speed; on the
   axis of a uniform actuator disc the axial velocity grows as v(z) = v_h (1 + z / sqrt(z^2 + R^2)) (ibid., the
   vortex-cylinder result), z the distance below the disc along the upper vehicle's thrust axis.
2. Jet decay (Pope, *Turbulent Flows*, 2000, ch. 5.1, the self-similar round jet; Albertson et al., "Diffusion of
   submerged jets", Trans. ASCE 115, 1950, for the zone of flow establishment): the contracted slipstream is a jet
   of diameter d = sqrt(2) R; its centreline keeps its speed over a potential core z_c = B d and then decays as
   1/z: U_c = v(z) min(1, z_c / z), with B = ``core_length_diameters`` (Pope's B_u = 5.8). Radially the profile is
   Gaussian, U = U_c exp(-(r / b)^2), b = R/sqrt(2) + S z, S = ``spread_rate`` = 0.113 (Pope's half-velocity spread
   0.094 as a 1/e radius, 0.094 / sqrt(ln 2)). Bauersfeld et al., "Robotics meets Fluid Dynamics: A
   Characterization of the Induced Airflow below a Quadrotor as a Turbulent Jet" (RA-L 2025, arXiv 2403.13321),
   found the combined flow of a quadrotor's four rotors to be such a turbulent jet from about 2.5 vehicle sizes
   below it; with B = 5.8 each rotor jet's core ends 0.53 m below this 0.17 m-arm vehicle, the same order.
   docs/img/downwash.png sets the centreline speed beside their far-field law U_c / U_H = 10.11 / (z/l + 5.817)
   (l = 2 x arm; constants and their source in ``wake_reference.py``): 0.59 of it at z = 3 l, 0.80-0.83 at
   5-15 l (tests/test_wake_published.py); core_length_diameters 6.5 with spread_rate 0.145 would fit it.
3. The four rotor jets combine by adding momentum flux: U^2 = sum_j U_j^2 (far below, four jets of speed U make
   one of speed 2U, as momentum conservation of a merged jet requires).
4. Thrust loss on the lower vehicle's rotor i (issue 14's model): the wash is an axial inflow, T_eff = T_i (1 - k
   U_i / v_h,i) = T_i - k U_i sqrt(2 rho A T_i), k = ``thrust_loss_gain``. Calibration: a rotor fully in the
   contracted wake (U = 2 v_h, equal vehicles) loses k * 2 = 1/3 of its thrust with k = 1/6: the "lower vehicle
   of a stacked pair loses up to about a third of its thrust at close vertical separation" the issue cites
   (measured on stacked quadrotors; Jain, Fortmuller, Byun, Makiharju & Mueller, "Modeling of aerodynamic
   disturbances for proximity flight of multirotors", ICUAS 2019; Kiran, Ayanian & Breuer, "Influence of static
   and dynamic downwash interactions on multi-quadrotor systems", arXiv 2507.09463). The figure also sets the
   force (thrust loss + push) / weight beside Neural-Swarm's Crazyflie pair (Shi et al. 2020, Fig. 3) at the same
   separation / vehicle size: 0.97 of it at 2-3 sizes, 1.14 at 4, 1.52 at 5. For comparison, momentum theory
   at constant rotor power keeps 47 % (loses 53 %) in an inflow of 1.9 v_h, blade-element theory at constant rpm
   loses less: 1/3 lies between.
   The wash speed there, 2 v_h = 19 m/s for this 1.2 kg quad, is the "above 10 m/s" reported.
5. Downward push on the lower vehicle's body (its central box, a flat plate of area (2 half_xy)^2, drag
   coefficient ``body_drag_coefficient``): F = 1/2 rho C_d A U_hub^2 along the wash, U_hub at its centre.
6. Ground effect, Cheeseman & Bennett, "The effect of the ground on a helicopter rotor in forward flight", ARC R&M
   3021, 1955: T_IGE / T_OGE = 1 / (1 - (R / (4 z))^2) at rotor height z, capped at ``max_ratio`` (the formula
   diverges at z = R/4).

Scaling: everything follows from each vehicle's mass (disc loading via its rotor thrusts) and rotor radius. The
wash acts only on a vehicle below the other (the target's wash on the chaser only with the chaser below it), and
only before capture (after the weld it is an internal force of one rigid pair).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from sitl.config import SitlConfig
from sitl.physics.model import N_ROTORS, rotor_positions

__all__ = ["ProximityAero", "RotorGeometry", "WashAt", "induced_velocity", "jet_velocity", "thrust_loss_fraction",
           "ground_effect_ratio", "wash_at_points"]


_SQRT2 = math.sqrt(2.0)


def induced_velocity(thrust: float, radius: float, rho: float) -> float:
    """Hover induced velocity of one rotor, m/s: sqrt(T / (2 rho pi R^2))."""
    return math.sqrt(max(thrust, 0.0) / (2.0 * rho * math.pi * radius * radius))


def jet_velocity(v_h: float, radius: float, z: float, r: float, core_diameters: float, spread: float) -> float:
    """Axial wash speed of one rotor's jet at depth z below its disc and radius r from its axis, m/s (0 above)."""
    if z <= 0.0 or v_h <= 0.0:
        return 0.0
    u = v_h * (1.0 + z / math.sqrt(z * z + radius * radius))
    core = core_diameters * math.sqrt(2.0) * radius
    if z > core:
        u *= core / z
    b = radius / math.sqrt(2.0) + spread * z
    return u * math.exp(-(r * r) / (b * b))


def thrust_loss_fraction(wash: float, thrust: float, radius: float, rho: float, gain: float) -> float:
    """Fraction of thrust lost by a rotor of thrust ``thrust`` in an axial inflow ``wash``: k wash / v_h (<= 1)."""
    v_h = induced_velocity(thrust, radius, rho)
    if v_h <= 0.0:
        return 0.0
    return min(1.0, gain * wash / v_h)


def ground_effect_ratio(height: float, radius: float, cap: float) -> float:
    """Cheeseman-Bennett T_IGE / T_OGE at rotor height ``height`` above the ground, capped at ``cap``."""
    if height <= 0.0:
        return cap
    x = radius / (4.0 * height)
    if x >= 1.0:
        return cap
    return min(cap, 1.0 / (1.0 - x * x))


@dataclass(frozen=True)
class RotorGeometry:
    """What the wake needs of a vehicle: rotor centres (body FLU), disc radius, hub plate area, mass."""

    rotors: tuple[tuple[float, float, float], ...]
    radius: float
    hub_area: float
    mass: float

    @property
    def reach(self) -> float:
        """Largest horizontal distance of a rotor centre from the body origin, m."""
        return max(math.hypot(x, y) for x, y, _ in self.rotors)

    @classmethod
    def from_config(cls, cfg: SitlConfig, name: str) -> "RotorGeometry":
        arm = cfg.vehicle(name).arm_length_m
        half = cfg.airframe.body_half_xy_per_arm * arm
        return cls(tuple(tuple(float(c) for c in p) for p in rotor_positions(cfg, name)),
                   cfg.airframe.rotor_radius_per_arm * arm, (2.0 * half) ** 2, cfg.vehicle(name).mass_kg)


@dataclass
class WashAt:
    """The upper vehicle's wash where the lower one is: per lower rotor (m/s), at its hub, and its direction."""

    rotors: list[float]
    hub: float
    direction: tuple[float, float, float]   # unit vector the wash blows along (the upper's -thrust axis), world


def wash_at_points(points: Sequence[Sequence[float]], src_p, src_q, src_thrusts: Sequence[float],
                   geom: RotorGeometry, rho: float, core_diameters: float, spread: float
                   ) -> tuple[list[float], tuple[float, float, float]]:
    """Wash speed of the source vehicle at each world point (momentum-flux sum over its rotor jets).

    The 1 kHz loop's hottest function: ``jet_velocity`` and ``induced_velocity`` are inlined with their constants
    hoisted, the same floating-point operations in the same order (bit-identical to composing them; a unit test
    checks that)."""
    sqrt, exp = math.sqrt, math.exp
    w, x, y, z = src_q
    r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    r10, r11, r12 = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    r20, r21, r22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    # the wash direction -b3: depth below the disc is d . (-b3), bit for bit -(d . b3) (IEEE negation is exact and
    # rounding symmetric), and (-a)^2 == a^2
    nx0, nx1, nx2 = -r02, -r12, -r22
    radius = geom.radius
    r_sq = radius * radius
    disc = 2.0 * rho * math.pi * radius * radius       # induced_velocity's denominator
    core = core_diameters * _SQRT2 * radius
    b_disc = radius / _SQRT2
    px, py, pz = src_p[0], src_p[1], src_p[2]
    sources = []
    for (l0, l1, l2), t in zip(geom.rotors, src_thrusts):
        v_h = sqrt(max(t, 0.0) / disc)
        if v_h <= 0.0:
            continue                                   # jet_velocity is 0: adds nothing
        sources.append((px + r00 * l0 + r01 * l1 + r02 * l2, py + r10 * l0 + r11 * l1 + r12 * l2,
                        pz + r20 * l0 + r21 * l1 + r22 * l2, v_h))
    out = []
    for qx, qy, qz in points:
        acc = 0.0
        for cx, cy, cz, v_h in sources:
            dx = qx - cx
            dy = qy - cy
            dz = qz - cz
            zz = dx * nx0 + dy * nx1 + dz * nx2
            if zz <= 0.0:
                continue
            r2 = dx * dx + dy * dy + dz * dz - zz * zz
            if r2 < 0.0:                               # max(r2, 0.0), NaN and -0.0 alike
                r2 = 0.0
            # jet_velocity(v_h, radius, zz, sqrt(r2), core_diameters, spread), inlined
            u = v_h * (1.0 + zz / sqrt(zz * zz + r_sq))
            if zz > core:
                u *= core / zz
            b = b_disc + spread * zz
            r = sqrt(r2)
            u = u * exp(-(r * r) / (b * b))
            acc += u * u
        out.append(sqrt(acc))
    return out, (nx0, nx1, nx2)


class ProximityAero:
    """Computes, each physics step before the rotors act, what the air between the vehicles and the ground does
    to each: per-rotor thrust factors (wash loss x ground effect) and an extra body force (the wash's push).

    Owns no state of the vehicles; reads their poses and rotor thrusts through the callables the World gives."""

    def __init__(self, cfg: SitlConfig, names: Sequence[str]) -> None:
        self.wake = cfg.sitl.wake
        self.ground = cfg.sitl.ground_effect
        self.geoms = {name: RotorGeometry.from_config(cfg, name) for name in names}
        self.g = cfg.world.gravity
        self.enabled = self.wake.enabled or self.ground.enabled
        self.last_wash: dict[str, WashAt | None] = {name: None for name in names}
        # per-geometry constants of the 1 kHz loop, computed once (same expressions as where they are used)
        self._reach = {name: g.reach for name, g in self.geoms.items()}
        self._ground_zone = {name: 10.0 * g.radius + g.reach for name, g in self.geoms.items()}
        w = self.wake
        self._disc = {name: 2.0 * w.air_density * math.pi * g.radius * g.radius for name, g in self.geoms.items()}

    def interaction(self, lower: str, low_p, low_q, upper: str, up_p, up_q, up_thrusts) -> WashAt | None:
        """The upper vehicle's wash on the lower one, or None when the lower is not below it / out of range."""
        w = self.wake
        dz = up_p[2] - low_p[2]
        if dz <= 0.0 or dz > w.max_range_m:
            return None
        gl, gu = self.geoms[lower], self.geoms[upper]
        reach = self._reach[upper] + self._reach[lower]
        b = gu.radius / _SQRT2 + w.spread_rate * dz
        if math.hypot(up_p[0] - low_p[0], up_p[1] - low_p[1]) > reach + 4.0 * b:
            return None
        wq, x, y, z = low_q
        r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y - wq * z), 2 * (x * z + wq * y)
        r10, r11, r12 = 2 * (x * y + wq * z), 1 - 2 * (x * x + z * z), 2 * (y * z - wq * x)
        r20, r21, r22 = 2 * (x * z - wq * y), 2 * (y * z + wq * x), 1 - 2 * (x * x + y * y)
        px, py, pz = low_p[0], low_p[1], low_p[2]
        pts = [(px + r00 * l0 + r01 * l1 + r02 * l2, py + r10 * l0 + r11 * l1 + r12 * l2,
                pz + r20 * l0 + r21 * l1 + r22 * l2) for l0, l1, l2 in gl.rotors]
        pts.append((px, py, pz))
        speeds, direction = wash_at_points(pts, up_p, up_q, up_thrusts, gu, w.air_density, w.core_length_diameters,
                                           w.spread_rate)
        return WashAt(speeds[:N_ROTORS], speeds[N_ROTORS], direction)

    def ground_zone(self, name: str) -> float:
        """Height below which ``thrust_factors`` computes ground effect (+inf when ground effect is off): with no
        wash, above it the factors are None."""
        return self._ground_zone[name] if self.ground.enabled else math.inf

    def thrust_factors(self, name: str, p, q, thrusts: Sequence[float], wash: WashAt | None) -> list[float] | None:
        """Per-rotor factors on the commanded thrusts (wash loss x ground effect), None when all are 1."""
        factors = None
        if wash is not None and self.wake.enabled:
            # 1 - thrust_loss_fraction(u, t, ...), inlined (the same operations)
            gain, disc, sqrt = self.wake.thrust_loss_gain, self._disc[name], math.sqrt
            factors = []
            for u, t in zip(wash.rotors, thrusts):
                v_h = sqrt(max(t, 0.0) / disc)
                if v_h <= 0.0:
                    factors.append(1.0 - 0.0)
                else:
                    f = gain * u / v_h
                    factors.append(1.0 - (f if f < 1.0 else 1.0))
        # beyond 10 rotor radii up the gain is below 0.07 %: not computed (the 1 kHz loop's time)
        if self.ground.enabled and p[2] < self._ground_zone[name]:
            geom = self.geoms[name]
            wq, x, y, z = q
            r20, r21, r22 = 2 * (x * z - wq * y), 2 * (y * z + wq * x), 1 - 2 * (x * x + y * y)
            pz, radius, cap = p[2], geom.radius, self.ground.max_ratio
            ge = [ground_effect_ratio(pz + r20 * l0 + r21 * l1 + r22 * l2, radius, cap) for l0, l1, l2 in geom.rotors]
            if any(g != 1.0 for g in ge):
                factors = ge if factors is None else [f * g for f, g in zip(factors, ge)]
        return factors

    def push(self, name: str, wash: WashAt | None) -> tuple[float, float, float] | None:
        """The wash's drag on the body's hub plate, N (world), or None."""
        if wash is None or not self.wake.enabled or wash.hub <= 0.0:
            return None
        w, geom = self.wake, self.geoms[name]
        f = 0.5 * w.air_density * w.body_drag_coefficient * geom.hub_area * wash.hub * wash.hub
        d = wash.direction
        return (f * d[0], f * d[1], f * d[2])
