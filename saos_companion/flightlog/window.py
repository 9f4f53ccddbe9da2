"""When a worker thread beside the control loop may run: between two ticks.

The flight log's writer and the live view's publisher share the interpreter lock with the control loop.
The loop calls ``pause()`` when a tick starts and ``resume(until_ns)`` when it ends; a worker does its
work only while the window is open (``wait_open`` before each item), so it never holds the lock when the
loop wakes up for its next deadline. Without a loop (``until_ns`` infinite) the window stays open.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Callable


class Bell:
    """A wake-up for one waiting thread, cheaper to ring than ``threading.Event.set`` (a bare lock release,
    no Python-level condition): the control loop rings it once a tick."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._lock.acquire()

    def ring(self) -> None:
        try:
            self._lock.release()
        except RuntimeError:          # already rung and not yet heard
            pass

    def wait(self, timeout: float) -> None:
        self._lock.acquire(timeout=timeout)


class TickWindow:
    def __init__(self) -> None:
        self.allow_until_ns: float = math.inf   # the window ends here (0: a tick runs; inf: no loop)
        self.bell = Bell()                   # rung by resume() when the worker waits for it, and by release()
        self._waiting = False

    def pause(self) -> None:
        """A tick starts: the worker waits. A plain store, no lock: the worker reads it before each item."""
        self.allow_until_ns = 0

    def resume(self, until_ns: float = math.inf) -> None:
        """The tick is done; the worker may run until ``until_ns`` (monotonic), shortly before the next one.
        Wakes the worker if it waits (a worker that polled instead would contend for the interpreter lock
        during the ticks)."""
        self.allow_until_ns = until_ns
        if self._waiting:
            self.bell.ring()

    def release(self) -> None:
        """No loop any more (closing): open for good, and wake the worker."""
        self.allow_until_ns = math.inf
        self.bell.ring()

    def is_open(self) -> bool:
        return time.monotonic_ns() < self.allow_until_ns

    def wait(self, ready: Callable[[], bool], timeout_s: float = 0.05) -> None:
        """Until ``ready()``, or the bell (re-checked after announcing the wait, so a resume() in between is
        not lost: it rings, and the wait returns at once)."""
        self._waiting = True
        try:
            if not ready():
                self.bell.wait(timeout_s)
        finally:
            self._waiting = False

    def wait_open(self, stopped: Callable[[], bool]) -> None:
        """Until the window is open (or ``stopped()``): between two ticks."""
        while not stopped() and not self.is_open():
            self.wait(self.is_open)
