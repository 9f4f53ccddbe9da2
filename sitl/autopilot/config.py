"""The simulated autopilot's settings (``configs/sitl/*.yaml``), declared once with units."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from saos_companion.config import load_config_file, resolve_config_path
from saos_companion.params import ConfigError, param, section

from ..plant import PLANT_MODELS, YAW_MODES


@dataclass(frozen=True)
class LinkParams:
    """The two UDP links, with PX4 SITL's port roles: the vehicle sends first, to where a ground station and
    an offboard program listen, and answers whoever talks back (PX4 ``px4-rc.mavlink``: GCS link local
    18570 -> 14550, offboard link local 14580 -> 14540)."""

    bind_host: str = param("127.0.0.1", "address the vehicle's own sockets bind (loopback by default)")
    remote_host: str = param("127.0.0.1", "where the vehicle sends its streams until a peer talks back")
    companion_port: int = param(14540, "offboard link: UDP port the vehicle sends to, where the companion "
                                "listens (saos run: udpin:127.0.0.1:14540)", min=1, max=65535)
    companion_local_port: int = param(14580, "offboard link: the vehicle's own UDP port, which answers whoever "
                                      "sends to it (0: any free port)", min=0, max=65535)
    gcs_port: int = param(14550, "ground-station link: UDP port the vehicle sends to, where QGroundControl, "
                          "MAVProxy and MAVSDK listen by default (0: no ground-station link)", min=0, max=65535)
    gcs_local_port: int = param(18570, "ground-station link: the vehicle's own UDP port (0: any free port)", min=0,
                                max=65535)
    system_id: int = param(1, "the vehicle's MAVLink system id", min=1, max=254)
    companion_transport: str = param("udp", "the companion link: UDP, or a serial port emulated by a "
                                     "pseudo-terminal (its /dev/pts path is printed; connect at any baud)",
                                     choices=("udp", "pty"))
    signing_key_file: str = param("", "MAVLink 2 signing on every link, as an autopilot with a key set: file with "
                                  "the 32-byte key (64 hex characters or 32 raw bytes, mode 600); unsigned "
                                  "messages are rejected (empty: no signing)")


@dataclass(frozen=True)
class RatesParams:
    """Telemetry rates [Hz]; 0 switches a stream off. SET_MESSAGE_INTERVAL changes them at run time."""

    attitude_hz: float = param(50.0, "ATTITUDE", "Hz", min=0.0, max=500.0)
    attitude_quaternion_hz: float = param(100.0, "ATTITUDE_QUATERNION", "Hz", min=0.0, max=500.0)
    local_position_ned_hz: float = param(100.0, "LOCAL_POSITION_NED (from mocap)", "Hz", min=0.0, max=500.0)
    pose_hz: float = param(50.0, "ODOMETRY (PX4) or ATT_POS_MOCAP (ArduPlane)", "Hz", min=0.0, max=500.0)
    highres_imu_hz: float = param(100.0, "HIGHRES_IMU", "Hz", min=0.0, max=500.0)
    vfr_hud_hz: float = param(20.0, "VFR_HUD", "Hz", min=0.0, max=500.0)
    airspeed_hz: float = param(20.0, "AIRSPEED", "Hz", min=0.0, max=500.0)
    aoa_hz: float = param(100.0, "AOA_SSA (ArduPlane) or NAMED_VALUE_FLOAT AOA (PX4)", "Hz", min=0.0, max=500.0)
    rc_channels_hz: float = param(5.0, "RC_CHANNELS", "Hz", min=0.0, max=500.0)
    servo_output_raw_hz: float = param(5.0, "SERVO_OUTPUT_RAW", "Hz", min=0.0, max=500.0)
    attitude_target_hz: float = param(10.0, "ATTITUDE_TARGET echo (PX4 only)", "Hz", min=0.0, max=500.0)
    sys_status_hz: float = param(1.0, "SYS_STATUS", "Hz", min=0.0, max=50.0)
    system_time_hz: float = param(1.0, "SYSTEM_TIME", "Hz", min=0.0, max=50.0)
    max_hz: float = param(500.0, "highest rate a stream can be set to (ArduPilot caps at 0.8 x SCHED_LOOP_RATE, "
                          "40 Hz by default)", "Hz", min=1.0, max=2000.0)


@dataclass(frozen=True)
class FaultParams:
    """Fault injection, off by default (seeded)."""

    loss_pct: float = param(0.0, "packets dropped, each direction", "%", min=0.0, max=100.0)
    latency_ms: float = param(0.0, "added one-way delay, each direction", "ms", min=0.0, max=2000.0)
    jitter_ms: float = param(0.0, "uniform random extra delay 0..this (reorders packets)", "ms", min=0.0,
                             max=2000.0)
    nan_pct: float = param(0.0, "telemetry messages with a NaN in their first float field", "%", min=0.0,
                           max=100.0)
    pose_dropout_s: tuple[float, float] = param((0.0, 0.0), "pose messages stop from t0 for a duration "
                                                "[t0, duration] (duration 0: none)", "s", min=0.0)
    aoa_dropout_s: tuple[float, float] = param((0.0, 0.0), "AoA messages stop [t0, duration]", "s", min=0.0)
    seed: int = param(0, "seed of the fault injection", min=0)


@dataclass(frozen=True)
class SitlConfig:
    """One simulated autopilot + aircraft + wind."""

    flavour: str = param("px4", "autopilot behaviour", choices=("px4", "ardupilot"))
    aircraft: str = param("eclipson_c", "controller aircraft file the fallback hold uses (configs/aircraft)")
    plant: str = param("", "simulated aircraft (configs/plant; default: same name as aircraft)")
    wind: str = param("ojf_ramp", "wind file (configs/wind)")
    start_ned_m: tuple[float, float, float] = param((1.1, 0.0, -2.8), "where the aircraft starts, hovering in "
                                                    "trim, held by the autopilot", "m")
    plant_rate_hz: float = param(300.0, "plant integration rate", "Hz", min=250.0, max=2000.0)
    plant_model: str = param("point_mass", "the simulated aircraft: point mass with an attitude response, or the "
                             "6-DOF rigid body flown by an emulated autopilot", choices=PLANT_MODELS)
    yaw_mode: str = param("", "6-DOF: how the emulated autopilot flies yaw (default: the flavour's own: PX4 turn "
                          "coordination, ArduPlane rudder mix; heading_hold; plant: the plant file's "
                          "attitude_loop.yaw_mode)", choices=("", "plant", *YAW_MODES))
    setpoint_timeout_s: float = param(0.0, "override of the flavour's setpoint-loss timeout (0: the flavour's: "
                                      "PX4 COM_OF_LOSS_T 1 s, ArduPlane 3 s)", "s", min=0.0, max=60.0)
    start_mode: str = param("", "mode at start (default: the flavour's hold/loiter mode)")
    seed: int = param(0, "seed of sensor noise, heading disturbance and turbulence", min=0)
    link: LinkParams = section(LinkParams)
    rates: RatesParams = section(RatesParams)
    faults: FaultParams = section(FaultParams)


def load_sitl_config(name_or_path: str | Path = "default", overrides: dict[str, Any] | None = None) -> SitlConfig:
    """A bundled SITL file (``default``) or a path, validated, with the files it names checked to exist."""
    from saos_companion.runtime.flavours import FLAVOURS
    cfg = load_config_file(SitlConfig, name_or_path, "sitl", overrides)
    where = resolve_config_path(name_or_path, "sitl")
    problems = []
    for key, name in (("aircraft", cfg.aircraft), ("plant", cfg.plant or cfg.aircraft), ("wind", cfg.wind)):
        if key == "plant" and not cfg.plant and problems:
            continue                      # the aircraft's name, already reported
        target = resolve_config_path(name, key)
        if not target.is_file():
            problems.append(f"{where}: {key}: no {key} file {name!r} ({target}: no such file)")
    link = cfg.link
    if link.bind_host in (link.remote_host, "0.0.0.0"):      # one machine: a link must not send to itself
        ports = {"link.companion_local_port": link.companion_local_port, "link.gcs_local_port": link.gcs_local_port}
        targets = {"link.companion_port": link.companion_port, "link.gcs_port": link.gcs_port}
        for key, local in ports.items():
            clash = [k for k, v in {**ports, **targets}.items() if k != key and local != 0 and v == local]
            if clash:
                problems.append(f"{where}: {key}: {local} is also {clash[0]} (each link needs a port of its own)")
                break
    modes = FLAVOURS[cfg.flavour].modes
    if cfg.start_mode and cfg.start_mode not in modes:
        problems.append(f"{where}: start_mode: {cfg.start_mode!r} is not a {cfg.flavour} mode ({', '.join(modes)})")
    if problems:
        raise ConfigError(problems)
    return cfg
