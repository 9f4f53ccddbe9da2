"""Point-mass aircraft plant for N aircraft at once (structure of arrays, one (N,) array per state).

Forces (NED): lift perpendicular to the air-relative velocity in the body x-z plane, drag along it
(wing polar + parasite + the propeller's drag at low throttle), a sideslip side force along body y,
thrust along body x, gravity. AoA and sideslip come from the body axes. The attitude (ZXY Euler
angles, the controller's convention) follows the command through a 2nd-order response per axis —
the autopilot's inner loop seen from outside — within the autopilot's bank and pitch limits; the
thrust follows the throttle through a first-order lag.

Integration is semi-implicit (symplectic) Euler: velocities first, positions with the new
velocities. Rows not in ``active`` are frozen (a diverged run stays where it ended).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from saos_companion.control.backend import NUMPY

from .aero import PlantAero
from .config import PlantConfig, PropulsionParams

clip = NUMPY.clip        # np.clip costs several times more per call (the batch calls it every step)

GRAVITY_MPS2 = 9.80665


@dataclass
class PlantState:
    """Truth of N aircraft (every field an (N,) array)."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    vz: np.ndarray
    roll: np.ndarray        # ZXY Euler angles, rad
    pitch: np.ndarray
    yaw: np.ndarray
    roll_rate: np.ndarray   # Euler-angle rates, rad/s
    pitch_rate: np.ndarray
    yaw_rate: np.ndarray
    thrust_n: np.ndarray

    @classmethod
    def zeros(cls, n: int) -> "PlantState":
        return cls(*(np.zeros(n) for _ in range(13)))

    def copy(self) -> "PlantState":
        return type(self)(*(getattr(self, f).copy() for f in self.__dataclass_fields__))


@dataclass
class Outputs:
    """What the sensors can see after a step (all (N,) arrays)."""

    ax: np.ndarray           # kinematic acceleration, NED
    ay: np.ndarray
    az: np.ndarray
    fx: np.ndarray           # specific force in body axes (what an accelerometer reads)
    fy: np.ndarray
    fz: np.ndarray
    airspeed_mps: np.ndarray
    aoa_rad: np.ndarray
    sideslip_rad: np.ndarray


@dataclass
class Axes:
    """Body axes in NED for ZXY Euler angles (columns of R = Rz Rx Ry)."""

    xb: tuple[np.ndarray, np.ndarray, np.ndarray]
    yb: tuple[np.ndarray, np.ndarray, np.ndarray]
    zb: tuple[np.ndarray, np.ndarray, np.ndarray]


def body_axes(roll, pitch, yaw) -> Axes:
    sf, cf = np.sin(roll), np.cos(roll)
    st, ct = np.sin(pitch), np.cos(pitch)
    sp, cp = np.sin(yaw), np.cos(yaw)
    xb = (cp * ct - sp * sf * st, sp * ct + cp * sf * st, -cf * st)
    yb = (-sp * cf, cp * cf, sf)
    zb = (cp * st + sp * sf * ct, sp * st - cp * sf * ct, cf * ct)
    return Axes(xb, yb, zb)


def force_coefficients(cfg: PlantConfig) -> tuple[float, float]:
    """Per kg and per V^2 [1/m]: the wing's 0.5 rho S / m (times a force coefficient) and the windmilling
    or stopped propeller's 0.5 rho A_disk CD_prop / m — one definition for both plants and the trim."""
    g, prop, rho = cfg.geometry, cfg.propulsion, cfg.aero.air_density_kgpm3
    return 0.5 * rho * g.wing_area_m2 / g.mass_kg, 0.5 * rho * prop.disk_area_m2 * prop.propeller_drag_coefficient / g.mass_kg


def propeller_drag(prop: PropulsionParams, prop_coeff: float, speed2, thrust_n):
    """The windmilling or stopped propeller's drag per unit mass (``prop_coeff`` x V^2), fading out
    linearly until the throttle reaches ``propeller_drag_fade_throttle``."""
    throttle = thrust_n / prop.thrust_max_n
    return prop_coeff * speed2 * clip(1.0 - throttle / prop.propeller_drag_fade_throttle, 0.0, 1.0)


def fill_translational(out: Outputs, axes: Axes, va, inv_speed, qv2, cl, cd, cy, prop_drag, thrust) -> Outputs:
    """The forces both plants share, into ``out``: lift ``qv2 cl`` perpendicular to the air-relative
    velocity ``va`` in the body x-z plane, drag ``qv2 cd`` + the propeller's ``prop_drag`` along it,
    side force ``qv2 cy`` along body y, ``thrust`` along body x (all per unit mass), gravity; as
    kinematic NED acceleration and body specific force."""
    xb, yb, zb = axes.xb, axes.yb, axes.zb
    van, vae, vad = va
    ln = yb[1] * vad - yb[2] * vae            # lift direction y_b x v_a (unnormalised)
    le = yb[2] * van - yb[0] * vad
    ld = yb[0] * vae - yb[1] * van
    inv_l = 1.0 / np.maximum(np.sqrt(ln * ln + le * le + ld * ld), 1e-6)
    drag = (qv2 * cd + prop_drag) * inv_speed   # per unit of v_a
    lift = qv2 * cl * inv_l
    side = qv2 * cy
    fn = lift * ln - drag * van + side * yb[0] + thrust * xb[0]
    fe = lift * le - drag * vae + side * yb[1] + thrust * xb[1]
    fd = lift * ld - drag * vad + side * yb[2] + thrust * xb[2]
    out.ax, out.ay, out.az = fn, fe, fd + GRAVITY_MPS2
    out.fx = xb[0] * fn + xb[1] * fe + xb[2] * fd
    out.fy = yb[0] * fn + yb[1] * fe + yb[2] * fd
    out.fz = zb[0] * fn + zb[1] * fe + zb[2] * fd
    return out


