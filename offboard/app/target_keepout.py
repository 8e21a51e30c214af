"""The target companion's obstacle keep-out: its path setpoints never pull it into a mapped obstacle.

A flying target follows its path through its own position controller (PX4's, or the emulated one with PX4's gains).
In a gust that turns, that controller's velocity integrator, wound up against the old wind, carries the vehicle
0.5-1 m off its path for a second or two (configs/campaigns/realistic.toml, circling flying target, seed 3: a rotor
on the obstacle with the nominal path 0.8 m clear of it). A companion that knows the map does what PX4's collision
prevention (CP_DIST, position mode, for an obstacle a range sensor sees) does in kind: only the velocity toward the
obstacle is touched, and a vehicle pushed inside the limit is repelled. Here, inside a shell around each obstacle,
the setpoint's whole velocity toward the obstacle goes (PX4 scales it down linearly as the vehicle nears its
limit), a velocity away is added in proportion to the depth inside the shell, and the position setpoint is kept
outside. Outside every shell the setpoint is the path's, unchanged.

The shell's radius is the obstacle's radius + the vehicle's hull extent (rotor tips, ``dockconfig.hull``) +
``mission.target_keepout_margin_m`` (with ``mission.target_keepout`` on); the push is
``mission.target_keepout_gain_per_s`` x depth (m/s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dockconfig.hull import hull_primitives
from offboard.config import OffboardConfig


@dataclass(frozen=True)
class KeepOutShells:
    """Spheres (world ENU) the vehicle's centre keeps out of."""

    centres: np.ndarray      # (n, 3)
    radii: np.ndarray        # (n,)
    gain_per_s: float

    @classmethod
    def for_target(cls, cfg: OffboardConfig) -> "KeepOutShells | None":
        """The target's shells from the map, or None when ``mission.target_keepout`` is off (the paper's target)."""
        if not cfg.mission.target_keepout or not cfg.world.obstacles:
            return None
        margin = cfg.mission.target_keepout_margin_m
        extent = max(np.linalg.norm(p.pos) + p.bounding_radius
                     for p in hull_primitives(cfg.airframe, cfg.vehicles.target.arm_length_m))
        centres = np.array([o.center for o in cfg.world.obstacles], dtype=float).reshape(-1, 3)
        radii = np.array([o.radius for o in cfg.world.obstacles], dtype=float) + extent + margin
        return cls(centres, radii, float(cfg.mission.target_keepout_gain_per_s))

    def apply(self, position: np.ndarray, p_sp: np.ndarray, v_sp: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """The setpoint (position, velocity; world ENU) for a vehicle measured at ``position``; True if a shell
        changed it."""
        offset = np.asarray(position, dtype=float) - self.centres
        dist = np.linalg.norm(offset, axis=1)
        inside = np.flatnonzero(dist < self.radii)
        if inside.size == 0:
            return p_sp, v_sp, False
        p_sp = np.array(p_sp, dtype=float)
        v_sp = np.array(v_sp, dtype=float)
        for i in inside:
            # at the centre itself there is no outward direction; up is the one that never meets the ground
            n = offset[i] / dist[i] if dist[i] > 1e-9 else np.array([0.0, 0.0, 1.0])
            v_sp -= min(0.0, float(v_sp @ n)) * n
            v_sp += self.gain_per_s * (self.radii[i] - dist[i]) * n
            # the position setpoint's radial coordinate no nearer than the shell, so the position loop never pulls in
            radial = float((p_sp - self.centres[i]) @ n)
            if radial < self.radii[i]:
                p_sp += (self.radii[i] - radial) * n
        return p_sp, v_sp, True
