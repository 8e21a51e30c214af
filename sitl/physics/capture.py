"""Capture latch and collision accounting, checked every physics step.

Capture: chaser interface vs target interface (sites ``chaser_interface`` / ``target_interface``); when
|dp| <= eps_p and |relative velocity| <= eps_v (and has been, unbroken, for ``docking.capture_dwell_s``; 0 by
default, the paper's rule) the ``capture_weld`` equality is given the current relative pose and switched on, so the
vehicles move together from then on.

Collisions: before capture, any contact between chaser and target geoms (the interfaces are sites, not geoms,
so every such contact is outside them), and either vehicle touching an obstacle, or the ground unless it is
landing/landed. Each contact pair counts once per episode (from first touch until it separates). The target is
a mocap body, which MuJoCo does not collide with the static world, so its clearance to the ground and the
obstacles is checked here with ``mj_geomDistance`` whenever its bounding sphere comes close.
"""

from __future__ import annotations

import math
from typing import Mapping, Protocol, Sequence

from sitl.config import SitlConfig
from sitl.physics.model import Physics, interface_offset, vehicle_collision_shapes
from sitl.physics.truth import Collision

__all__ = ["CaptureMonitor", "Collision", "ContactMonitor"]


class ContactBody(Protocol):
    """What the contact monitor needs of a vehicle body (``sitl.physics.bodies``)."""

    body_id: int
    on_ground: bool

    @property
    def p(self) -> Sequence[float]: ...

    @property
    def ground_contact_expected(self) -> bool: ...


def _rotate(q, v):
    """Rotate vector v by unit quaternion q (w, x, y, z). Hand-written on purpose: the capture check runs it at
    physics rate (1 kHz) whenever the vehicles are close, where a scipy Rotation costs ~20x more (profiled)."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 q_vec x v ; v' = v + w t + q_vec x t
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))


def _point_velocity(v, q, w, r):
    """World velocity of the body point r (FLU) of a body moving at v with body rates w (FLU)."""
    wx, wy, wz = w
    rx, ry, rz = r
    wr = _rotate(q, (wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx))
    return (v[0] + wr[0], v[1] + wr[1], v[2] + wr[2])


class CaptureMonitor:
    """The docking pair's capture rule and latch (the chaser's interface on the target's)."""

    def __init__(self, cfg: SitlConfig, physics: Physics) -> None:
        self._eps_p = cfg.docking.eps_p
        self._eps_v = cfg.docking.eps_v
        self._dwell = cfg.docking.capture_dwell_s
        self._rule_met_since: float | None = None   # start of the unbroken run of steps meeting the rule
        self._r_c = interface_offset(cfg, "chaser")
        self._r_t = interface_offset(cfg, "target")
        # quick reject: origins further apart than this cannot have interfaces within eps_p
        self._reject = self._eps_p + math.sqrt(sum(x * x for x in self._r_c)) + math.sqrt(sum(x * x for x in self._r_t))
        self.captured = False
        self.capture_time_s: float | None = None
        self.last_dp = math.inf
        self.last_dv = math.inf

    def interface_states(self, pc, vc, qc, wc, pt, vt, qt, wt):
        """World position and velocity of both interfaces (body rates wc, wt in FLU)."""
        rc = _rotate(qc, self._r_c)
        ivc = _point_velocity(vc, qc, wc, self._r_c)
        rt = _rotate(qt, self._r_t)
        ic = (pc[0] + rc[0], pc[1] + rc[1], pc[2] + rc[2])
        it = (pt[0] + rt[0], pt[1] + rt[1], pt[2] + rt[2])
        # a body that does not rotate (a kinematic target) moves its interface at its own velocity, exactly
        ivt = tuple(vt) if not any(wt) else _point_velocity(vt, qt, wt, self._r_t)
        return ic, ivc, it, ivt

    def check(self, time_s, pc, vc, qc, wc, pt, vt, qt, wt) -> bool:
        """True on the step the capture latches."""
        if self.captured:
            return False
        dx, dy, dz = pc[0] - pt[0], pc[1] - pt[1], pc[2] - pt[2]
        if dx * dx + dy * dy + dz * dz > self._reject * self._reject:
            self._rule_met_since = None
            return False
        ic, ivc, it, ivt = self.interface_states(pc, vc, qc, wc, pt, vt, qt, wt)
        dp = math.dist(ic, it)
        dv = math.dist(ivc, ivt)
        self.last_dp, self.last_dv = dp, dv
        if dp > self._eps_p or dv > self._eps_v:
            self._rule_met_since = None
            return False
        if self._rule_met_since is None:
            self._rule_met_since = time_s
        if time_s - self._rule_met_since < self._dwell - 1e-9:
            return False
        self.captured = True
        self.capture_time_s = time_s
        return True

    def latch(self, physics: Physics, pc, qc, pt, qt) -> None:
        """Weld the target to the chaser at their current relative pose (body2 pose in body1's frame)."""
        w, x, y, z = qc
        qc_inv = (w, -x, -y, -z)
        rel = _rotate(qc_inv, (pt[0] - pc[0], pt[1] - pc[1], pt[2] - pc[2]))
        a0, a1, a2, a3 = qc_inv
        b0, b1, b2, b3 = qt
        relq = (
            a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
        )
        physics.activate_weld("capture_weld", rel, relq)


