"""One source, two kinds of numbers: Python floats for one aircraft, numpy arrays for a batch.

The control math is written once against the small namespace below (``xp``). With :data:`SCALAR`
every quantity is a Python float, which is the fastest way to run one aircraft in Python (numpy's
per-call overhead dominates at N = 1); with :data:`NUMPY` every quantity is an array of shape (N,)
and one call advances N aircraft. Each quantity is its own variable ("structure of arrays"), so
the same expressions serve both. Tests check that both give the same numbers.
"""

from __future__ import annotations

import bisect
import math
from typing import Any

import numpy as np


class ScalarBackend:
    """Operations on Python floats and bools."""

    name = "scalar"
    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    sqrt = staticmethod(math.sqrt)
    atan2 = staticmethod(math.atan2)

    @staticmethod
    def asin(x: float) -> float:
        return math.asin(-1.0 if x < -1.0 else 1.0 if x > 1.0 else x)

    @staticmethod
    def where(cond: Any, a: Any, b: Any) -> Any:
        return a if cond else b

    @staticmethod
    def minimum(a: float, b: float) -> float:
        return a if a < b else b

    @staticmethod
    def maximum(a: float, b: float) -> float:
        return a if a > b else b

    @staticmethod
    def clip(x: float, lo: float, hi: float) -> float:
        return lo if x < lo else hi if x > hi else x

    @staticmethod
    def any(x: Any) -> bool:
        return bool(x)

    @staticmethod
    def all(x: Any) -> bool:
        return bool(x)

    @staticmethod
    def logical_not(x: Any) -> bool:
        return not x

    @staticmethod
    def isfinite(x: float) -> bool:
        return math.isfinite(x)

    @staticmethod
    def abs(x: float) -> float:
        return abs(x)

    @staticmethod
    def as_value(x: Any) -> float:
        return float(x)

    @staticmethod
    def int_zeros(like: Any = None) -> int:
        return 0

    @staticmethod
    def falses(like: Any = None) -> bool:
        return False

    @staticmethod
    def lookup(breaks: list[float], x: float) -> int:
        """Index of the interval of ``breaks`` holding x (clamped to the first/last interval)."""
        i = bisect.bisect_right(breaks, x) - 1
        last = len(breaks) - 2
        return 0 if i < 0 else last if i > last else i

    @staticmethod
    def take(table: list[float], index: int) -> float:
        return table[index]


class NumpyBackend:
    """The same operations, elementwise on arrays of shape (N,)."""

    name = "numpy"
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    sqrt = staticmethod(np.sqrt)
    atan2 = staticmethod(np.arctan2)
    where = staticmethod(np.where)
    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)

    @staticmethod
    def any(x: Any) -> Any:
        return x.any() if type(x) is np.ndarray else np.any(x)     # the method: half np.any's cost per call

    @staticmethod
    def all(x: Any) -> Any:
        return x.all() if type(x) is np.ndarray else np.all(x)

    logical_not = staticmethod(np.logical_not)
    isfinite = staticmethod(np.isfinite)
    abs = staticmethod(np.abs)

    @staticmethod
    def asin(x: np.ndarray) -> np.ndarray:
        return np.arcsin(np.minimum(np.maximum(x, -1.0), 1.0))     # np.clip's values, at a third of its cost

    @staticmethod
    def clip(x: np.ndarray, lo: Any, hi: Any) -> np.ndarray:
        return np.minimum(np.maximum(x, lo), hi)

    @staticmethod
    def as_value(x: Any) -> np.ndarray:
        return np.asarray(x, dtype=float)

    @staticmethod
    def int_zeros(like: np.ndarray) -> np.ndarray:
        return np.zeros(np.shape(like), dtype=int)

    @staticmethod
    def falses(like: np.ndarray) -> np.ndarray:
        return np.zeros(np.shape(like), dtype=bool)

    @staticmethod
    def lookup(breaks: np.ndarray, x: np.ndarray) -> np.ndarray:
        i = np.searchsorted(breaks, x, side="right") - 1
        return np.minimum(np.maximum(i, 0), len(breaks) - 2)     # np.clip costs several times more per call

    @staticmethod
    def take(table: np.ndarray, index: np.ndarray) -> np.ndarray:
        return table[index]


SCALAR = ScalarBackend()
NUMPY = NumpyBackend()
