"""Hovering equilibria of the point mass: zero ground speed, wings level, facing into the wind.

At a point with local wind W (horizontal speed u, updraft w) the air flows past a hovering
aircraft at |W|, descending relative to the air at the flow angle gamma = atan2(w, u). Along and
across the airflow, per unit mass:
    along:  T cos(alpha) - D(alpha, T) + g sin(gamma) = 0
    across: L(alpha)    + T sin(alpha) - g cos(gamma) = 0
with pitch theta = alpha - gamma. :func:`hover_trim` solves both for (alpha, T >= 0), vectorised
by bisection in alpha; :func:`excess_updraft` asks the zero-throttle question of the paper's map:
with T = 0, the lift balance fixes alpha, and the along-flow residual, as a rate,
    excess = |W| (sin(gamma) - D(alpha, 0) / g)     [m/s]
is the updraft beyond what the aircraft sinks through the air: > 0 too much (it climbs or must
speed away), < 0 too little (it needs throttle), NaN where no AoA below stall carries the weight.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .aero import PlantAero
from .config import PlantConfig
from .point_mass import GRAVITY_MPS2, force_coefficients

BISECTION_STEPS = 48
ALPHA_LOW_RAD = -0.3


@dataclass
class Trim:
    """Per point: the hover attitude and thrust (all (N,) arrays)."""

    pitch_rad: np.ndarray
    yaw_rad: np.ndarray
    thrust_n: np.ndarray
    aoa_rad: np.ndarray
    feasible: np.ndarray     # False: no AoA below stall carries the weight there
    balanced: np.ndarray     # True: a real equilibrium (False also where there is too much updraft)


def _flow(wind):
    wn, we, wd = (np.asarray(c, dtype=float) for c in wind)
    u = np.sqrt(wn * wn + we * we)
    up = -wd
    speed2 = u * u + up * up
    gamma = np.arctan2(up, u)
    yaw = np.arctan2(-we, -wn)
    return speed2, gamma, yaw


class _Balance:
    def __init__(self, cfg: PlantConfig, aero: PlantAero):
        g = cfg.geometry
        self.aero = aero
        self.q_coeff, self.prop_coeff = force_coefficients(cfg)
        prop = cfg.propulsion
        self.fade_thrust = prop.propeller_drag_fade_throttle * prop.thrust_max_n / g.mass_kg
        self.mass = g.mass_kg

    def thrust(self, alpha, speed2, gamma):
        """Specific thrust meeting the along-flow balance (0 where drag is already covered)."""
        _, cd = self.aero.coefficients(alpha)
        wing = self.q_coeff * speed2 * cd
        prop = self.prop_coeff * speed2
        need = wing + prop - GRAVITY_MPS2 * np.sin(gamma)
        cos_a = np.cos(alpha)
        faded = need / (cos_a + prop / self.fade_thrust)       # propeller drag still fading
        t = np.where(faded <= self.fade_thrust, faded, (wing - GRAVITY_MPS2 * np.sin(gamma)) / cos_a)
        return np.maximum(t, 0.0)

    def along(self, alpha, speed2, gamma, thrust):
        _, cd = self.aero.coefficients(alpha)
        throttle_fade = np.clip(1.0 - thrust / self.fade_thrust, 0.0, 1.0)
        drag = (self.q_coeff * cd + self.prop_coeff * throttle_fade) * speed2
        return thrust * np.cos(alpha) - drag + GRAVITY_MPS2 * np.sin(gamma)

    def across(self, alpha, speed2, gamma, thrust):
        cl, _ = self.aero.coefficients(alpha)
        return self.q_coeff * speed2 * cl + thrust * np.sin(alpha) - GRAVITY_MPS2 * np.cos(gamma)


def _bisect(f, lo: float, hi: float, n: int):
    a, b = np.full(n, lo), np.full(n, hi)
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (a + b)
        pos = f(mid) > 0.0
        b, a = np.where(pos, mid, b), np.where(pos, a, mid)
    return 0.5 * (a + b)


def hover_trim(cfg: PlantConfig, aero: PlantAero, wind) -> Trim:
    """The hover trim at points with local NED wind ``wind`` = (wn, we, wd) arrays."""
    speed2, gamma, yaw = _flow(wind)
    bal = _Balance(cfg, aero)

    def f(alpha):
        return bal.across(alpha, speed2, gamma, bal.thrust(alpha, speed2, gamma))

    n = speed2.size
    alpha = _bisect(f, ALPHA_LOW_RAD, aero.alpha_stall_rad, n).reshape(speed2.shape)
    feasible = f(np.full(speed2.shape, aero.alpha_stall_rad)) >= 0.0
    thrust = bal.thrust(alpha, speed2, gamma)
    balanced = feasible & (np.abs(bal.along(alpha, speed2, gamma, thrust)) < 1e-6)
    return Trim(alpha - gamma, yaw, thrust * bal.mass, alpha, feasible, balanced)


def zero_throttle_aoa(cfg: PlantConfig, aero: PlantAero, wind) -> tuple[np.ndarray, np.ndarray]:
    """(AoA at which zero-throttle lift carries the weight [rad], where that AoA is below stall)."""
    speed2, gamma, _ = _flow(wind)
    bal = _Balance(cfg, aero)
    zero = np.zeros(speed2.shape)

    def f(alpha):
        return bal.across(alpha, speed2, gamma, zero)

    alpha = _bisect(f, ALPHA_LOW_RAD, aero.alpha_stall_rad, speed2.size).reshape(speed2.shape)
    return alpha, f(np.full(speed2.shape, aero.alpha_stall_rad)) >= 0.0


def excess_updraft(cfg: PlantConfig, aero: PlantAero, wind) -> np.ndarray:
    """Updraft beyond the zero-throttle sink rate [m/s], NaN where the aircraft cannot be carried."""
    speed2, gamma, _ = _flow(wind)
    bal = _Balance(cfg, aero)
    alpha, carried = zero_throttle_aoa(cfg, aero, wind)
    _, cd = aero.coefficients(alpha)
    drag = (bal.q_coeff * cd + bal.prop_coeff) * speed2
    excess = np.sqrt(speed2) * (np.sin(gamma) - drag / GRAVITY_MPS2)
    return np.where(carried, excess, np.nan)
