"""2nd-order Butterworth low-pass, the same for every signal INDI compares (docs/controller.md, "One step").

INDI subtracts the filtered measured acceleration from the setpoint and adds the increment to the
filtered attitude and thrust: all of them must see the same delay, so they all pass through one
design (scipy.signal.butter, bilinear transform with pre-warping at the loop rate).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import signal


@dataclass(frozen=True)
class BiquadCoefficients:
    """y = b0 x + z1; z1' = b1 x - a1 y + z2; z2' = b2 x - a2 y (direct form II transposed)."""

    b0: float
    b1: float
    b2: float
    a1: float
    a2: float


def butterworth_lowpass(cutoff_hz: float, rate_hz: float) -> BiquadCoefficients:
    b, a = signal.butter(2, cutoff_hz, btype="low", fs=rate_hz)
    b = b / a[0]
    a = a / a[0]
    return BiquadCoefficients(float(b[0]), float(b[1]), float(b[2]), float(a[1]), float(a[2]))


class LowPassBank:
    """Independent channels of one biquad design; each channel a float or an (N,) array."""

    def __init__(self, coeffs: BiquadCoefficients, initial: list[Any]):
        self.c = coeffs
        self.z1: list[Any] = []
        self.z2: list[Any] = []
        self.reset(initial)

    def reset(self, values: list[Any]) -> None:
        """Start every channel in steady state at the given values (output = input = value)."""
        c = self.c
        self.z1 = [(1.0 - c.b0) * v for v in values]
        self.z2 = [(c.b2 - c.a2) * v for v in values]

    def reset_where(self, mask: Any, values: list[Any]) -> None:
        """Reset only the batch rows in ``mask`` (numpy arrays only)."""
        c = self.c
        for i, v in enumerate(values):
            self.z1[i] = np.where(mask, (1.0 - c.b0) * v, self.z1[i])
            self.z2[i] = np.where(mask, (c.b2 - c.a2) * v, self.z2[i])

    def update(self, values: list[Any]) -> list[Any]:
        c = self.c
        out = []
        z1, z2 = self.z1, self.z2
        for i, x in enumerate(values):
            y = c.b0 * x + z1[i]
            z1[i] = c.b1 * x - c.a1 * y + z2[i]
            z2[i] = c.b2 * x - c.a2 * y
            out.append(y)
        return out

    def snapshot(self) -> tuple[list[Any], list[Any]]:
        return list(self.z1), list(self.z2)

    def restore_where(self, keep_old: Any, snapshot: tuple[list[Any], list[Any]], xp: Any) -> None:
        """Undo the last update on the rows where ``keep_old`` is true."""
        old1, old2 = snapshot
        self.z1 = [xp.where(keep_old, o, n) for o, n in zip(old1, self.z1)]
        self.z2 = [xp.where(keep_old, o, n) for o, n in zip(old2, self.z2)]


class StackedLowPassBank(LowPassBank):
    """:class:`LowPassBank` for a batch, its channels one (channels, N) stack: one array operation
    per filter step for all channels, the same arithmetic per element (so the same numbers)."""

    @staticmethod
    def _stack(values: list[Any]) -> np.ndarray:
        out = np.empty((len(values),) + np.shape(values[0]))
        for i, v in enumerate(values):
            out[i] = v
        return out

    def reset(self, values: list[Any]) -> None:
        c = self.c
        v = self._stack(values)
        self.z1 = (1.0 - c.b0) * v
        self.z2 = (c.b2 - c.a2) * v

    def reset_where(self, mask: Any, values: list[Any]) -> None:
        c = self.c
        v = self._stack(values)
        self.z1 = np.where(mask, (1.0 - c.b0) * v, self.z1)
        self.z2 = np.where(mask, (c.b2 - c.a2) * v, self.z2)

    def update(self, values: list[Any]) -> list[Any]:
        c = self.c
        x = self._stack(values)
        y = c.b0 * x + self.z1
        self.z1 = c.b1 * x - c.a1 * y + self.z2    # new arrays each step: a snapshot stays valid
        self.z2 = c.b2 * x - c.a2 * y
        return list(y)

    def snapshot(self) -> tuple[Any, Any]:
        return self.z1, self.z2

    def restore_where(self, keep_old: Any, snapshot: tuple[Any, Any], xp: Any) -> None:
        old1, old2 = snapshot
        self.z1 = np.where(keep_old, old1, self.z1)
        self.z2 = np.where(keep_old, old2, self.z2)
