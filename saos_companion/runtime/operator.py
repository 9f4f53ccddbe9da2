"""Operator commands: what a pilot, a ground station, the terminal or a timer asks of the companion.

Every source posts typed commands to one ``CommandQueue``; the control loop drains it at the start
of a tick and the core applies them in order, on the loop's own thread. So no command source ever
touches the companion's state while a tick runs, and a command is an event in the log exactly once.

A command may carry a ``reply``: what the core answers once it has applied it (a COMMAND_ACK with
the result, or PARAM_VALUE records of the parameters it changed or was asked for).
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass
from typing import Union


@dataclass(frozen=True)
class AckReply:
    """Answer with COMMAND_ACK to this sender."""

    command: int
    target_system: int
    target_component: int


@dataclass(frozen=True)
class ParamReply:
    """Answer with the current PARAM_VALUE of these parameters."""

    names: tuple[str, ...]


Reply = Union[AckReply, ParamReply, None]


@dataclass(frozen=True)
class SetPreset:
    name: str
    source: str
    reply: Reply = None


@dataclass(frozen=True)
class MoveReference:
    """Absolute (NaN on an axis: keep it), or ``relative``: added to the reference in force when applied."""

    ned_m: tuple[float, float, float]
    source: str
    relative: bool = False
    reply: Reply = None


SEARCH_ACTIONS = ("start", "pause", "reset", "toggle")      # toggle: pause when running, else start


@dataclass(frozen=True)
class Search:
    action: str
    source: str
    reply: Reply = None


@dataclass(frozen=True)
class Engage:
    """engage: request — start the setpoint stream, then ask for the mode."""

    source: str
    reply: Reply = None


@dataclass(frozen=True)
class Refuse:
    """A request that could not even be read (a bad index, an unknown action): refused, and said so."""

    text: str
    source: str
    reply: Reply = None


@dataclass(frozen=True)
class Unsupported:
    """A command we do not implement: MAV_RESULT_UNSUPPORTED, no event."""

    source: str
    reply: Reply = None


@dataclass(frozen=True)
class ReadParams:
    """PARAM_REQUEST_LIST / _READ: answered from the state in force when applied."""

    source: str
    reply: Reply = None


Command = Union[SetPreset, MoveReference, Search, Engage, Refuse, Unsupported, ReadParams]


class CommandQueue:
    """Many producers (any thread), one consumer (the control loop)."""

    def __init__(self) -> None:
        self._items: deque = deque()
        self._lock = threading.Lock()

    def post(self, command: Command) -> None:
        with self._lock:
            self._items.append(command)

    def drain(self) -> list[Command]:
        if not self._items:                     # the common case in a tick: nothing to take, no lock
            return []
        with self._lock:
            out = list(self._items)
            self._items.clear()
        return out

    def __len__(self) -> int:
        return len(self._items)
