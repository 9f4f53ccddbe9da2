"""Attitude conventions and conversions (docs/controller.md, "Conventions").

* Frames: local NED for positions, velocities and accelerations; body FRD.
* Quaternions are (w, x, y, z) and give the body orientation in NED, as MAVLink's
  ATTITUDE_QUATERNION and SET_ATTITUDE_TARGET do: v_ned = R(q) v_body, q = (1, 0, 0, 0) is level and
  facing north.
* The controller works in **ZXY Euler angles** (yaw psi, then roll phi, then pitch theta):
  R = Rz(psi) Rx(phi) Ry(theta). Its effectiveness matrix is the Jacobian for this order. MAVLink's
  ATTITUDE message uses the usual ZYX order; convert at the boundary with these functions.

Every function takes ``xp`` (see ``backend``) so it runs on floats or on arrays.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from .backend import NUMPY


def quat_from_zxy(phi: Any, theta: Any, psi: Any, xp: Any = NUMPY) -> tuple[Any, Any, Any, Any]:
    """q = qz(psi) * qx(phi) * qy(theta), (w, x, y, z)."""
    cz, sz = xp.cos(0.5 * psi), xp.sin(0.5 * psi)
    cx, sx = xp.cos(0.5 * phi), xp.sin(0.5 * phi)
    cy, sy = xp.cos(0.5 * theta), xp.sin(0.5 * theta)
    aw, ax, ay, az = cz * cx, cz * sx, sz * sx, sz * cx
    return (aw * cy - ay * sy, ax * cy - az * sy, aw * sy + ay * cy, az * cy + ax * sy)


def zxy_from_quat(w: Any, x: Any, y: Any, z: Any, xp: Any = NUMPY) -> tuple[Any, Any, Any]:
    """(phi, theta, psi) in ZXY order from a unit quaternion (w, x, y, z)."""
    r21 = 2.0 * (y * z + w * x)
    r20 = 2.0 * (x * z - w * y)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    r01 = 2.0 * (x * y - w * z)
    r11 = 1.0 - 2.0 * (x * x + z * z)
    return xp.asin(r21), xp.atan2(-r20, r22), xp.atan2(-r01, r11)


def quat_from_zyx(roll: Any, pitch: Any, yaw: Any, xp: Any = NUMPY) -> tuple[Any, Any, Any, Any]:
    """q = qz(yaw) * qy(pitch) * qx(roll): MAVLink ATTITUDE's roll, pitch, yaw."""
    cr, sr = xp.cos(0.5 * roll), xp.sin(0.5 * roll)
    cp, sp = xp.cos(0.5 * pitch), xp.sin(0.5 * pitch)
    cy, sy = xp.cos(0.5 * yaw), xp.sin(0.5 * yaw)
    return (cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr)


def zyx_from_quat(w: Any, x: Any, y: Any, z: Any, xp: Any = NUMPY) -> tuple[Any, Any, Any]:
    """(roll, pitch, yaw) in ZYX order from a unit quaternion."""
    roll = xp.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = xp.asin(2.0 * (w * y - x * z))
    yaw = xp.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def _rotation_entries(w: Any, x: Any, y: Any, z: Any) -> tuple[tuple[Any, Any, Any], ...]:
    """The rows of R(q), body -> NED, entry by entry."""
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def rotation_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) body -> NED from quaternions (..., 4)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack([np.stack(row, -1) for row in _rotation_entries(w, x, y, z)], -2)


def _rx(a: np.ndarray) -> np.ndarray:
    c, s, o, i = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([i, o, o], -1), np.stack([o, c, -s], -1), np.stack([o, s, c], -1)], -2)


def _ry(a: np.ndarray) -> np.ndarray:
    c, s, o, i = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, o, s], -1), np.stack([o, i, o], -1), np.stack([-s, o, c], -1)], -2)


def _rz(a: np.ndarray) -> np.ndarray:
    c, s, o, i = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, -s, o], -1), np.stack([s, c, o], -1), np.stack([o, o, i], -1)], -2)


def rotation_from_zxy(phi: Any, theta: Any, psi: Any) -> np.ndarray:
    """R = Rz(psi) Rx(phi) Ry(theta), body -> NED."""
    phi, theta, psi = (np.asarray(v, dtype=float) for v in (phi, theta, psi))
    return _rz(psi) @ _rx(phi) @ _ry(theta)


def rotation_from_zyx(roll: Any, pitch: Any, yaw: Any) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), body -> NED."""
    roll, pitch, yaw = (np.asarray(v, dtype=float) for v in (roll, pitch, yaw))
    return _rz(yaw) @ _ry(pitch) @ _rx(roll)


def ned_acceleration_from_imu(q: np.ndarray, specific_force_body: np.ndarray,
                              gravity_mps2: float) -> np.ndarray:
    """Kinematic NED acceleration from an accelerometer's specific force: a = R f + g e_z.

    Written out rather than with einsum: einsum's kernels add the three products in an order that
    depends on the arrays' strides and sizes, so a row of a batch would come out different in the last
    bit depending on how many rows share the batch."""
    r = rotation_from_quat(q)
    f = np.asarray(specific_force_body, dtype=float)
    fx, fy, fz = f[..., 0], f[..., 1], f[..., 2]
    a = np.stack([r[..., i, 0] * fx + r[..., i, 1] * fy + r[..., i, 2] * fz for i in range(3)], axis=-1)
    a[..., 2] += gravity_mps2
    return a


def ned_acceleration_components(q: Sequence[Any], specific_force_body: Sequence[Any],
                                gravity_mps2: float) -> tuple[Any, Any, Any]:
    """``ned_acceleration_from_imu`` on separate components — q as (w, x, y, z) and the force as
    (fx, fy, fz), each an (N,) array of a batch — with the same entries and sums (the same numbers),
    without building the (N, 3, 3) matrices."""
    r = _rotation_entries(*q)
    fx, fy, fz = specific_force_body
    a = [r[i][0] * fx + r[i][1] * fy + r[i][2] * fz for i in range(3)]
    return a[0], a[1], a[2] + gravity_mps2
