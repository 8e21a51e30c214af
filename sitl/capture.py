"""Capture latch and collision accounting, checked every physics step.

Capture: chaser interface vs target interface (sites ``chaser_interface`` / ``target_interface``); when
|dp| <= eps_p and |relative velocity| <= eps_v the ``capture_weld`` equality is given the current relative pose
and switched on, so the vehicles move together from then on.

Collisions: before capture, any contact between chaser and target geoms (the interfaces are sites, not geoms,
so every such contact is outside them), and either vehicle touching an obstacle, or the ground unless it is
landing/landed. Each contact pair counts once per episode (from first touch until it separates). The target is
a mocap body, which MuJoCo does not collide with the static world, so its clearance to the ground and the
obstacles is checked here with ``mj_geomDistance`` whenever its bounding sphere comes close.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl.config import SitlConfig
from sitl.mjcf import Physics, vehicle_collision_shapes


@dataclass(frozen=True)
class Collision:
    time_s: float
    geom1: str
    geom2: str
    vehicle: str        # the vehicle involved ("chaser" when both are)


@dataclass(frozen=True)
class WorldEvent:
    time_s: float
    kind: str           # "capture" | "collision" | "landed" | "note"
    text: str


def _rotate(q, v):
    """Rotate vector v by unit quaternion q (w, x, y, z)."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 q_vec x v ; v' = v + w t + q_vec x t
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))


class CaptureMonitor:
    def __init__(self, cfg: SitlConfig, physics: Physics) -> None:
        self._eps_p = cfg.docking.eps_p
        self._eps_v = cfg.docking.eps_v
        self._r_c = tuple(float(x) for x in cfg.docking.chaser_interface)
        self._r_t = tuple(float(x) for x in cfg.docking.target_interface)
        # quick reject: origins further apart than this cannot have interfaces within eps_p
        self._reject = self._eps_p + math.sqrt(sum(x * x for x in self._r_c)) + math.sqrt(sum(x * x for x in self._r_t))
        self.captured = False
        self.capture_time_s: float | None = None
        self.last_dp = math.inf
        self.last_dv = math.inf

    def interface_states(self, pc, vc, qc, wc, pt, vt, qt):
        """World position and velocity of both interfaces (chaser body rates wc in FLU; the target does not
        rotate)."""
        rc = _rotate(qc, self._r_c)
        wx, wy, wz = wc
        rx, ry, rz = self._r_c
        wr = _rotate(qc, (wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx))
        rt = _rotate(qt, self._r_t)
        ic = (pc[0] + rc[0], pc[1] + rc[1], pc[2] + rc[2])
        ivc = (vc[0] + wr[0], vc[1] + wr[1], vc[2] + wr[2])
        it = (pt[0] + rt[0], pt[1] + rt[1], pt[2] + rt[2])
        return ic, ivc, it, tuple(vt)

    def check(self, time_s, pc, vc, qc, wc, pt, vt, qt) -> bool:
        """True on the step the capture latches."""
        if self.captured:
            return False
        dx, dy, dz = pc[0] - pt[0], pc[1] - pt[1], pc[2] - pt[2]
        if dx * dx + dy * dy + dz * dz > self._reject * self._reject:
            return False
        ic, ivc, it, ivt = self.interface_states(pc, vc, qc, wc, pt, vt, qt)
        dp = math.dist(ic, it)
        dv = math.dist(ivc, ivt)
        self.last_dp, self.last_dv = dp, dv
        if dp <= self._eps_p and dv <= self._eps_v:
            self.captured = True
            self.capture_time_s = time_s
            return True
        return False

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
    """Classifies MuJoCo contacts into collisions; also answers 'is this vehicle touching the ground'."""

    def __init__(self, cfg: SitlConfig, physics: Physics) -> None:
        self._physics = physics
        self._chaser_body = physics.body_id("chaser")
        self._target_body = physics.body_id("target")
        self._ground = physics.geom_id("ground")
        self._geom_body = physics.geom_body
        self._names = physics.geom_names
        self._active: set[tuple[int, int]] = set()
        self.chaser_on_ground = False
        self.target_on_ground = False
        self.collisions: list[Collision] = []
        self.contact_log: list[tuple[float, str, str]] = []   # every new contact episode, collision or not
        # the kinematic target against the static world
        self._target_geoms = [physics.geom_id(s.name) for s in vehicle_collision_shapes(cfg, "target")]
        self._target_radius = max(
            math.sqrt(sum(p * p for p in s.pos)) + math.sqrt(sum(h * h for h in s.size))
            for s in vehicle_collision_shapes(cfg, "target")
        )
        self._obstacles = [
            (physics.geom_id(f"obstacle_{i}"), tuple(o.center), o.radius)
            for i, o in enumerate(cfg.world.obstacles)
        ]

    def update(self, time_s: float, target_pos, captured: bool,
               chaser_ground_ok: bool, target_ground_ok: bool) -> list[Collision]:
        """Look at this step's contacts; return the collisions that started now."""
        pairs: set[tuple[int, int]] = set()
        for g1, g2, dist in self._physics.contacts():
            if dist <= 0.0:
                pairs.add((g1, g2) if g1 < g2 else (g2, g1))
        pairs |= self._target_static_pairs(target_pos)
        if not pairs and not self._active:
            self.chaser_on_ground = self.target_on_ground = False
            return []
        new: list[Collision] = []
        chaser_ground = target_ground = False
        gb = self._geom_body
        for pair in pairs:
            g1, g2 = pair
            b1, b2 = gb[g1], gb[g2]
            bodies = {b1, b2}
            on_ground = self._ground in pair
            if on_ground and self._chaser_body in bodies:
                chaser_ground = True
            if on_ground and self._target_body in bodies:
                target_ground = True
            if pair in self._active:
                continue
            n1, n2 = self._names[g1], self._names[g2]
            self.contact_log.append((time_s, n1, n2))
            if bodies == {self._chaser_body, self._target_body}:
                if captured:
                    continue
                vehicle = "chaser"
            elif self._chaser_body in bodies:
                vehicle = "chaser"
                if on_ground and chaser_ground_ok:
                    continue
            elif self._target_body in bodies:
                vehicle = "target"
                if on_ground and target_ground_ok:
                    continue
            else:
                continue
            col = Collision(time_s, n1, n2, vehicle)
            self.collisions.append(col)
            new.append(col)
        self._active = pairs
        self.chaser_on_ground, self.target_on_ground = chaser_ground, target_ground
        return new

    def _target_static_pairs(self, p) -> set[tuple[int, int]]:
        out: set[tuple[int, int]] = set()
        r = self._target_radius
        if p[2] - r <= 0.0:
            self._pairs_with(self._ground, out)
        for gid, c, rad in self._obstacles:
            dx, dy, dz = p[0] - c[0], p[1] - c[1], p[2] - c[2]
            if dx * dx + dy * dy + dz * dz <= (r + rad) ** 2:
                self._pairs_with(gid, out)
        return out

    def _pairs_with(self, static_geom: int, out: set[tuple[int, int]]) -> None:
        for g in self._target_geoms:
            if self._physics.geom_distance(g, static_geom, 0.01) <= 0.0:
                out.add((g, static_geom) if g < static_geom else (static_geom, g))
