"""A real PX4 as the flight controller of one rigid body: the PX4 process, its simulator link, and the body's
rotor controller.

Lockstep at physics rate: every ``steps_per_sensor`` physics steps (4 at 1 kHz = PX4's 250 Hz IMU) the state
after the step goes out as HIL_SENSOR from ``after_step``; the next ``rotor_thrusts`` waits for PX4's answer and
the thrusts are held (zero-order) for the following ``steps_per_sensor`` steps, the MuJoCo actuator's motor lag
smoothing them. Sending in ``after_step`` and waiting in the next ``rotor_thrusts`` lets several PX4 processes
compute in parallel when the world holds several of them: the World runs every body's ``after_step`` before the
next step's first ``actuate``, so all of them have their sensors before the first wait.

PX4's clock is ``boot_offset_us + k * dt`` (k = physics steps since boot), so PX4 follows the simulation clock and
the runtime's speed factor only paces the simulation; nothing here sets PX4_SIM_SPEED_FACTOR (rcS would overwrite
COM_OF_LOSS_T with it).
"""

from __future__ import annotations

import logging
import tempfile
import time
from pathlib import Path

import numpy as np

from sitl.config import SitlConfig
from sitl.flight.base import FlightControllerFailure, FlightEvent
from sitl.flight.px4.airframe import AIRFRAME_ID, MODEL_NAME, tuning_for, write_airframe
from sitl.flight.px4.bridge import MotorModel, Px4Bridge, Px4LinkError
from sitl.flight.px4.hil_sensors import HilSensors, SensorNoise
from sitl.flight.px4.process import READY_TEXT, Px4Process, resolve_build_dir
from sitl.flight.px4.vehicle import rigid_state, vehicle_model
from sitl.physics.bodies import RigidBody

__all__ = ["Px4Event", "Px4FlightController", "Px4RotorController", "build_px4"]

log = logging.getLogger(__name__)

STREAM_PX4_SENSORS = 0x9400   # + vehicle index: the sensor-noise stream of a PX4 vehicle (World.make_rng)
READY_CHECK_S = 0.5           # how often (sim s) PX4's log is read for "Ready for takeoff!"
LIFTOFF_CLEAR_S = 0.5         # off the ground this long since arming: the takeoff is over (ground contacts count)


# What a PX4 vehicle did that the simulator sees from its side of the link: "armed" / "disarmed"
# (HIL_ACTUATOR_CONTROLS' armed flag) or "px4_ready" (PX4's log)
Px4Event = FlightEvent


