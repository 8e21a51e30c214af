"""The PX4 airframe of a project quadrotor, generated from its config (``param set-default`` lines).

PX4's SITL startup (``etc/init.d-posix/rcS``) finds the airframe by name: with ``PX4_SIM_MODEL=<model>`` it
takes the file ``etc/init.d-posix/airframes/<ID>_<model>`` and sources it. :mod:`sitl.flight.px4.process` assembles a
per-instance ``etc`` (symlinks into the unpacked build + this file), so the build stays untouched.

Conventions (verified in PX4's source, see /work/px4-notes.md):
- ``CA_ROTORi_PX/PY/PZ``: rotor position in body FRD, metres, relative to the centre of gravity.
- ``CA_ROTORi_KM``: yaw moment = KM * thrust; positive for a CCW rotor (control_allocator/module.yaml).
  The MJCF's ``ROTOR_YAW_SIGN`` is the sign of the reaction torque about +z FLU; a CCW prop yaws the body
  clockwise seen from above (-z FLU = +z FRD), so KM = -ROTOR_YAW_SIGN * yaw_torque_per_thrust.
- ``THR_MDL_FAC`` f: PX4 assumes rel_thrust = f u^2 + (1 - f) u for a motor output u in [0, 1] and inverts it
  (mixer_module/functions/FunctionMotors.hpp). The bridge's motor model uses the same f.
- ``MPC_THR_HOVER``: normalised collective thrust (rel_thrust, before the thrust curve) that hovers:
  g / max_thrust_per_mass.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from sitl.flight.px4.vehicle import VehicleModel

AIRFRAME_ID = 22100
MODEL_NAME = "dronedock_quad"


@dataclass(frozen=True)
class Px4Tuning:
    """Parameters that are choices, not geometry. Defaults: PX4's own multicopter defaults unless noted."""

    thr_mdl_fac: float = 0.0                # linear thrust; the bridge's motor model follows this
    com_of_loss_t: float = 0.5              # PROTOCOL.md / configs: docking wants the failsafe sooner
    com_obl_rc_act: int = 5                 # offboard lost -> Hold
    mis_takeoff_alt: float = 2.5
    # None = PX4's default (this build: rate P 0.15/0.15/0.2, I 0.2/0.2/0.1, D 0.003/0.003/0, angle P 4/4/2.8)
    rate_p: tuple[float, float, float] | None = None    # MC_ROLLRATE_P, MC_PITCHRATE_P, MC_YAWRATE_P
    rate_i: tuple[float, float, float] | None = None
    rate_d: tuple[float, float, float] | None = None
    att_p: tuple[float, float, float] | None = None     # MC_ROLL_P, MC_PITCH_P, MC_YAW_P
    logging: bool = False                   # SDLOG_BACKEND 0 switches the ULog logger off (faster lockstep)
    sys_id: int | None = None               # MAV_SYS_ID; None = PX4's default (instance + 1)
    extra: dict[str, float] = field(default_factory=dict)


