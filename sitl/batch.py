"""N simulated flights at once: a plant (point mass or 6-DOF, ``sim.plant_model``), its sensors and the real
controller.

The plant runs at ``plant_rate_hz`` (semi-implicit Euler); the controller (``SaosController`` in
batch mode — the same code the companion flies) runs at its own configured rate, at the first
plant step at or after each of its deadlines, on the latest sensor samples. Each row may fly its
own preset and reduced-axis variant. A row that stalls or leaves the flyable field is frozen and
reported; observers see every controller tick.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from saos_companion.config import AircraftConfig
from saos_companion.control.indi import MODE_FULL, Reference, SaosController
from saos_companion.params import param

from .plant import PLANT_MODELS, build_plant
from .plant.aero import PlantAero
from .plant.config import PlantConfig
from .plant.point_mass import PlantState
from .plant.trim import Trim
from .noise import HeadingWander, SharedNoise
from .sensors import Sensors


@dataclass(frozen=True)
class SimParams:
    plant_rate_hz: float = param(300.0, "plant integration rate (semi-implicit Euler)", "Hz", min=250.0, max=5000.0)
    plant_model: str = param("point_mass", "the simulated aircraft: point mass with an attitude response, or the "
                             "6-DOF rigid body with an emulated autopilot", choices=PLANT_MODELS)


@dataclass
class Tick:
    """What observers get at every controller step (arrays over the rows)."""

    t: float
    state: PlantState
    throttle: np.ndarray
    reduced: np.ndarray
    aoa_rad: np.ndarray
    active: np.ndarray


def initial_state(trim: Trim, start_ned: np.ndarray) -> PlantState:
    """Zero ground speed at ``start_ned`` (3, N) in the given trim, wings level."""
    n = start_ned.shape[1]
    s = PlantState.zeros(n)
    s.x, s.y, s.z = (start_ned[i].astype(float).copy() for i in range(3))
    s.pitch, s.yaw = trim.pitch_rad.copy(), trim.yaw_rad.copy()
    s.thrust_n = trim.thrust_n.copy()
    return s


class BatchFlight:
    def __init__(self, aircraft: AircraftConfig, plant_cfg: PlantConfig, aero: PlantAero, wind,
                 refs_ned: np.ndarray, headings_rad: np.ndarray, state: PlantState,
                 presets: Sequence[str], axes: Sequence[str], sim: SimParams = SimParams(), seed: int = 0,
                 stall_time_s: float = 0.2, noise_streams: int | None = None, noise_first: int = 0):
        """``noise_streams``: rows i and i + noise_streams share their noise (``sitl.noise``), whose
        global stream indices start at ``noise_first`` (a chunk of a sweep's references)."""
        n = refs_ned.shape[1]
        self.n = n
        self.stall_time_s = stall_time_s
        self.wind = wind
        self.aero = aero
        self.plant_cfg = plant_cfg
        wind0 = wind.components(0.0, state.x, state.y, state.z)     # once: turbulence draws per call
        self.plant = build_plant(sim.plant_model, plant_cfg, aero, state, wind0)
        self.dt = 1.0 / sim.plant_rate_hz
        self.ctrl = SaosController(aircraft, batch_size=n)
        for name in sorted(set(presets)):
            self.ctrl.set_preset(name, np.array([p == name for p in presets]))
        self.ctrl.set_reduced_axes(list(axes))
        self.ctrl_dt = aircraft.controller.period_s
        self.ref = Reference(tuple(refs_ned[i] for i in range(3)), headings_rad)
        self.headings = headings_rad
        rng = np.random.default_rng(seed)
        self.sensors = Sensors(plant_cfg.sensors, n, sim.plant_rate_hz, aircraft.controller.gravity_mps2,
                               seed=int(rng.integers(2**63)), noise_streams=noise_streams,
                               noise_first=noise_first)
        il = plant_cfg.inner_loop
        self.heading = HeadingWander(il.heading_disturbance_rad, il.heading_disturbance_time_s,
                                     SharedNoise(int(rng.integers(2**63)), n, noise_streams, noise_first))
        self.active = np.ones(n, dtype=bool)
        self.stalled_for = np.zeros(n)
        self.reason = np.array([""] * n, dtype=object)
        self._frozen_by: dict[str, np.ndarray] = {}      # reason -> rows frozen for it (== reason == r)
        s = self.plant.state
        out = self.plant.accelerations(s, wind0)
        self.sensors.record(s, out)
        self.throttle = s.thrust_n / plant_cfg.propulsion.thrust_max_n
        self.ctrl.reset(self.sensors.read(), throttle=self.throttle)
        self.cmd = (s.roll.copy(), s.pitch.copy(), s.yaw.copy(), self.throttle.copy())
        self.reduced = np.zeros(n, dtype=bool)
        self.t = 0.0

    def _control(self) -> None:
        out = self.ctrl.step(self.sensors.read(), self.ref)
        ok = out.valid & self.active
        self.heading.update(self.ctrl_dt)
        roll, pitch, yaw, thr = self.cmd
        self.cmd = (np.where(ok, out.roll_rad, roll), np.where(ok, out.pitch_rad, pitch),
                    np.where(ok, out.yaw_rad, yaw), np.where(ok, out.throttle, thr))
        self.throttle = self.cmd[3]
        self.reduced = out.record.mode != MODE_FULL

    def freeze(self, mask: np.ndarray, reason: str) -> None:
        new = mask & self.active
        self.reason[new] = reason
        self.active &= ~new
        rows = self._frozen_by.get(reason)
        self._frozen_by[reason] = new if rows is None else rows | new

    def frozen(self, reason: str) -> np.ndarray:
        """The rows frozen for ``reason`` (``self.reason == reason`` without comparing strings per row)."""
        rows = self._frozen_by.get(reason)
        return np.zeros(self.n, dtype=bool) if rows is None else rows

    def run(self, duration_s: float, observers: Sequence[Callable[[Tick], None]] = (),
            progress: Callable[[float], None] | None = None, timings: dict[str, list[int]] | None = None) -> None:
        """Fly ``duration_s``; ``timings`` (if given) collects ns per controller tick and per plant step."""
        steps = int(round(duration_s / self.dt))
        next_ctrl = 0.0
        stall_limit = self.aero.alpha_stall_rad
        s = self.plant.state
        report_every = max(steps // 200, 1)
        clock = time.perf_counter_ns
        both = getattr(self.wind, "inside_and_components", None)
        for k in range(steps):
            t = k * self.dt
            t0 = clock() if timings is not None else 0
            wind = None
            if t >= next_ctrl - 1e-9:
                self.t = t
                self._control()
                next_ctrl += self.ctrl_dt
                # the step's wind at the same state, with the geometry it shares with ``inside``
                # (observers do not move the aircraft)
                wind_ns = 0
                if both is not None:
                    tw = clock() if timings is not None else 0
                    inside, wind = both(t, s.x, s.y, s.z)
                    wind_ns = clock() - tw if timings is not None else 0   # the plant step's share
                else:
                    inside = self.wind.inside(s.x, s.y, s.z)
                self.freeze(~inside, "left")
                tick = Tick(t, s, self.throttle, self.reduced, self.plant.outputs.aoa_rad, self.active)
                for obs in observers:
                    obs(tick)
                if timings is not None:
                    t1 = clock()
                    timings["control"].append(t1 - t0 - wind_ns)
                    t0 = t1 - wind_ns
            if wind is None:
                wind = self.wind.components(t, s.x, s.y, s.z)
            out = self.plant.step(self.dt, wind, *self.cmd, active=self.active, heading_error=self.heading.value)
            self.stalled_for = np.where(out.aoa_rad > stall_limit, self.stalled_for + self.dt, 0.0)
            self.freeze(self.stalled_for > self.stall_time_s, "stall")
            self.sensors.record(s, out)
            if timings is not None:
                timings["plant"].append(clock() - t0)
            if progress is not None and k % report_every == 0:
                progress((k + 1) * self.dt)
        self.t = steps * self.dt
        if progress is not None:
            progress(self.t)