class Px4RotorController:
    """The :class:`~sitl.physics.bodies.RotorController` of a PX4 vehicle: owns the lockstep step count and the
    held thrusts; must not step physics (the World does) nor touch the PX4 process (its flight controller does)."""

    def __init__(self, name: str, bridge: Px4Bridge, failure_detail=lambda: "") -> None:
        self.name = name
        self.bridge = bridge
        self.n = bridge.steps_per_sensor
        self.k = 0                       # physics steps since boot (PX4's clock = boot offset + k * dt)
        self.thrusts = np.zeros(4)
        self._sent = False
        self._detail = failure_detail
        self._airborne_steps = 0         # physics steps without ground contact since the last arming
        self._lifted_off = False

    @property
    def time_usec(self) -> int:
        return self.bridge.boot_offset_us + self.k * self.bridge.dt_us

    def _send(self, body: RigidBody) -> None:
        self.bridge.send_sensors(self.time_usec, rigid_state(body, self.k * self.bridge.dt_us * 1e-6))
        self._sent = True

    def rotor_thrusts(self, body: RigidBody):
        if self.k % self.n == 0:
            try:
                if not self._sent:           # the very first cycle (afterwards after_step has sent it)
                    self._send(body)
                self.thrusts = self.bridge.await_controls()
            except Px4LinkError as exc:
                raise FlightControllerFailure(self.name, str(exc), self._detail()) from None
            self._sent = False
        return self.thrusts

    def after_step(self, body: RigidBody) -> None:
        self.k += 1
        if not self.bridge.armed:
            self._airborne_steps, self._lifted_off = 0, False
        elif not self._lifted_off:
            self._airborne_steps = 0 if body.on_ground else self._airborne_steps + 1
            self._lifted_off = self._airborne_steps * self.bridge.dt_us * 1e-6 >= LIFTOFF_CLEAR_S
        if self.k % self.n == 0:
            try:
                self._send(body)
            except Px4LinkError as exc:
                raise FlightControllerFailure(self.name, str(exc), self._detail()) from None

    @property
    def armed(self) -> bool:
        return self.bridge.armed

    # PX4 keeps its landed state to itself on this link (HIL_ACTUATOR_CONTROLS carries only "armed"); PX4's own
    # MAVLink ports carry it (EXTENDED_SYS_STATE). Until the simulator reads those: disarmed = landed.
    @property
    def landed(self) -> bool:
        return not self.bridge.armed

    @property
    def ground_contact_expected(self) -> bool:
        # disarmed; taking off (armed, not yet clear of the ground for LIFTOFF_CLEAR_S: a vehicle spinning up in a
        # crosswind skids and hops before it leaves); or below a quarter of the maximum collective thrust
        # (touching down). After the liftoff a ground contact at flying thrust is a collision.
        return (not self.bridge.armed or not self._lifted_off
                or float(np.sum(self.thrusts)) < self.bridge.motor.max_rotor_thrust_n)


