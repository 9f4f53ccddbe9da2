"""What a Foxglove client may change on the companion, declared once: the live view's parameters.

Each parameter has its meaning and unit, how its value is read from a tick's record and which operator
command (``runtime.operator``) a new value becomes. A value is never applied here: the command goes to the
companion's one command queue, and the core applies it at the start of a tick with the rules every source
meets (an unknown preset, a reference outside the flight box, a value that is not one: refused, and said so
as a warning event, which the live view shows the client as a status message). The Parameters panel, the
server's replies and docs/live.md read this table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

from ..control.presets import FLYABLE_PRESETS, PRESETS
from ..control.search import STATE_NAMES
from ..runtime.operator import SEARCH_ACTIONS, Command, MoveReference, Refuse, Search, SetPreset

SOURCE = "foxglove"
PREFIX = "/saos/"


def _preset(value: Any, configured: tuple[float, float, float]) -> Command:
    if not isinstance(value, str):
        return Refuse(f"refused preset {value!r}: expected one of {', '.join(PRESETS)}", SOURCE)
    return SetPreset(value, SOURCE)


def _offset(value: Any, configured: tuple[float, float, float]) -> Command:
    ok = (isinstance(value, (list, tuple)) and len(value) == 3 and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value))
    if not ok:
        return Refuse(f"refused reference offset {value!r}: expected three finite numbers [north, east, down] m",
                      SOURCE)
    return MoveReference(tuple(c + float(v) for c, v in zip(configured, value)), SOURCE)


def _search(value: Any, configured: tuple[float, float, float]) -> Command:
    if value not in SEARCH_ACTIONS:
        return Refuse(f"refused search action {value!r}: expected one of {', '.join(SEARCH_ACTIONS)}", SOURCE)
    return Search(value, SOURCE)


@dataclass(frozen=True)
class LiveParam:
    name: str                                               # without PREFIX
    description: str
    unit: str
    read: Callable[[Any, tuple[float, float, float]], Any]    # (TickRecord, configured reference) -> value
    write: Callable[[Any, tuple[float, float, float]], Command]   # (new value, configured reference) -> command


LIVE_PARAMS: tuple[LiveParam, ...] = (
    LiveParam("preset", "controller preset: " + ", ".join(FLYABLE_PRESETS) + " (SAOS = AOS-E-SW)", "",
              lambda r, ref: r.preset, _preset),
    LiveParam("reference_offset_ned_m", "reference = the configured one (reference_ned_m) + this offset, NED "
              "(inside safety.flight_box_ned_m)", "m",
              lambda r, ref: [round(a - b, 6) for a, b in zip(r.reference_ned_m, ref)], _offset),
    LiveParam("search", "soaring position search: reads " + ", ".join(STATE_NAMES.values()) + "; set "
              + ", ".join(SEARCH_ACTIONS), "", lambda r, ref: r.search.state, _search),
)
BY_NAME: dict[str, LiveParam] = {PREFIX + p.name: p for p in LIVE_PARAMS}


def values(record, configured: tuple[float, float, float]) -> dict[str, Any]:
    """Every parameter's value in force at ``record`` (by its full name)."""
    return {PREFIX + p.name: p.read(record, configured) for p in LIVE_PARAMS}


def command(name: str, value: Any, configured: tuple[float, float, float]) -> Command:
    """The operator command a client's new value becomes (an unknown name: refused)."""
    p = BY_NAME.get(name)
    if p is None:
        return Refuse(f"refused parameter {name!r}: not one of {', '.join(BY_NAME)}", SOURCE)
    return p.write(value, configured)
