"""The companion's settings (``configs/companion/*.yaml``), declared once with units."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..config import ControllerParams, load_config_file, resolve_aircraft_path, resolve_config_path
from ..control.presets import PRESETS
from ..params import ConfigError, declarations, param, section
from .signing import parse_system_ids

DEG = math.pi / 180.0
# the controller's own lower bound on its rate, from its declaration (controller.rate_hz)
MIN_RATE_HZ = next(spec.min for name, spec, _ in declarations(ControllerParams) if name == "rate_hz")


@dataclass(frozen=True)
class LinkConfig:
    connection: str = param("udpin:127.0.0.1:14540", "mavutil connection string: udpin:HOST:PORT (listen where the "
                            "autopilot sends: PX4 SITL's and saos sitl's offboard port 14540), udpout:HOST:PORT, "
                            "tcp:HOST:PORT, or a serial device /dev/ttyAMA0")
    baud: int = param(921600, "serial baud rate (serial connections only)", min=1200)
    source_system: int = param(1, "our MAVLink system id (the vehicle's, as a companion)", min=1, max=255)
    source_component: int = param(191, "our component id (MAV_COMP_ID_ONBOARD_COMPUTER)", min=1, max=255)
    autopilot_system: int = param(1, "only messages from this system are accepted", min=1, max=255)
    autopilot_component: int = param(1, "... and this component", min=0, max=255)
    heartbeat_hz: float = param(1.0, "our HEARTBEAT rate", "Hz", min=0.2, max=10.0)
    request_rate_hz: float = param(100.0, "rate requested for the controller's inputs (SET_MESSAGE_INTERVAL)", "Hz",
                                   min=1.0, max=500.0)
    request_streams: bool = param(True, "ask the autopilot for the input streams at start")
    gcs_system_ids: str = param("255", "ground-station system ids whose commands and parameter sets are accepted, "
                                "comma-separated (empty: none; QGroundControl, Mission Planner, MAVProxy use 255)")
    signing_key_file: str = param("", "MAVLink 2 signing: file with the 32-byte key (64 hex characters or 32 raw "
                                  "bytes, mode 600); every message is signed and unsigned ones are rejected "
                                  "(empty: no signing)")
    signing_link_id: int = param(0, "MAVLink 2 signing link id of this link", min=0, max=255)


@dataclass(frozen=True)
class SafetyConfig:
    telemetry_timeout_s: float = param(0.1, "an input older than this is stale", "s", min=0.005, max=5.0)
    pose_timeout_s: float = param(0.1, "the pose older than this is lost", "s", min=0.005, max=5.0)
    airspeed_timeout_s: float = param(0.3, "airspeed older than this is stale (it streams slower)", "s", min=0.005,
                                      max=5.0)
    aoa_timeout_s: float = param(0.2, "no AoA for this long: the controller uses pitch instead (not a failsafe)",
                                 "s", min=0.005, max=5.0)
    aoa_min_rad: float = param(-25.0 * DEG, "an AoA reading below this is invalid", "rad", deg=True)
    aoa_max_rad: float = param(30.0 * DEG, "an AoA reading above this is invalid", "rad", deg=True)
    airspeed_max_mps: float = param(40.0, "an airspeed above this is invalid", "m/s", min=1.0)
    flight_box_ned_m: tuple[float, float, float, float, float, float] = param(
        (-1.5, 2.5, -1.2, 1.2, -3.8, -0.8), "x_min, x_max, y_min, y_max, z_min, z_max: leaving it is a failsafe", "m")
    failsafe_action: str = param("stop", "stop: stop sending (the autopilot's own failsafe takes over); hold: also "
                                 "request its hold mode", choices=("stop", "hold"))


@dataclass(frozen=True)
class EngageConfig:
    mode: str = param("auto", "auto: engage when the pilot selects OFFBOARD/GUIDED; request: the companion asks "
                      "for the mode itself", choices=("auto", "request"))
    lead_s: float = param(1.0, "request mode: setpoints flow this long before the mode request (PX4 wants it)",
                          "s", min=0.0, max=10.0)
    reengage: bool = param(False, "after a failsafe, engage again once inputs are good and the mode accepts")


@dataclass(frozen=True)
class SwitchConfig:
    """In-flight preset switching and reference moves."""

    rc_channel: int = param(0, "RC channel (1-18) that selects the preset (0: off)", min=0, max=18)
    rc_low_preset: str = param("BASE", "preset below rc_low_max_us")
    rc_low_max_us: int = param(1300, "upper edge of the low band", "us", min=800, max=2200)
    rc_high_preset: str = param("SAOS", "preset above rc_high_min_us")
    rc_high_min_us: int = param(1700, "lower edge of the high band", "us", min=800, max=2200)
    rc_search_channel: int = param(0, "RC channel (1-18) for the soaring position search: high starts it, low pauses "
                                   "it (0: off)", min=0, max=18)
    rc_reference_channel: int = param(0, "RC channel (1-18) whose low/mid/high bands move the reference to the "
                                      "configured one plus the low/none/high offset (0: off)", min=0, max=18)
    rc_reference_low_offset_m: tuple[float, float, float] = param((0.0, 0.0, 0.2), "offset (NED) in the low band",
                                                                  "m")
    rc_reference_high_offset_m: tuple[float, float, float] = param((0.0, 0.0, -0.2), "offset (NED) in the high band",
                                                                   "m")


@dataclass(frozen=True)
class LoopConfig:
    trigger: str = param("deadline", "deadline: fixed rate on the monotonic clock; telemetry: step as each IMU "
                         "sample arrives (lowest latency; the autopilot's IMU stream sets the rate), with a "
                         "watchdog at 1.5 periods", choices=("deadline", "telemetry"))


@dataclass(frozen=True)
class LogConfig:
    enabled: bool = param(True, "write an MCAP flight log of everything received, computed and sent")
    directory: str = param("logs", "where the logs go (relative: to the working directory)")
    part_mb: float = param(64.0, "a long flight goes on in a new linked part of the log after this many MB (the "
                           "writer's index in memory grows with a part; `saos log` reads the parts as one flight)",
                           "MB", min=1.0, max=4096.0)


@dataclass(frozen=True)
class LiveConfig:
    """The live view (docs/live.md): a Foxglove WebSocket server beside the loop."""

    enabled: bool = param(False, "serve the live view while flying (saos run --live turns it on)")
    port: int = param(8765, "its TCP port (Foxglove's default; 0: any free one, printed)", min=0, max=65535)
    host: str = param("127.0.0.1", "address it listens on: 127.0.0.1 this computer only; 0.0.0.0 every network "
                      "(anyone who reaches it can change the preset and the reference)")
    scene: str = param("", "the 3D scene's geometry: a scene file (saos sitl scene writes one) or a bundled scene "
                       "name (ojf_ramp-eclipson_c); empty: the flight box, the reference and the trail only")
    rate_hz: float = param(50.0, "each channel goes out at most this often (events always; the flight log keeps "
                           "every message)", "Hz", min=1.0, max=1000.0)


@dataclass(frozen=True)
class CompanionConfig:
    aircraft: str = param("eclipson_c", "aircraft file (configs/aircraft) with the controller's settings")
    preset: str = param("", "preset at start (default: the aircraft file's)")
    rate_hz: float = param(0.0, "control rate (0: the aircraft file's controller.rate_hz)", "Hz", min=0.0, max=1000.0)
    reference_ned_m: tuple[float, float, float] = param((1.1, 0.0, -2.8), "where to hover", "m")
    heading_rad: float = param(0.0, "which way to face (into the wind)", "rad", deg=True)
    link: LinkConfig = section(LinkConfig)
    safety: SafetyConfig = section(SafetyConfig)
    engage: EngageConfig = section(EngageConfig)
    switch: SwitchConfig = section(SwitchConfig)
    loop: LoopConfig = section(LoopConfig)
    log: LogConfig = section(LogConfig)
    live: LiveConfig = section(LiveConfig)

    def check(self) -> list[tuple[str, str]]:
        b = self.safety.flight_box_ned_m
        problems = []
        if not (b[0] < b[1] and b[2] < b[3] and b[4] < b[5]):
            problems.append(("safety.flight_box_ned_m", "each minimum must be below its maximum"))
        elif not (b[0] <= self.reference_ned_m[0] <= b[1] and b[2] <= self.reference_ned_m[1] <= b[3]
                  and b[4] <= self.reference_ned_m[2] <= b[5]):
            problems.append(("reference_ned_m", "must lie inside safety.flight_box_ned_m"))
        try:
            parse_system_ids(self.link.gcs_system_ids, "link.gcs_system_ids")
        except ConfigError as exc:
            problems.append(("link.gcs_system_ids", exc.messages[0].split(": ", 1)[1]))
        for key, name in (("preset", self.preset), ("switch.rc_low_preset", self.switch.rc_low_preset),
                          ("switch.rc_high_preset", self.switch.rc_high_preset)):
            if name and name.upper() not in PRESETS:
                problems.append((key, f"expected one of {', '.join(PRESETS)}, got {name!r}"))
        if 0.0 < self.rate_hz < MIN_RATE_HZ:
            problems.append(("rate_hz", f"expected 0 (the aircraft file's) or at least {MIN_RATE_HZ:g} Hz, got "
                                        f"{self.rate_hz:g}"))
        if self.switch.rc_low_max_us >= self.switch.rc_high_min_us:
            problems.append(("switch.rc_high_min_us", "must be above rc_low_max_us"))
        return problems


def load_companion_config(name_or_path: str | Path = "default", overrides: dict[str, Any] | None = None
                          ) -> CompanionConfig:
    """A bundled companion file (``default``) or a path, validated, its aircraft file checked to exist
    (before any link opens)."""
    cfg = load_config_file(CompanionConfig, name_or_path, "companion", overrides)
    aircraft = resolve_aircraft_path(cfg.aircraft)
    if not aircraft.is_file():
        raise ConfigError([f"{resolve_config_path(name_or_path, 'companion')}: aircraft: no aircraft file "
                           f"{cfg.aircraft!r} ({aircraft}: no such file)"])
    return cfg
