"""Control effectiveness G = G_T + G_L + G_D of the paper (§III), and its reduced 2x2 blocks.

The acceleration model behind it (specific force in NED, per unit mass)::

    a(phi, theta, T) = g e_z + T x_b(phi, theta, psi) + L(alpha) l(phi, psi) + D(alpha) h(psi)

    x_b = Rz(psi) Rx(phi) Ry(theta) [1, 0, 0]   thrust along the body x axis
    l   = [s_psi s_phi, -c_psi s_phi, c_phi]    lift direction, pitch ignored (the paper's assumption)
    h   = [c_psi, s_psi, 0]                      heading direction, drag acts along it

Sign conventions (all quantities per unit mass, m/s^2):
* ``lift`` L is the signed force along l, which points *down* at wings level: upward lift is
  **negative** (L ~ -g in level flight). ``lift_slope`` = dL/dalpha, negative when more AoA gives
  more upward lift.
* ``drag_slope`` = dD/dalpha with D the signed force along h: drag is negative, so dD/dalpha < 0
  when more AoA gives more drag.
* dalpha/dtheta = 1 (the wind is taken as constant at the position).

Columns are d a / d(phi, theta, T). The paper prints the drag column as [-c_psi D', s_psi D', 0];
the derivative of its own D_N = [c_psi D, s_psi D, 0] is [c_psi D', s_psi D', 0], used here (the
original implementation agrees). Entries are returned row-major as 3 rows of 3 (floats or arrays).
"""

from __future__ import annotations

from typing import Any

from .backend import NUMPY



def effectiveness(phi: Any, theta: Any, psi: Any, thrust: Any, lift: Any, lift_slope: Any,
                  drag_slope: Any, xp: Any = NUMPY) -> list[list[Any]]:
    """Full 3x3 G at the given attitude (ZXY), specific thrust and lift/drag terms."""
    sphi, cphi = xp.sin(phi), xp.cos(phi)
    sth, cth = xp.sin(theta), xp.cos(theta)
    spsi, cpsi = xp.sin(psi), xp.cos(psi)
    # d/dphi: thrust and lift terms
    t_sth = thrust * sth
    g00 = spsi * cphi * (lift - t_sth)
    g10 = cpsi * cphi * (t_sth - lift)
    g20 = sphi * (t_sth - lift)
    # d/dtheta: thrust, lift slope and drag slope
    g01 = (-sth * cpsi - sphi * cth * spsi) * thrust + sphi * spsi * lift_slope + cpsi * drag_slope
    g11 = (-sth * spsi + sphi * cth * cpsi) * thrust - sphi * cpsi * lift_slope + spsi * drag_slope
    g21 = -cphi * cth * thrust + cphi * lift_slope
    # d/dT: the body x axis
    g02 = cth * cpsi - sphi * sth * spsi
    g12 = cth * spsi + sphi * sth * cpsi
    g22 = -cphi * sth
    return [[g00, g01, g02], [g10, g11, g12], [g20, g21, g22]]


def specific_acceleration(phi: Any, theta: Any, psi: Any, thrust: Any, lift: Any, drag: Any,
                          gravity_mps2: float, xp: Any = NUMPY) -> list[Any]:
    """The model acceleration a(phi, theta, T) itself (NED), for tests and simulation checks."""
    sphi, cphi = xp.sin(phi), xp.cos(phi)
    sth, cth = xp.sin(theta), xp.cos(theta)
    spsi, cpsi = xp.sin(psi), xp.cos(psi)
    xb = [cth * cpsi - sphi * sth * spsi, cth * spsi + sphi * sth * cpsi, -cphi * sth]
    l_dir = [spsi * sphi, -cpsi * sphi, cphi]
    h_dir = [cpsi, spsi, 0.0]
    return [thrust * xb[i] + lift * l_dir[i] + drag * h_dir[i] + (gravity_mps2 if i == 2 else 0.0)
            for i in range(3)]


def reduced_rows(G: list[list[Any]], v: list[Any], use_xy: Any, xp: Any = NUMPY
                 ) -> tuple[list[list[Any]], list[Any]]:
    """The two rows of G (all three columns) and of v kept by the reduced problem.

    ``use_xy`` true keeps rows x, y (longitudinal + lateral); false keeps y, z. It may differ per
    batch row. The reduced G is the roll and pitch columns of these rows.
    """
    rows = [[xp.where(use_xy, G[0][j], G[1][j]) for j in range(3)],
            [xp.where(use_xy, G[1][j], G[2][j]) for j in range(3)]]
    return rows, [xp.where(use_xy, v[0], v[1]), xp.where(use_xy, v[1], v[2])]


def rotate_rows_to_heading(G: list[list[Any]], v: list[Any], psi: Any, xp: Any = NUMPY
                           ) -> tuple[list[list[Any]], list[Any]]:
    """Express the rows of G and v in the heading frame (x forward, y right, z down)."""
    c, s = xp.cos(psi), xp.sin(psi)
    Gh = [[c * G[0][j] + s * G[1][j] for j in range(3)],
          [-s * G[0][j] + c * G[1][j] for j in range(3)],
          list(G[2])]
    vh = [c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]]
    return Gh, vh
