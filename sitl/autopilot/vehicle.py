"""The simulated vehicle: one plant in one wind, and the autopilot logic around it (no I/O).

The autopilot flies the plant from one of two sources: the companion's SET_ATTITUDE_TARGET while in
the accepting mode (PX4 OFFBOARD, ArduPlane GUIDED) and while setpoints keep coming, or its own hold
mode otherwise. The hold is a stand-in for PX4 Hold / ArduPlane loiter + TECS, which would circle a
waypoint — impossible in a tunnel — so it holds the position where it took over with the BASE INDI
controller, at the autopilot's own rate. When setpoints stop, PX4 leaves OFFBOARD for its fallback
mode after its timeout; ArduPlane stays in GUIDED and its axes revert after 3 s
(``ArduPlane/mode_guided.cpp``; ``runtime/flavours.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from saos_companion.config import AircraftConfig
from saos_companion.control.frames import quat_from_zyx, zxy_from_quat, zyx_from_quat
from saos_companion.control.backend import SCALAR
from saos_companion.control.indi import ControllerInput, Reference, SaosController

from ..plant import build_plant
from ..plant.aero import PlantAero
from ..plant.config import PlantConfig
from ..plant.point_mass import PlantState
from ..plant.trim import hover_trim
from ..noise import HeadingWander, SharedNoise
from ..sensors import Sensors
from saos_companion.runtime.flavours import Flavour

HOLD_RATE_HZ = 100.0


@dataclass
class Setpoint:
    roll_rad: float      # ZXY Euler angles the plant tracks
    pitch_rad: float
    yaw_rad: float
    throttle: float
    received_s: float
    q: tuple[float, float, float, float]


@dataclass
class VehicleEvent:
    t_s: float
    text: str


def _scalar_input(inp: ControllerInput) -> ControllerInput:
    f = lambda a: float(np.asarray(a).reshape(-1)[0])
    return ControllerInput(tuple(f(v) for v in inp.position_ned_m), tuple(f(v) for v in inp.velocity_ned_mps),
                           tuple(f(v) for v in inp.accel_ned_mps2), tuple(f(v) for v in inp.attitude_q),
                           f(inp.airspeed_mps), f(inp.aoa_rad), bool(np.asarray(inp.aoa_valid).reshape(-1)[0]))


@dataclass
class SimVehicle:
    flavour: Flavour
    aircraft: AircraftConfig
    plant_cfg: PlantConfig
    aero: PlantAero
    wind: object
    start_ned: tuple[float, float, float]
    plant_rate_hz: float = 300.0
    setpoint_timeout_s: float = 0.0
    seed: int = 0
    plant_model: str = "point_mass"
    events: list[VehicleEvent] = field(default_factory=list)

    def __post_init__(self):
        x, y, z = (np.array([v], dtype=float) for v in self.start_ned)
        trim = hover_trim(self.plant_cfg, self.aero, self.wind.components(0.0, x, y, z))
        s = PlantState.zeros(1)
        s.x, s.y, s.z = x, y, z
        s.pitch, s.yaw, s.thrust_n = trim.pitch_rad.copy(), trim.yaw_rad.copy(), trim.thrust_n.copy()
        self.plant = build_plant(self.plant_model, self.plant_cfg, self.aero, s,
                                 self.wind.components(0.0, s.x, s.y, s.z))
        s = self.plant.state          # the 6-DOF plant holds its own (extended) state
        self.dt = 1.0 / self.plant_rate_hz
        self.sensors = Sensors(self.plant_cfg.sensors, 1, self.plant_rate_hz, self.aircraft.controller.gravity_mps2,
                               seed=self.seed)
        il = self.plant_cfg.inner_loop
        self.heading = HeadingWander(il.heading_disturbance_rad, il.heading_disturbance_time_s,
                                     SharedNoise(self.seed + 1, 1))
        self.outputs = self.plant.accelerations(s, self.wind.components(0.0, s.x, s.y, s.z))
        self.sensors.record(s, self.outputs)
        self.timeout_s = self.setpoint_timeout_s or self.flavour.setpoint_timeout_s
        self.t = 0.0
        self.mode = self.flavour.fallback_mode
        self.armed = True
        self.setpoint: Setpoint | None = None
        self.signal_s = -math.inf
        self.hold = SaosController(self.aircraft, preset="BASE")
        self.hold_ref = Reference(tuple(float(v) for v in self.start_ned), float(trim.yaw_rad[0]))
        self.hold.reset(_scalar_input(self.sensors.read()), throttle=float(trim.thrust_n[0] / self.max_thrust))
        self.hold_every = max(int(round(self.plant_rate_hz / HOLD_RATE_HZ)), 1)
        self.hold_cmd = (0.0, float(trim.pitch_rad[0]), float(trim.yaw_rad[0]),
                         float(trim.thrust_n[0] / self.max_thrust))
        self.flying_setpoint = False
        self.commanded = self.hold_cmd
        self.rc_pwm = [1500] * 8 + [0] * 10
        self.steps = 0
        self.setpoints_accepted = 0
        self.setpoints_ignored = 0

    @property
    def max_thrust(self) -> float:
        return self.plant_cfg.propulsion.thrust_max_n

    # --- commands from the link ------------------------------------------------------------

    def event(self, text: str) -> None:
        self.events.append(VehicleEvent(self.t, text))

    def set_mode(self, name: str) -> bool:
        if name not in self.flavour.modes:
            return False
        if (name == self.flavour.accepting_mode and self.flavour.name == "px4"
                and self.t - self.signal_s > self.timeout_s):
            return False          # PX4 refuses OFFBOARD without a setpoint stream already flowing
        if name != self.mode:
            self.event(f"mode {self.mode} -> {name}")
            if name != self.flavour.accepting_mode:
                self._take_over()
            self.mode = name
        return True

    def set_armed(self, armed: bool) -> None:
        if armed != self.armed:
            self.event("armed" if armed else "disarmed")
        self.armed = armed

    def accept_setpoint(self, q, thrust: float, type_mask: int) -> bool:
        """SET_ATTITUDE_TARGET: flown only in the accepting mode (ignored silently otherwise); any valid
        one counts as PX4's "offboard signal" that allows switching to OFFBOARD."""
        if type_mask & 128 or not all(map(math.isfinite, (*q, thrust))):
            self.setpoints_ignored += 1
            return False
        self.signal_s = self.t
        if self.mode != self.flavour.accepting_mode:
            self.setpoints_ignored += 1
            return False
        w, x, y, z = (float(v) for v in q)
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if norm < 1e-6:
            self.setpoints_ignored += 1
            return False
        w, x, y, z = w / norm, x / norm, y / norm, z / norm
        if self.flavour.name == "ardupilot":
            # ArduPlane takes Euler (ZYX) roll and pitch from q; yaw is not flown in fixed-wing GUIDED
            roll, pitch, _ = zyx_from_quat(w, x, y, z, xp=SCALAR)
            w, x, y, z = quat_from_zyx(roll, pitch, float(self.plant.state.yaw[0]), xp=SCALAR)
        phi, theta, psi = zxy_from_quat(w, x, y, z, xp=SCALAR)
        self.setpoint = Setpoint(phi, theta, psi, min(max(float(thrust), 0.0), 1.0), self.t, (w, x, y, z))
        self.setpoints_accepted += 1
        return True

    # --- the loop ---------------------------------------------------------------------------

    def _setpoint_fresh(self) -> bool:
        return self.setpoint is not None and self.t - self.setpoint.received_s <= self.timeout_s

    def _take_over(self) -> None:
        s = self.plant.state
        self.hold_ref = Reference((float(s.x[0]), float(s.y[0]), float(s.z[0])), self.hold_ref.heading_rad)
        self.hold.reset(_scalar_input(self.sensors.read()), throttle=float(s.thrust_n[0] / self.max_thrust))

    def _command(self):
        fresh = self._setpoint_fresh()
        in_mode = self.mode == self.flavour.accepting_mode
        if in_mode and not fresh and self.flying_setpoint:
            if self.flavour.leaves_mode_on_loss:
                self.event(f"setpoints lost for {self.timeout_s:g} s: {self.mode} -> {self.flavour.fallback_mode}")
                self.mode = self.flavour.fallback_mode
            else:
                self.event(f"setpoints lost for {self.timeout_s:g} s: axes revert to the autopilot's own control")
            self._take_over()
            self.flying_setpoint = False
        elif in_mode and fresh and not self.flying_setpoint:
            self.event("flying the companion's setpoints")
            self.flying_setpoint = True
        if self.flying_setpoint:
            sp = self.setpoint
            return sp.roll_rad, sp.pitch_rad, sp.yaw_rad, sp.throttle
        if self.steps % self.hold_every == 0:
            out = self.hold.step(_scalar_input(self.sensors.read()), self.hold_ref)
            if out.valid:
                self.hold_cmd = (out.roll_rad, out.pitch_rad, out.yaw_rad, out.throttle)
        return self.hold_cmd

    def step(self) -> None:
        s = self.plant.state
        roll, pitch, yaw, throttle = self._command()
        if not self.armed:
            throttle = 0.0
        wind = self.wind.components(self.t, s.x, s.y, s.z)
        self.outputs = self.plant.step(self.dt, wind, np.array([roll]), np.array([pitch]), np.array([yaw]),
                                       np.array([throttle]), heading_error=self.heading.update(self.dt))
        self.sensors.record(s, self.outputs)
        self.commanded = (roll, pitch, yaw, throttle)
        self.t += self.dt
        self.steps += 1

    @property
    def throttle(self) -> float:
        return float(self.plant.state.thrust_n[0] / self.max_thrust)
