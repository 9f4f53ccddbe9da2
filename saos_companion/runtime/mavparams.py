"""What a ground station can change on the companion's own component (191), declared once.

Parameters (PARAM_SET / PARAM_REQUEST_LIST / PARAM_REQUEST_READ, REAL32) and COMMAND_LONG user
commands, each with its meaning and unit, how its value is read from the state in force and which
operator command a new value becomes. The MAVLink decoder (``ground.py``), the core's parameter
replies and the docs read these tables.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

from pymavlink.dialects.v20 import ardupilotmega as mav

from ..control.presets import FLYABLE_PRESETS, PRESETS
from .operator import Command, MoveReference, Refuse, Reply, Search, SetPreset

def _preset_index(preset: str) -> float:
    """The preset's index in FLYABLE_PRESETS; an alias (SAOS) reads as the preset it names."""
    for i, name in enumerate(FLYABLE_PRESETS):
        if PRESETS.get(preset) is PRESETS[name]:
            return float(i)
    return float(FLYABLE_PRESETS.index("AOS-E-SW"))


def _index(value: float) -> int | None:
    return int(value) if math.isfinite(value) and float(value).is_integer() else None


def _preset_from_index(value: float, source: str, reply: Reply) -> Command:
    i = _index(value)
    if i is None or not 0 <= i < len(FLYABLE_PRESETS):
        return Refuse(f"refused preset index {value!r} (0..{len(FLYABLE_PRESETS) - 1})", source, reply)
    return SetPreset(FLYABLE_PRESETS[i], source, reply)


def _axis(axis: int) -> Callable[[float, str, Reply], Command]:
    def write(value: float, source: str, reply: Reply) -> Command:
        xyz = [math.nan] * 3
        xyz[axis] = value
        return MoveReference(tuple(xyz), source, reply=reply)
    return write


@dataclass(frozen=True)
class CompanionParam:
    name: str                                            # at most 16 characters (MAVLink param_id)
    description: str
    unit: str
    read: Callable[[str, tuple[float, float, float]], float]     # (preset, reference NED) -> value
    write: Callable[[float, str, Reply], Command]                # (value, source, reply) -> the command


PARAMS: tuple[CompanionParam, ...] = (
    CompanionParam("SAOS_PRESET", "preset: " + ", ".join(f"{i} {p}" for i, p in enumerate(FLYABLE_PRESETS)), "",
                   lambda preset, ref: _preset_index(preset), _preset_from_index),
    CompanionParam("SAOS_REF_X", "reference north (inside safety.flight_box_ned_m)", "m",
                   lambda preset, ref: ref[0], _axis(0)),
    CompanionParam("SAOS_REF_Y", "reference east", "m", lambda preset, ref: ref[1], _axis(1)),
    CompanionParam("SAOS_REF_Z", "reference down (negative: above the floor)", "m", lambda preset, ref: ref[2],
                   _axis(2)),
)
PARAM_INDEX: dict[str, int] = {p.name: i for i, p in enumerate(PARAMS)}


SEARCH_CODES = {1: "start", 0: "pause", -1: "reset"}


def _user_preset(m: Any, source: str, reply: Reply) -> Command:
    return _preset_from_index(m.param1, source, reply)


def _user_reference(m: Any, source: str, reply: Reply) -> Command:
    return MoveReference((m.param1, m.param2, m.param3), source, reply=reply)


def _user_search(m: Any, source: str, reply: Reply) -> Command:
    action = SEARCH_CODES.get(_index(m.param1)) if _index(m.param1) is not None else None
    if action is None:
        return Refuse(f"refused search code {m.param1!r} (1 start, 0 pause, -1 reset)", source, reply)
    return Search(action, source, reply)


@dataclass(frozen=True)
class UserCommand:
    command: int                                         # MAV_CMD_*
    description: str
    decode: Callable[[Any, str, Reply], Command]          # (COMMAND_LONG, source, reply) -> the command


USER_COMMANDS: dict[int, UserCommand] = {c.command: c for c in (
    UserCommand(mav.MAV_CMD_USER_1, "param1: preset index (as SAOS_PRESET)", _user_preset),
    UserCommand(mav.MAV_CMD_USER_2, "param1..3: reference x, y, z [m] NED (NaN: keep that axis)", _user_reference),
    UserCommand(mav.MAV_CMD_USER_3, "param1: soaring position search 1 start, 0 pause, -1 reset", _user_search),
)}