def airframe_params(vm: VehicleModel, tuning: Px4Tuning = Px4Tuning()) -> dict[str, float | int]:
    p: dict[str, float | int] = {"CA_AIRFRAME": 0, "CA_ROTOR_COUNT": 4}
    for i, (x, y, z) in enumerate(vm.rotor_pos_flu):
        p[f"CA_ROTOR{i}_PX"] = round(float(x), 6)        # FLU -> FRD: x, -y, -z
        p[f"CA_ROTOR{i}_PY"] = round(float(-y), 6)
        p[f"CA_ROTOR{i}_PZ"] = round(float(-z), 6)
        p[f"CA_ROTOR{i}_KM"] = round(-vm.rotor_yaw_sign[i] * vm.yaw_torque_per_thrust, 6)
    for i in range(4):
        p[f"PWM_MAIN_FUNC{i + 1}"] = 101 + i             # output channel i+1 -> Motor i+1
    p.update({
        "THR_MDL_FAC": tuning.thr_mdl_fac,
        "MPC_THR_HOVER": round(vm.gravity / vm.max_thrust_per_mass, 4),
        # failsafes for a companion-controlled vehicle without RC
        "COM_OF_LOSS_T": tuning.com_of_loss_t, "COM_OBL_RC_ACT": tuning.com_obl_rc_act,
        "COM_RC_IN_MODE": 4,          # "Disable manual control": no RC / joystick expected
        "NAV_RCL_ACT": 1,             # (manual control loss -> Hold; unused with COM_RC_IN_MODE 4)
        "COM_RCL_EXCEPT": 4,          # bit 2: no manual-control-loss failsafe in Offboard
        "NAV_DLL_ACT": 0,             # no GCS-link-loss action
        "MIS_TAKEOFF_ALT": tuning.mis_takeoff_alt,
        # estimator: GPS (pos, alt, 3D vel) + baro + mag, baro as the height reference
        "EKF2_GPS_CTRL": 7, "EKF2_BARO_CTRL": 1, "EKF2_MAG_TYPE": 0, "EKF2_HGT_REF": 0,
        "SYS_HAS_MAG": 1, "SYS_HAS_BARO": 1, "SYS_HAS_GPS": 1,
        # GNSS baro auto-calibration: measured here, it shifted the baro at motor spin-up and left EKF2's height
        # 0.05-0.25 m off the truth for the whole flight (seed-dependent); 0 -> 0.01 m. The simulated baro has
        # no offset to calibrate.
        "SENS_BAR_AUTOCAL": 0,
    })
    for gains, names in ((tuning.rate_p, ("MC_ROLLRATE_P", "MC_PITCHRATE_P", "MC_YAWRATE_P")),
                         (tuning.rate_i, ("MC_ROLLRATE_I", "MC_PITCHRATE_I", "MC_YAWRATE_I")),
                         (tuning.rate_d, ("MC_ROLLRATE_D", "MC_PITCHRATE_D", "MC_YAWRATE_D")),
                         (tuning.att_p, ("MC_ROLL_P", "MC_PITCH_P", "MC_YAW_P"))):
        if gains is not None:
            p.update({n: float(g) for n, g in zip(names, gains)})
    if tuning.sys_id is not None:
        p["MAV_SYS_ID"] = int(tuning.sys_id)
    if not tuning.logging:
        p["SDLOG_BACKEND"] = 0
    p.update(tuning.extra)
    return p


def airframe_text(vm: VehicleModel, tuning: Px4Tuning = Px4Tuning()) -> str:
    lines = [
        "#!/bin/sh",
        "#",
        f"# @name dronedock quadrotor '{vm.name}' (MuJoCo world as PX4's external simulator)",
        "#",
        "# @type Quadrotor x",
        "#",
        f"# Generated by sitl.flight.px4.airframe from the project config: mass {vm.mass_kg} kg, rotor thrust limit",
        f"# {vm.max_rotor_thrust_n:.4f} N, yaw torque/thrust {vm.yaw_torque_per_thrust} m. Do not edit by hand.",
        "",
        ". ${R}etc/init.d/rc.mc_defaults",
        "",
    ]
    for k, v in airframe_params(vm, tuning).items():
        lines.append(f"param set-default {k} {v:g}" if isinstance(v, float) else f"param set-default {k} {v}")
    return "\n".join(lines) + "\n"


def write_airframe(path: Path, vm: VehicleModel, tuning: Px4Tuning = Px4Tuning()) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(airframe_text(vm, tuning))
    return path


def tuning_for(cfg, sys_id: int | None = None) -> Px4Tuning:  # noqa: ANN001 - SitlConfig
    """The PX4 tuning of this project's airframe from its config: thrust model, offboard-loss failsafe, logging,
    and the attitude loop's angle gains, one definition for both flight controllers ([sitl.attitude] angle_p).
    With PX4's default MC_ROLL_P 4, PX4 tilted 3x slower than the emulated loop (dock-characterise in the MuJoCo
    world: tau_rp 0.283 s against 0.107 s); with 12, 0.104 s."""
    px = cfg.sitl.px4
    return Px4Tuning(thr_mdl_fac=px.thr_mdl_fac, com_of_loss_t=cfg.sitl.com_of_loss_t, logging=px.logging,
                     sys_id=sys_id, att_p=tuple(float(g) for g in cfg.sitl.attitude.angle_p))


def main() -> None:   # python -m sitl.flight.px4.airframe [config] : regenerate the checked-in reference file
    import sys

    from sitl.config import load_sitl_config
    from sitl.flight.px4.vehicle import vehicle_model
    cfg = load_sitl_config(sys.argv[1] if len(sys.argv) > 1 else "configs/paper.toml")
    out = Path(__file__).with_name("airframes") / f"{AIRFRAME_ID}_{MODEL_NAME}"
    write_airframe(out, vehicle_model(cfg, "chaser"), tuning_for(cfg))
    print(out)


if __name__ == "__main__":
    main()