class ContactMonitor:
    """Classifies MuJoCo contacts into collisions; also tells each vehicle body whether it touches the ground.

    ``bodies`` in config order: a contact between two vehicles is attributed to the first. A mocap (kinematic)
    body does not collide in MuJoCo with the static world, so its clearance to the ground and the obstacles is
    checked with ``mj_geomDistance`` whenever its bounding sphere comes close.
    """

    def __init__(self, cfg: SitlConfig, physics: Physics, bodies: Mapping[str, ContactBody]) -> None:
        self._physics = physics
        self._bodies = dict(bodies)
        self._vehicle_of_body = {b.body_id: name for name, b in bodies.items()}
        self._order = {name: i for i, name in enumerate(bodies)}
        self._ground = physics.geom_id("ground")
        self._geom_body = physics.geom_body
        self._names = physics.geom_names
        self._active: set[tuple[int, int]] = set()
        self.collisions: list[Collision] = []
        self.contact_log: list[tuple[float, str, str]] = []   # every new contact episode, collision or not
        # kinematic bodies against the static world: (body, its geoms, bounding radius)
        self._mocap = []
        for name, body in bodies.items():
            if physics.model.body_mocapid[body.body_id] < 0:
                continue
            shapes = vehicle_collision_shapes(cfg, name)
            radius = max(math.sqrt(sum(p * p for p in s.pos)) + math.sqrt(sum(h * h for h in s.size)) for s in shapes)
            self._mocap.append((body, [physics.geom_id(s.name) for s in shapes], radius))
        self._obstacles = [
            (physics.geom_id(f"obstacle_{i}"), tuple(o.center), o.radius)
            for i, o in enumerate(cfg.world.obstacles)
        ]

    def update(self, time_s: float, captured: bool) -> list[Collision]:
        """Look at this step's contacts; return the collisions that started now."""
        pairs: set[tuple[int, int]] = set()
        for g1, g2, dist in self._physics.contacts():
            if dist <= 0.0:
                pairs.add((g1, g2) if g1 < g2 else (g2, g1))
        for body, geoms, radius in self._mocap:
            pairs |= self._static_pairs(body.p, geoms, radius)
        bodies = self._bodies
        if not pairs and not self._active:
            for body in bodies.values():
                body.on_ground = False
            return []
        new: list[Collision] = []
        grounded: set[str] = set()
        gb, vob = self._geom_body, self._vehicle_of_body
        for pair in pairs:
            g1, g2 = pair
            v1, v2 = vob.get(gb[g1]), vob.get(gb[g2])
            on_ground = self._ground in pair
            if on_ground:
                grounded.update(v for v in (v1, v2) if v is not None)
            if pair in self._active:
                continue
            n1, n2 = self._names[g1], self._names[g2]
            self.contact_log.append((time_s, n1, n2))
            if v1 is not None and v2 is not None and v1 != v2:
                if captured:
                    continue
                vehicle = min(v1, v2, key=self._order.__getitem__)
            elif v1 is not None or v2 is not None:
                vehicle = v1 if v1 is not None else v2
                if on_ground and bodies[vehicle].ground_contact_expected:
                    continue
            else:
                continue
            col = Collision(time_s, n1, n2, vehicle)
            self.collisions.append(col)
            new.append(col)
        self._active = pairs
        for name, body in bodies.items():
            body.on_ground = name in grounded
        return new

    def _static_pairs(self, p, geoms: list[int], r: float) -> set[tuple[int, int]]:
        out: set[tuple[int, int]] = set()
        if p[2] - r <= 0.0:
            self._pairs_with(geoms, self._ground, out)
        for gid, c, rad in self._obstacles:
            dx, dy, dz = p[0] - c[0], p[1] - c[1], p[2] - c[2]
            if dx * dx + dy * dy + dz * dz <= (r + rad) ** 2:
                self._pairs_with(geoms, gid, out)
        return out

    def _pairs_with(self, geoms: list[int], static_geom: int, out: set[tuple[int, int]]) -> None:
        for g in geoms:
            if self._physics.geom_distance(g, static_geom, 0.01) <= 0.0:
                out.add((g, static_geom) if g < static_geom else (static_geom, g))
