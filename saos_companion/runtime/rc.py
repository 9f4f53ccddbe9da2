"""The pilot's RC switches (RC_CHANNELS) read into operator commands: preset, search, reference.

A switch acts only when it moves into another band (its position at start is not a command); the
middle band of the preset and search switches does nothing, the reference switch's middle band is the
configured reference. Channels that are not present (0 or 65535 µs) are ignored.
"""

from __future__ import annotations

from typing import Any

from .config import SwitchConfig
from .operator import Command, MoveReference, Search, SetPreset

NOT_PRESENT = (0, 65535)


class RcSwitches:
    def __init__(self, cfg: SwitchConfig, reference_ned_m: tuple[float, float, float]):
        self.cfg = cfg
        self.reference_ned_m = tuple(reference_ned_m)
        self.bands: dict[str, str] = {}            # switch -> last band seen

    def _band(self, msg: Any, channel: int) -> str | None:
        if channel <= 0:
            return None
        pwm = getattr(msg, f"chan{channel}_raw", 0)
        if pwm in NOT_PRESENT:
            return None
        sw = self.cfg
        return "low" if pwm < sw.rc_low_max_us else "high" if pwm > sw.rc_high_min_us else "mid"

    def _moved(self, msg: Any, switch: str, channel: int) -> str | None:
        """The band the switch moved into, or None (no switch, no change, or the first reading)."""
        band = self._band(msg, channel)
        if band is None:
            return None
        before = self.bands.get(switch)
        self.bands[switch] = band
        return band if before is not None and band != before else None

    def update(self, msg: Any) -> list[Command]:
        """The commands one RC_CHANNELS message gives."""
        sw, out = self.cfg, []
        band = self._moved(msg, "preset", sw.rc_channel)
        if band in ("low", "high"):
            out.append(SetPreset(sw.rc_low_preset if band == "low" else sw.rc_high_preset, f"rc{sw.rc_channel}"))
        band = self._moved(msg, "search", sw.rc_search_channel)
        if band in ("low", "high"):
            out.append(Search("start" if band == "high" else "pause", f"rc{sw.rc_search_channel}"))
        band = self._moved(msg, "reference", sw.rc_reference_channel)
        if band is not None:
            offset = {"low": sw.rc_reference_low_offset_m, "high": sw.rc_reference_high_offset_m}.get(band, (0, 0, 0))
            out.append(MoveReference(tuple(b + o for b, o in zip(self.reference_ned_m, offset)),
                                     f"rc{sw.rc_reference_channel}"))
        return out
