"""Bounded, preallocated histories for the loop's statistics and the run's summary.

A companion may fly for hours: what it keeps for the summary and the live view must have a fixed
size, and must not grow the interpreter's object count (a bounded ``deque`` of floats costs about
32 bytes and one garbage-collected object per value; these rings cost 8 bytes and none).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np


class Ring:
    """The last ``capacity`` numbers, oldest first; ``append``, ``len``, ``[-1]``, iteration, ``np.asarray``."""

    def __init__(self, capacity: int, dtype=np.float64):
        # filled, not just reserved: the memory is taken (and any shortage shows) at start, not mid-flight
        self.data = np.full(capacity, 0, dtype=dtype)
        self.capacity = capacity
        self.count = 0                 # appended ever; the ring holds min(count, capacity)

    def append(self, value) -> None:
        self.data[self.count % self.capacity] = value
        self.count += 1

    def clear(self) -> None:
        self.count = 0

    def __len__(self) -> int:
        return min(self.count, self.capacity)

    def __bool__(self) -> bool:
        return self.count > 0

    def values(self) -> np.ndarray:
        """A copy, oldest first."""
        n = len(self)
        if self.count <= self.capacity:
            return self.data[:n].copy()
        k = self.count % self.capacity
        return np.concatenate([self.data[k:], self.data[:k]])

    def last(self, n: int) -> np.ndarray:
        v = self.values()
        return v[-n:] if n > 0 else v[:0]

    def __getitem__(self, i: int):
        n = len(self)
        if not -n <= i < n:
            raise IndexError("ring index out of range")
        j = (self.count - n + (i % n)) % self.capacity
        return self.data[j].item()

    def __iter__(self) -> Iterator:
        return iter(self.values().tolist())

    def __array__(self, dtype=None, copy=None):
        v = self.values()
        return v if dtype is None else v.astype(dtype)


@dataclass(slots=True)
class TickSample:
    t_s: float
    state: str
    preset: str
    mode: str
    position: tuple[float, float, float] | None
    throttle: float | None
    sent: bool
    reference: tuple[float, float, float] | None = None     # the reference in force at this tick


@dataclass
class SampleColumns:
    """Tick samples as columns, oldest first: ``names[code]`` is a state, preset or mode; NaN rows in
    ``position``/``reference``/``throttle`` stand for None."""

    t_s: np.ndarray
    state: np.ndarray
    preset: np.ndarray
    mode: np.ndarray
    position: np.ndarray          # (n, 3)
    reference: np.ndarray         # (n, 3)
    throttle: np.ndarray
    sent: np.ndarray
    names: list[str]


class SampleRing:
    """The last ``capacity`` tick samples in columns; iterating gives ``TickSample`` objects again."""

    def __init__(self, capacity: int):
        self.t = Ring(capacity)
        self.codes = Ring(capacity, np.int32)        # state, preset, mode: 10 bits each
        self.position = np.full((capacity, 3), np.nan)
        self.reference = np.full((capacity, 3), np.nan)
        self.throttle = Ring(capacity)
        self.sent = Ring(capacity, np.bool_)
        self.names: dict[str, int] = {}
        self.by_code: list[str] = []

    def _code(self, name: str) -> int:
        code = self.names.get(name)
        if code is None:
            code = self.names[name] = len(self.by_code)
            self.by_code.append(name)
        return code

    def append(self, t_s: float, state: str, preset: str, mode: str,
               position: tuple[float, float, float] | None, throttle: float | None, sent: bool,
               reference: tuple[float, float, float] | None = None) -> None:
        """One tick's sample (the fields of ``TickSample``, without building one in the loop)."""
        slot = self.t.count % self.t.capacity
        self.t.append(t_s)
        self.codes.append(self._code(state) | self._code(preset) << 10 | self._code(mode) << 20)
        self.position[slot] = position if position is not None else (np.nan, np.nan, np.nan)
        self.reference[slot] = reference if reference is not None else (np.nan, np.nan, np.nan)
        self.throttle.append(np.nan if throttle is None else throttle)
        self.sent.append(sent)

    def __len__(self) -> int:
        return len(self.t)

    def columns(self) -> SampleColumns:
        """The samples kept, oldest first, as arrays (no object per tick: an hour's summary at 100 Hz
        would build 360 000 of them)."""
        n, cap, count = len(self.t), self.t.capacity, self.t.count
        slots = (np.arange(n) + (count - n)) % cap
        codes = self.codes.data[slots]
        return SampleColumns(self.t.data[slots], codes & 1023, codes >> 10 & 1023, codes >> 20 & 1023,
                             self.position[slots], self.reference[slots], self.throttle.data[slots],
                             self.sent.data[slots], list(self.by_code))

    def __iter__(self) -> Iterator[TickSample]:
        n, cap, count = len(self.t), self.t.capacity, self.t.count
        slots = [(count - n + i) % cap for i in range(n)]
        names = self.by_code
        for j in slots:
            code = int(self.codes.data[j])
            p, r = self.position[j], self.reference[j]
            thr = float(self.throttle.data[j])
            yield TickSample(float(self.t.data[j]), names[code & 1023], names[code >> 10 & 1023],
                             names[code >> 20 & 1023], None if np.isnan(p[0]) else (float(p[0]), float(p[1]),
                                                                                     float(p[2])),
                             None if np.isnan(thr) else thr, bool(self.sent.data[j]),
                             None if np.isnan(r[0]) else (float(r[0]), float(r[1]), float(r[2])))
