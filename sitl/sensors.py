"""What the controller sees of the plant: mocap pose, IMU and attitude, airspeed and AoA vane.

Each group has its own latency (a delay line at the plant rate) and seeded white noise. The IMU's
specific force is turned into a NED acceleration the way the companion runtime does it
(``frames.ned_acceleration_from_imu``'s formula, ``ned_acceleration_components``, with the *measured* attitude), so the sweep's controller is
fed exactly as on the aircraft. The vane reports nothing below its minimum airspeed.
"""

from __future__ import annotations

import numpy as np

from saos_companion.control.frames import ned_acceleration_components, quat_from_zxy
from saos_companion.control.indi import ControllerInput

from .noise import SharedNoise
from .plant.config import SensorParams
from .plant.point_mass import Outputs, PlantState


class DelayLine:
    """Ring buffer of (channels, N) samples; ``read`` returns the one ``delay`` pushes ago."""

    def __init__(self, channels: int, n: int, delay_steps: int):
        self.delay = delay_steps
        self.buf = np.zeros((delay_steps + 1, channels, n))
        self.count = 0

    def push(self, *values: np.ndarray) -> None:
        slot = self.buf[self.count % len(self.buf)]
        for i, v in enumerate(values):
            slot[i] = v
        if self.count == 0:          # before any history exists, the past equals the first sample
            self.buf[:] = slot
        self.count += 1

    def read(self) -> np.ndarray:
        return self.buf[(self.count - 1 - self.delay) % len(self.buf)]


class Sensors:
    def __init__(self, params: SensorParams, n: int, plant_rate_hz: float, gravity_mps2: float, seed: int = 0,
                 noise_streams: int | None = None, noise_first: int = 0):
        self.p = params
        self.n = n
        self.g = gravity_mps2
        self.noise = SharedNoise(seed, n, noise_streams, noise_first)

        def steps(latency_s: float) -> int:
            return int(round(latency_s * plant_rate_hz))

        self.mocap = DelayLine(6, n, steps(params.mocap_latency_s))
        self.imu = DelayLine(6, n, steps(params.imu_latency_s))
        self.air = DelayLine(2, n, steps(params.air_data_latency_s))

    def record(self, s: PlantState, out: Outputs) -> None:
        """Sample the truth after a plant step."""
        self.mocap.push(s.x, s.y, s.z, s.vx, s.vy, s.vz)
        self.imu.push(s.roll, s.pitch, s.yaw, out.fx, out.fy, out.fz)
        self.air.push(out.airspeed_mps, out.aoa_rad)

    def _noisy(self, values: np.ndarray, sigma: float) -> np.ndarray:
        if sigma <= 0.0:
            return values
        noise = self.noise
        draw = sigma * noise.normal_streams(values.shape[0] if values.ndim == 2 else None)
        if noise.reps == 1:
            return values + draw
        # rows sharing a stream get its draw by broadcasting, not by a tiled copy (the same sums)
        shared = values.reshape(values.shape[:-1] + (noise.reps, noise.streams)) + draw[..., None, :]
        return shared.reshape(values.shape)

    def read(self) -> ControllerInput:
        p = self.p
        mocap = self.mocap.read()
        pos = self._noisy(mocap[:3], p.mocap_position_noise_m)
        vel = self._noisy(mocap[3:], p.velocity_noise_mps)
        imu = self.imu.read()
        att = self._noisy(imu[:3], p.attitude_noise_rad)
        q = quat_from_zxy(att[0], att[1], att[2])
        force = self._noisy(imu[3:], p.imu_accel_noise_mps2)
        accel = ned_acceleration_components(q, force, self.g)
        air = self.air.read()
        airspeed = self._noisy(air[0], p.airspeed_noise_mps)
        aoa = self._noisy(air[1], p.aoa_noise_rad)
        vane_valid = air[0] >= p.aoa_min_airspeed_mps
        return ControllerInput(tuple(pos), tuple(vel), accel, q, airspeed,
                               np.where(vane_valid, aoa, np.nan), vane_valid)
