"""`python -m experiments.characterise`: dock-characterise against this project's SITL in lockstep (the same
companion-side identification, over the in-memory MAVLink pipe, physics advanced between its cycles), and the
truth-based fit of ``sitl.tools.characterise`` beside it, so the two can be compared in one run."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from experiments.lockstep import PipeTransport
from offboard.app.characterise import CharacteriseRun, CharacteriseSettings, Identification
from offboard.config import load_offboard_config
from offboard.link.vehicle_link import VehicleLink
from sitl.config import load_sitl_config
from sitl.lockstep import LockstepSitl

REPO = Path(__file__).resolve().parents[1]


def characterise_lockstep(config: Path, seed: int = 0, overrides: dict | None = None, step_s: float = 0.02,
                          limit_s: float = 80.0) -> Identification:
    """Identify the emulated flight controller through its telemetry only, as the companion would."""
    ocfg = load_offboard_config(config, overrides)
    sim = LockstepSitl(load_sitl_config(config, overrides), seed)
    link = None
    try:
        link = VehicleLink("pipe:chaser", ocfg.link.source_system, ocfg.link.source_component,
                           ocfg.vehicles.chaser.sysid, signing_key=ocfg.link.signing_key,
                           wall_clock=lambda: sim.time_s, transport=PipeTransport(sim.link("chaser")))
        settings = CharacteriseSettings(hover_guess=ocfg.vehicles.chaser.hover_thrust, gravity=ocfg.world.gravity)
        run = CharacteriseRun(link, settings, lambda: sim.time_s)
        while not run.step():
            if sim.time_s > limit_s:
                run.char.abort(f"no result within {limit_s:.0f} s of simulation")
                break
            sim.advance(step_s)
        if run.char.reason:
            raise RuntimeError(f"characterisation failed: {run.char.reason}")
        return run.char.identify()
    finally:
        if link is not None:
            link.close()
        sim.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.characterise", description=__doc__)
    parser.add_argument("--config", type=Path, default=REPO / "configs" / "paper.toml")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-truth", action="store_true", help="skip the truth-based reference fit")
    args = parser.parse_args(argv)
    ident = characterise_lockstep(args.config, args.seed)
    rp, t, rpd, td = ident.tau_rp, ident.tau_t, ident.tau_rp_dead_time, ident.tau_t_dead_time
    print(f"dock-characterise (telemetry only): tau_rp {rp.tau:.4f} s (RMS {math.degrees(rp.rms):.2f} deg), "
          f"tau_t {t.tau:.4f} s (RMS {t.rms:.3f} m/s), hover thrust {ident.hover_thrust:.4f}")
    print(f"  with a dead time: tau_rp {rpd.tau:.4f} s + {rpd.delay * 1e3:.0f} ms, "
          f"tau_t {td.tau:.4f} s + {td.delay * 1e3:.0f} ms")
    if not args.no_truth:
        from sitl.tools.characterise import _quiet_config, characterise

        ref = characterise(_quiet_config(args.config))
        print(f"truth reference (sitl.tools.characterise, physics rate, commands applied at once): tau_rp "
              f"{ref.tau_rp.tau:.4f} s, tau_t {ref.tau_t.tau:.4f} s; telemetry-only / truth: tau_rp "
              f"{rp.tau / ref.tau_rp.tau:.3f}, tau_t {t.tau / ref.tau_t.tau:.3f} (first order), "
              f"{td.tau / ref.tau_t.tau:.3f} (behind its dead time)")
    cfg = load_offboard_config(args.config)
    print(f"config: tau_rp {cfg.planner.tau_rp:.4f} s, tau_t {cfg.planner.tau_t:.4f} s, "
          f"hover {cfg.vehicles.chaser.hover_thrust:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