@dataclass
class PointMassPlant:
    cfg: PlantConfig
    aero: PlantAero
    state: PlantState
    outputs: Outputs = field(init=False)

    def __post_init__(self):
        g = self.cfg.geometry
        self.mass = g.mass_kg
        self.q_coeff, self.prop_coeff = force_coefficients(self.cfg)
        il = self.cfg.inner_loop
        self.wn2 = tuple(w * w for w in il.natural_frequency_radps)
        self.two_zeta_wn = tuple(2.0 * z * w for z, w in zip(il.damping_ratio, il.natural_frequency_radps))
        n = len(self.state.x)
        self.outputs = Outputs(*(np.zeros(n) for _ in range(9)))

    def accelerations(self, s: PlantState, wind: tuple[np.ndarray, np.ndarray, np.ndarray]):
        """Kinematic NED acceleration and the air data, at state ``s`` in ``wind``."""
        ax_b = body_axes(s.roll, s.pitch, s.yaw)
        van, vae, vad = s.vx - wind[0], s.vy - wind[1], s.vz - wind[2]
        speed2 = van * van + vae * vae + vad * vad
        speed = np.sqrt(speed2)
        inv_speed = 1.0 / np.maximum(speed, 1e-6)
        xb, yb, zb = ax_b.xb, ax_b.yb, ax_b.zb
        u = xb[0] * van + xb[1] * vae + xb[2] * vad
        v = yb[0] * van + yb[1] * vae + yb[2] * vad
        w = zb[0] * van + zb[1] * vae + zb[2] * vad
        alpha = np.arctan2(w, u)
        beta = np.arcsin(clip(v * inv_speed, -1.0, 1.0))
        cl, cd = self.aero.coefficients(alpha)
        out = fill_translational(self.outputs, ax_b, (van, vae, vad), inv_speed, self.q_coeff * speed2, cl, cd,
                                 self.aero.side_force_per_rad * beta,
                                 propeller_drag(self.cfg.propulsion, self.prop_coeff, speed2, s.thrust_n),
                                 s.thrust_n / self.mass)
        out.airspeed_mps, out.aoa_rad, out.sideslip_rad = speed, alpha, beta
        return out

    def step(self, dt: float, wind, roll_cmd, pitch_cmd, yaw_cmd, throttle_cmd, active=None,
             heading_error=None) -> Outputs:
        """Advance every active row by ``dt`` seconds under the given commands and wind
        (``heading_error``: the autopilot holds the commanded yaw off by this much)."""
        s = self.state
        if heading_error is not None:
            yaw_cmd = yaw_cmd + heading_error
        out = self.accelerations(s, wind)
        il = self.cfg.inner_loop
        roll_cmd = clip(roll_cmd, -il.max_bank_rad, il.max_bank_rad)
        pitch_cmd = clip(pitch_cmd, il.pitch_min_rad, il.pitch_max_rad)
        new = {}
        new["vx"], new["vy"], new["vz"] = s.vx + out.ax * dt, s.vy + out.ay * dt, s.vz + out.az * dt
        new["x"], new["y"], new["z"] = s.x + new["vx"] * dt, s.y + new["vy"] * dt, s.z + new["vz"] * dt
        for k, (angle, rate, cmd) in enumerate((("roll", "roll_rate", roll_cmd), ("pitch", "pitch_rate", pitch_cmd),
                                                ("yaw", "yaw_rate", yaw_cmd))):
            a, r = getattr(s, angle), getattr(s, rate)
            error = cmd - a
            if angle == "yaw":   # the short way round
                error = np.remainder(error + math.pi, 2.0 * math.pi) - math.pi
            acc = self.wn2[k] * error - self.two_zeta_wn[k] * r
            new[rate] = r + acc * dt
            new[angle] = a + new[rate] * dt
        lag = 1.0 - math.exp(-dt / self.cfg.propulsion.motor_time_constant_s)
        target = clip(throttle_cmd, 0.0, 1.0) * self.cfg.propulsion.thrust_max_n
        new["thrust_n"] = s.thrust_n + lag * (target - s.thrust_n)
        everyone = active is None or bool(active.all())      # (no selection to make: most steps of a sweep)
        for name, value in new.items():
            setattr(s, name, value if everyone else np.where(active, value, getattr(s, name)))
        return out