class Px4FlightController:
    """One vehicle's PX4: owns the PX4 process, its working folder (``run_dir/px4-<name>/``: parameters, ULog
    logs under ``log/``, ``px4.log``), the simulator link and the rotor controller attached to the body.

    Must not open PX4's MAVLink ports (PX4 owns them: UDP 14580+n -> 14540+n, 18570+n -> 14550) nor step
    physics. :meth:`close` stops the process; the composition root calls it however the run ends."""

    def __init__(self, cfg: SitlConfig, name: str, body: RigidBody, *, index: int, seed_rng: np.random.Generator,
                 run_dir: Path, pace_factor: float = 1.0) -> None:
        px = cfg.sitl.px4
        vcfg = cfg.vehicle(name)
        self.name = name
        self.instance = px.instance_base + index
        self.sysid = vcfg.sysid
        self.work_dir = Path(run_dir) / f"px4-{name}"
        self.startup_timeout_s = px.startup_timeout_s
        build = resolve_build_dir(px.build_dir)
        vm = vehicle_model(cfg, name)
        tuning = tuning_for(cfg, sys_id=vcfg.sysid)
        self.work_dir.mkdir(parents=True, exist_ok=True)
        airframe = write_airframe(self.work_dir / "airframe" / f"{AIRFRAME_ID}_{MODEL_NAME}", vm, tuning)
        sensors = HilSensors(vm.home_lat_deg, vm.home_lon_deg, vm.home_alt_m, seed_rng,
                             SensorNoise(**px.noise.model_dump()), utc_epoch_us=px.utc_epoch_us, gravity=vm.gravity)
        # PX4's boot clock at sim time 0: the vehicle's own boot instant ([vehicles.<name>] boot_offset_s, as the
        # emulated vehicles use it), else the legacy per-instance stagger
        boot_s = vcfg.boot_offset_s if vcfg.boot_offset_s > 0 else px.boot_offset_s + self.instance * px.boot_stagger_s
        boot_offset_us = int(round(boot_s * 1e6))
        self.bridge = Px4Bridge(sensors, MotorModel(vm.max_rotor_thrust_n, px.thr_mdl_fac),
                                physics_dt=cfg.sitl.physics_dt, instance=self.instance, gps_rate_hz=px.gps_rate_hz,
                                truth_rate_hz=px.truth_rate_hz, boot_offset_us=boot_offset_us,
                                recv_timeout_s=px.reply_timeout_s, system_id=vcfg.sysid, pace_factor=pace_factor)
        # PX4_PARAM_<NAME>: applied by rcS after the airframe, so the config's extra parameters win over it
        env = {f"PX4_PARAM_{k}": f"{v:g}" for k, v in px.params.items()}
        self.process = Px4Process(self.work_dir, self.instance, MODEL_NAME, airframe, build=build, env=env)
        self.rotor = Px4RotorController(name, self.bridge, self._failure_detail)
        self._body = body
        self._events: list[Px4Event] = []
        self._was_armed = False
        self.ready = False
        self._ready_checked = -1e9
        self._log_offset = 0
        self._closed = False

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Bind the simulator port, then start PX4 (it connects to the port as a client)."""
        self.bridge.listen()
        self.process.start()

    def connect(self) -> None:
        """Wait for PX4 to connect, then attach the rotor controller to the body (lockstep starts)."""
        t0 = time.monotonic()
        try:
            self.bridge.accept(timeout_s=self.startup_timeout_s, alive=self.process.alive)
        except (Px4LinkError, TimeoutError) as exc:
            raise FlightControllerFailure(self.name, str(exc), self._failure_detail()) from None
        log.info("%s: PX4 instance %d (sysid %d, pid %d) connected to TCP %d after %.2f s", self.name,
                 self.instance, self.sysid, self.process.pid, self.bridge.port, time.monotonic() - t0)
        self._body.controller = self.rotor

    def close(self) -> None:
        """Stop PX4 (SIGTERM, then SIGKILL) and close the link; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        self.bridge.close()
        code = self.process.stop()
        log.info("%s: PX4 instance %d stopped (exit code %s); its folder: %s", self.name, self.instance, code,
                 self.work_dir)

    # ------------------------------------------------------------------ FlightController
    @property
    def mode_label(self) -> str:
        return "PX4"   # PX4's mode is on its own MAVLink ports, not on the simulator link

    def update(self, now_s: float) -> None:
        if not self.process.alive():
            raise FlightControllerFailure(self.name, f"PX4 instance {self.instance} exited (code "
                                          f"{self.process.proc.returncode})", self._failure_detail())
        armed = self.bridge.armed
        if armed != self._was_armed:
            self._was_armed = armed
            self._events.append(Px4Event(now_s, "armed" if armed else "disarmed",
                                         f"{self.name}: PX4 {'armed' if armed else 'disarmed'}"))
        if not self.ready and now_s - self._ready_checked >= READY_CHECK_S:
            self._ready_checked = now_s
            if READY_TEXT in self._new_log_text():
                self.ready = True
                self._events.append(Px4Event(now_s, "px4_ready", f"{self.name}: PX4 {READY_TEXT}"))

    def pop_events(self) -> list[Px4Event]:
        out, self._events = self._events, []
        return out

    # ------------------------------------------------------------------ helpers
    def _new_log_text(self) -> str:
        """PX4's log since the last call (keeps 64 bytes of overlap so a line split by a read is still seen)."""
        try:
            with open(self.process.log_path, "rb") as f:
                f.seek(max(0, self._log_offset - 64))
                data = f.read()
                self._log_offset = f.tell()
        except FileNotFoundError:
            return ""
        return data.decode(errors="replace")

    def _failure_detail(self) -> str:
        lines = self.process.log_text().splitlines()
        return "\n".join(lines[-15:])


def build_px4(cfg: SitlConfig, name: str, body: RigidBody, *, index: int, rng: np.random.Generator,
              run_dir: Path | None, pace_factor: float = 1.0) -> Px4FlightController:
    """The PX4 flight controller of vehicle ``name`` (not started: the factory starts every PX4, then connects
    them, so they boot in parallel)."""
    if run_dir is None:
        run_dir = Path(tempfile.mkdtemp(prefix="dronedock-px4-"))
        log.info("no run folder: PX4 working folders go to %s", run_dir)
    return Px4FlightController(cfg, name, body, index=index, seed_rng=rng, run_dir=run_dir,
                               pace_factor=pace_factor)
