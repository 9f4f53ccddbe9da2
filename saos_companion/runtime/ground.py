"""A ground station's messages to our component, read into operator commands (no I/O, no state).

COMMAND_LONG with a user command of ``mavparams.USER_COMMANDS`` (anything else: UNSUPPORTED);
PARAM_SET of a parameter of ``mavparams.PARAMS``; PARAM_REQUEST_LIST and PARAM_REQUEST_READ (by
index, or by name when the index is -1, as the MAVLink parameter protocol says). The reply goes
back to the sender once the core has applied the command.
"""

from __future__ import annotations

from typing import Any

from .mavparams import PARAM_INDEX, PARAMS, USER_COMMANDS
from .operator import AckReply, Command, ParamReply, ReadParams, Unsupported

SOURCE = "mavlink"
PARAM_SOURCE = "mavlink-param"


def param_name(raw: Any) -> str:
    """A MAVLink char[16] as text (pymavlink gives str or bytes, NUL-padded)."""
    text = raw if isinstance(raw, str) else bytes(raw).decode(errors="replace")
    return text.split("\x00", 1)[0]


def decode(msg: Any) -> Command | None:
    """The command in a message addressed to us, or None if it is none of ours."""
    kind = msg.get_type()
    if kind == "COMMAND_LONG":
        reply = AckReply(msg.command, msg.get_srcSystem(), msg.get_srcComponent())
        user = USER_COMMANDS.get(msg.command)
        return user.decode(msg, SOURCE, reply) if user is not None else Unsupported(SOURCE, reply)
    if kind == "PARAM_SET":
        name = param_name(msg.param_id)
        i = PARAM_INDEX.get(name)
        if i is None:
            return None                       # not ours: a parameter server stays silent
        return PARAMS[i].write(msg.param_value, PARAM_SOURCE, ParamReply((name,)))
    if kind == "PARAM_REQUEST_LIST":
        return ReadParams(PARAM_SOURCE, ParamReply(tuple(p.name for p in PARAMS)))
    if kind == "PARAM_REQUEST_READ":
        if 0 <= msg.param_index < len(PARAMS):
            name = PARAMS[msg.param_index].name
        elif msg.param_index == -1 and param_name(msg.param_id) in PARAM_INDEX:
            name = param_name(msg.param_id)
        else:
            return None
        return ReadParams(PARAM_SOURCE, ParamReply((name,)))
    return None

