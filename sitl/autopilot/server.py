"""``saos sitl``: the simulated vehicle behind MAVLink over UDP, in real time.

Two UDP links with PX4 SITL's port roles: each binds its own port and *sends first*, the
ground-station link to UDP 14550 (where QGroundControl, MAVProxy and MAVSDK listen by default), the
offboard link to 14540 (where an offboard program, ``saos run`` by default, listens); each answers the
last peer that spoke to it, wherever that is. Every plant step (default
300 Hz, locked to the wall clock) the server reads what arrived, advances the vehicle and sends
what is due: HEARTBEAT, SYS_STATUS, SYSTEM_TIME and the telemetry streams at their rates (changed
by SET_MESSAGE_INTERVAL), COMMAND_ACK for every command, a minimal parameter table, TIMESYNC
replies. Fault injection (loss, latency, jitter, NaN fields, pose and AoA dropouts) sits between
the vehicle and the sockets, in both directions.
"""

from __future__ import annotations

import heapq
import math
import os
import tty
import random
import selectors
import socket
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Callable

from pymavlink.dialects.v20 import ardupilotmega as mav

from saos_companion.config import load_aircraft_config
from saos_companion.control.backend import SCALAR
from saos_companion.control.frames import quat_from_zxy, rotation_from_quat, zyx_from_quat

from ..plant.aero import plant_aero
from ..plant.config import load_plant_config
from ..wind import build_wind, load_wind_config
from .config import SitlConfig
from saos_companion.runtime.flavours import FLAVOURS, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAV_MODE_FLAG_SAFETY_ARMED
from saos_companion.runtime.signing import load_signing_key, signing_timestamp
from .vehicle import SimVehicle

MAX_CATCH_UP_STEPS = 10
TRUTH_RATE_HZ = 50.0
RC_CHANNELS = 18


class SitlPortError(OSError):
    """A link's own UDP port cannot be opened (one line for the user)."""


@dataclass
class LinkStats:
    received: int = 0
    sent: int = 0
    dropped_in: int = 0
    dropped_out: int = 0
    bad_data: int = 0
    rejected_unsigned: int = 0
    setpoints: int = 0


@dataclass
class _Port:
    name: str
    sock: socket.socket | None          # UDP, or None for a pseudo-terminal (fd)
    parser: mav.MAVLink
    peer: tuple | str | None = None
    stats: LinkStats = field(default_factory=LinkStats)
    fd: int | None = None
    slave_fd: int | None = None


# How each autopilot flies yaw in fixed-wing attitude control when the 6-DOF plant is simulated:
# PX4 coordinates the turn (the setpoint's yaw is not flown); ArduPlane by default only mixes
# rudder with aileron (KFF_RDDRMIX, YAW2SRV_DAMP 0).
FLAVOUR_YAW_MODES = {"px4": "coordinated", "ardupilot": "rudder_mix"}


class SitlServer:
    def __init__(self, cfg: SitlConfig, log: Callable[[str], None] | None = None, truth_log=None):
        """``truth_log``: a ``flightlog.FlightLog`` that receives the simulator's truth at 50 Hz."""
        self.cfg = cfg
        self.flavour = FLAVOURS[cfg.flavour]
        aircraft = load_aircraft_config(cfg.aircraft)
        plant_name = cfg.plant or cfg.aircraft
        plant = load_plant_config(plant_name)
        if cfg.yaw_mode != "plant":
            yaw_mode = cfg.yaw_mode or FLAVOUR_YAW_MODES[cfg.flavour]
            plant = replace(plant, attitude_loop=replace(plant.attitude_loop, yaw_mode=yaw_mode))
        field_ = build_wind(load_wind_config(cfg.wind), n=1, seed=cfg.seed + 2)   # with its turbulence, if any
        self.vehicle = SimVehicle(self.flavour, aircraft, plant, plant_aero(plant, plant_name), field_,
                                  cfg.start_ned_m, cfg.plant_rate_hz, cfg.setpoint_timeout_s, cfg.seed,
                                  plant_model=cfg.plant_model)
        if cfg.start_mode:
            if cfg.start_mode not in self.flavour.modes:
                raise ValueError(f"start_mode {cfg.start_mode!r} is not a {self.flavour.name} mode "
                                 f"({', '.join(self.flavour.modes)})")
            self.vehicle.mode = cfg.start_mode
        self.log = log or (lambda text: None)
        self.mav = mav.MAVLink(None, srcSystem=cfg.link.system_id, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
        self.signing_key = (load_signing_key(cfg.link.signing_key_file, "link.signing_key_file")
                            if cfg.link.signing_key_file else None)
        if self.signing_key is not None:
            self.mav.signing.secret_key = self.signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = signing_timestamp(time.time())
        self.ports: list[_Port] = []
        self.selector = selectors.DefaultSelector()
        self.serial_path: str | None = None
        if cfg.link.companion_transport == "pty":
            self._open_pty()
        link = cfg.link
        for name, remote, local in (("companion", link.companion_port, link.companion_local_port),
                                    ("gcs", link.gcs_port, link.gcs_local_port)):
            if remote == 0 or (name == "companion" and self.serial_path is not None):
                continue
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                sock.bind((link.bind_host, local))
            except OSError as exc:
                sock.close()
                self._close_ports()
                raise SitlPortError(f"cannot open UDP port {local} on {link.bind_host} ({name} link): "
                                    f"{exc.strerror or exc}") from None
            sock.setblocking(False)
            # until someone talks back, the stream goes where PX4 SITL sends it
            p = _Port(name, sock, self._parser(), peer=(link.remote_host, remote))
            self.ports.append(p)
            self.selector.register(sock, selectors.EVENT_READ, p)
        self.rng = random.Random(cfg.faults.seed)
        self.outbox: list = []        # heap of (due_s, seq, port, bytes)
        self.inbox: list = []         # heap of (due_s, seq, port, bytes)
        self.seq = 0
        self.t0 = time.monotonic()
        self.intervals = self._default_intervals()
        self.next_due = {mid: 0.0 for mid in self.intervals}
        if self.flavour.name == "px4":
            self.params = {"COM_OF_LOSS_T": self.vehicle.timeout_s, "COM_OBL_RC_ACT": 5.0, "MAV_FWDEXTSP": 1.0,
                           "MAV_SYS_ID": float(cfg.link.system_id), "SIM_RATE_HZ": cfg.plant_rate_hz}
        else:
            self.params = {"SIM_GUIDED_TO": self.vehicle.timeout_s, "SERIAL2_PROTOCOL": 2.0, "TRIM_THROTTLE": 45.0,
                           "SYSID_THISMAV": float(cfg.link.system_id), "SCHED_LOOP_RATE": 1.25 * cfg.rates.max_hz,
                           "SIM_RATE_HZ": cfg.plant_rate_hz}
        self.stop_event = threading.Event()
        self.thread: threading.Thread | None = None
        self.last_setpoint = None
        self.truth_log = truth_log
        self.truth_every = max(int(round(cfg.plant_rate_hz / TRUTH_RATE_HZ)), 1)

    # --- set-up ---------------------------------------------------------------------------

    def _parser(self) -> mav.MAVLink:
        parser = mav.MAVLink(None, srcSystem=0, srcComponent=0)
        parser.robust_parsing = True
        if self.signing_key is not None:       # unsigned or wrongly signed: rejected (and counted)
            parser.signing.secret_key = self.signing_key
            parser.signing.allow_unsigned_callback = lambda _mav, _msg_id: False
        return parser

    def _open_pty(self) -> None:
        """A serial port as a pseudo-terminal pair: we keep the master, the companion opens the slave."""
        master, slave = os.openpty()
        tty.setraw(slave)                    # no line discipline: bytes pass unchanged
        os.set_blocking(master, False)
        self.serial_path = os.ttyname(slave)
        port = _Port("companion", None, self._parser(), peer="pty", fd=master, slave_fd=slave)
        self.ports.append(port)
        self.selector.register(master, selectors.EVENT_READ, port)

    def _default_intervals(self) -> dict[int, float]:
        r = self.cfg.rates
        px4 = self.flavour.name == "px4"
        streams = {
            mav.MAVLINK_MSG_ID_HEARTBEAT: 1.0, mav.MAVLINK_MSG_ID_SYS_STATUS: r.sys_status_hz,
            mav.MAVLINK_MSG_ID_SYSTEM_TIME: r.system_time_hz, mav.MAVLINK_MSG_ID_ATTITUDE: r.attitude_hz,
            mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: r.attitude_quaternion_hz,
            mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: r.local_position_ned_hz,
            (mav.MAVLINK_MSG_ID_ODOMETRY if px4 else mav.MAVLINK_MSG_ID_ATT_POS_MOCAP): r.pose_hz,
            mav.MAVLINK_MSG_ID_HIGHRES_IMU: r.highres_imu_hz, mav.MAVLINK_MSG_ID_VFR_HUD: r.vfr_hud_hz,
            mav.MAVLINK_MSG_ID_AIRSPEED: r.airspeed_hz,
            (mav.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT if px4 else mav.MAVLINK_MSG_ID_AOA_SSA): r.aoa_hz,
            mav.MAVLINK_MSG_ID_RC_CHANNELS: r.rc_channels_hz,
            mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: r.servo_output_raw_hz,
        }
        if self.flavour.echoes_attitude_target:
            streams[mav.MAVLINK_MSG_ID_ATTITUDE_TARGET] = r.attitude_target_hz
        cap = r.max_hz
        return {mid: (1.0 / min(hz, cap) if hz > 0 else 0.0) for mid, hz in streams.items()}

    @property
    def address(self) -> tuple[str, int] | str:
        """The companion link's own end: its pseudo-terminal, or its UDP address (which answers whoever
        sends to it, e.g. ``udpout:HOST:PORT``)."""
        p = self.ports[0]
        return self.serial_path if p.sock is None else p.sock.getsockname()

    def local_address(self, name: str) -> tuple[str, int] | None:
        """The UDP address the ``companion`` or ``gcs`` link sends from (None: that link is off)."""
        for p in self.ports:
            if p.name == name and p.sock is not None:
                return p.sock.getsockname()
        return None

    # --- time -----------------------------------------------------------------------------

    def now(self) -> float:
        return time.monotonic() - self.t0

    def boot_ms(self) -> int:
        return int(self.now() * 1000) & 0xFFFFFFFF

    def boot_us(self) -> int:
        return int(self.now() * 1e6)

    # --- sending --------------------------------------------------------------------------

    def _delay(self) -> float:
        f = self.cfg.faults
        return (f.latency_ms + self.rng.uniform(0.0, f.jitter_ms)) / 1000.0

    def _lost(self) -> bool:
        return self.cfg.faults.loss_pct > 0 and self.rng.uniform(0, 100) < self.cfg.faults.loss_pct

    def send(self, msg, only: _Port | None = None) -> None:
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256     # pack() does not advance it; receivers count gaps by it
        now = self.now()
        for port in self.ports:
            if port.peer is None or (only is not None and port is not only):
                continue
            if port.name == "companion" and self._lost():
                port.stats.dropped_out += 1
                continue
            delay = self._delay() if port.name == "companion" else 0.0
            if delay <= 0.0:
                self._write(port, data)
            else:
                self.seq += 1
                heapq.heappush(self.outbox, (now + delay, self.seq, port, data))

    def _write(self, port: _Port, data: bytes) -> None:
        try:
            if port.fd is not None:
                os.write(port.fd, data)      # a full terminal buffer raises: the byte stream drops it
            else:
                port.sock.sendto(data, port.peer)
            port.stats.sent += 1
        except OSError:
            port.stats.dropped_out += 1

    def _flush(self) -> None:
        now = self.now()
        while self.outbox and self.outbox[0][0] <= now:
            _, _, port, data = heapq.heappop(self.outbox)
            self._write(port, data)

    # --- telemetry ------------------------------------------------------------------------

    def _in_dropout(self, window: tuple[float, float]) -> bool:
        t0, dur = window
        return dur > 0 and t0 <= self.vehicle.t < t0 + dur

    def _heartbeat(self):
        v = self.vehicle
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if v.armed else 0)
        return self.mav.heartbeat_encode(mav.MAV_TYPE_FIXED_WING, self.flavour.autopilot_id, base,
                                         self.flavour.modes[v.mode], mav.MAV_STATE_ACTIVE)

    def _telemetry(self, mid: int):
        v = self.vehicle
        s = v.plant.state
        inp = v.sensors.read()
        ms, us = self.boot_ms(), self.boot_us()
        f = lambda a: float(a[0]) if hasattr(a, "__len__") else float(a)
        if mid == mav.MAVLINK_MSG_ID_HEARTBEAT:
            return self._heartbeat()
        if mid == mav.MAVLINK_MSG_ID_SYS_STATUS:
            return self.mav.sys_status_encode(0, 0, 0, 100, 12000, 100, 90, 0, 0, 0, 0, 0, 0)
        if mid == mav.MAVLINK_MSG_ID_SYSTEM_TIME:
            return self.mav.system_time_encode(int(time.time() * 1e6), ms)
        if mid in (mav.MAVLINK_MSG_ID_ATTITUDE, mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION):
            w, x, y, z = (f(c) for c in inp.attitude_q)
            if mid == mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
                return self.mav.attitude_quaternion_encode(ms, w, x, y, z, f(s.roll_rate), f(s.pitch_rate),
                                                           f(s.yaw_rate))
            roll, pitch, yaw = zyx_from_quat(w, x, y, z, xp=SCALAR)
            return self.mav.attitude_encode(ms, roll, pitch, yaw, f(s.roll_rate), f(s.pitch_rate), f(s.yaw_rate))
        pose_out = self._in_dropout(self.cfg.faults.pose_dropout_s)
        if mid == mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            if pose_out:
                return None
            (px, py, pz), (vx, vy, vz) = (tuple(f(c) for c in inp.position_ned_m),
                                          tuple(f(c) for c in inp.velocity_ned_mps))
            return self.mav.local_position_ned_encode(ms, px, py, pz, vx, vy, vz)
        if mid in (mav.MAVLINK_MSG_ID_ODOMETRY, mav.MAVLINK_MSG_ID_ATT_POS_MOCAP):
            if pose_out:
                return None
            q = [f(c) for c in inp.attitude_q]
            px, py, pz = (f(c) for c in inp.position_ned_m)
            if mid == mav.MAVLINK_MSG_ID_ATT_POS_MOCAP:
                return self.mav.att_pos_mocap_encode(us, q, px, py, pz)
            # velocity in body FRD, as PX4 (up to v1.13) streams it with child_frame_id BODY_FRD
            vx, vy, vz = (float(c) for c in rotation_from_quat(q).T @ [f(c) for c in inp.velocity_ned_mps])
            nan21 = [math.nan] + [0.0] * 20
            return self.mav.odometry_encode(us, mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_FRD, px, py, pz, q,
                                            vx, vy, vz, f(s.roll_rate), f(s.pitch_rate), f(s.yaw_rate), nan21, nan21)
        if mid == mav.MAVLINK_MSG_ID_HIGHRES_IMU:
            o = v.outputs
            return self.mav.highres_imu_encode(us, f(o.fx), f(o.fy), f(o.fz), f(s.roll_rate), f(s.pitch_rate),
                                               f(s.yaw_rate), 0.2, 0.0, 0.4, 1013.0, 0.5 * 1.225 * f(o.airspeed_mps) ** 2
                                               / 100.0, -f(s.z), 20.0, 0x1FFF)
        airspeed = f(inp.airspeed_mps)
        if mid == mav.MAVLINK_MSG_ID_VFR_HUD:
            speed = math.hypot(f(s.vx), f(s.vy))
            heading = int(math.degrees(f(s.yaw))) % 360
            return self.mav.vfr_hud_encode(airspeed, speed, heading, int(round(100 * v.throttle)), -f(s.z), -f(s.vz))
        if mid == mav.MAVLINK_MSG_ID_AIRSPEED:
            return self.mav.airspeed_encode(0, airspeed, 2000, math.nan, 2)
        if mid in (mav.MAVLINK_MSG_ID_AOA_SSA, mav.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT):
            if self._in_dropout(self.cfg.faults.aoa_dropout_s) or not bool(inp.aoa_valid[0]):
                return None      # the vane reports nothing (below its minimum airspeed, or a dropout)
            aoa_deg = math.degrees(f(inp.aoa_rad))
            if mid == mav.MAVLINK_MSG_ID_AOA_SSA:
                return self.mav.aoa_ssa_encode(us, aoa_deg, math.degrees(f(v.outputs.sideslip_rad)))
            return self.mav.named_value_float_encode(ms, b"AOA", aoa_deg)
        if mid == mav.MAVLINK_MSG_ID_RC_CHANNELS:
            return self.mav.rc_channels_encode(ms, RC_CHANNELS, *v.rc_pwm[:RC_CHANNELS], 255)
        if mid == mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW:
            thr = int(1000 + 1000 * v.throttle)
            return self.mav.servo_output_raw_encode(us & 0xFFFFFFFF, 0, 1500, 1500, thr, 1500, 0, 0, 0, 0)
        if mid == mav.MAVLINK_MSG_ID_ATTITUDE_TARGET:
            sp = v.setpoint
            if sp is None or not v.flying_setpoint:
                return None
            return self.mav.attitude_target_encode(ms, 7, list(sp.q), 0.0, 0.0, 0.0, sp.throttle)
        return None

    def _inject_nan(self, msg) -> None:
        if self.cfg.faults.nan_pct <= 0 or self.rng.uniform(0, 100) >= self.cfg.faults.nan_pct:
            return
        for name in msg.get_fieldnames():
            if isinstance(getattr(msg, name), float):
                setattr(msg, name, math.nan)
                return

    def _send_due(self) -> None:
        now = self.now()
        for mid, interval in self.intervals.items():
            if interval <= 0.0 or now < self.next_due[mid]:
                continue
            self.next_due[mid] = max(self.next_due[mid] + interval, now - interval)
            msg = self._telemetry(mid)
            if msg is None:
                continue
            if mid != mav.MAVLINK_MSG_ID_HEARTBEAT:
                self._inject_nan(msg)
            self.send(msg)

    # --- receiving ------------------------------------------------------------------------

    def _receive(self) -> None:
        now = self.now()
        for key, _ in self.selector.select(timeout=0):
            port: _Port = key.data
            while True:
                try:
                    if port.fd is not None:
                        data, addr = os.read(port.fd, 65536), "pty"
                        if not data:
                            break
                    else:
                        data, addr = port.sock.recvfrom(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break
                port.peer = addr
                if port.name == "companion" and self._lost():
                    port.stats.dropped_in += 1
                    continue
                delay = self._delay() if port.name == "companion" else 0.0
                self.seq += 1
                heapq.heappush(self.inbox, (now + delay, self.seq, port, data))
        while self.inbox and self.inbox[0][0] <= now:
            _, _, port, data = heapq.heappop(self.inbox)
            try:
                msgs = port.parser.parse_buffer(data) or []
            except Exception:      # robust parsing still raises on some corrupt frames
                port.stats.bad_data += 1
                continue
            for msg in msgs:
                if msg.get_type() == "BAD_DATA":
                    if self.signing_key is not None and "signature" in str(getattr(msg, "reason", "")):
                        port.stats.rejected_unsigned += 1
                    else:
                        port.stats.bad_data += 1
                    continue
                port.stats.received += 1
                self._route(port, msg)
                self._handle(port, msg)

    def _route(self, port: _Port, msg) -> None:
        """Forward between the links like an autopilot's router: everything the companion says reaches
        the ground station; what the ground station addresses to another component reaches the companion."""
        other = next((p for p in self.ports if p is not port and p.peer is not None), None)
        if other is None:
            return
        target = getattr(msg, "target_component", None)
        if port.name == "companion" or (target not in (None, mav.MAV_COMP_ID_AUTOPILOT1)):
            self._write(other, msg.get_msgbuf())

    def _ack(self, port: _Port, msg, command: int, result: int) -> None:
        self.send(self.mav.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()),
                  only=port)

    def _param_value(self, port: _Port | None, name: str) -> None:
        names = sorted(self.params)
        self.send(self.mav.param_value_encode(name.encode(), float(self.params[name]), mav.MAV_PARAM_TYPE_REAL32,
                                              len(names), names.index(name)), only=port)

    def _for_us(self, msg) -> bool:
        return (getattr(msg, "target_system", 0) in (0, self.cfg.link.system_id)
                and getattr(msg, "target_component", 0) in (0, mav.MAV_COMP_ID_AUTOPILOT1))

    def _handle(self, port: _Port, msg) -> None:
        kind = msg.get_type()
        v = self.vehicle
        if kind == "SET_ATTITUDE_TARGET":
            if self._for_us(msg) and v.accept_setpoint(msg.q, msg.thrust, msg.type_mask):
                port.stats.setpoints += 1
            return
        if kind == "COMMAND_LONG":
            if not self._for_us(msg):
                return
            self._command(port, msg)
        elif kind == "TIMESYNC" and msg.tc1 == 0:
            self.send(self.mav.timesync_encode(int(self.now() * 1e9), msg.ts1), only=port)
        elif kind == "PARAM_REQUEST_LIST" and self._for_us(msg):
            for name in sorted(self.params):
                self._param_value(port, name)
        elif kind == "PARAM_REQUEST_READ" and self._for_us(msg):
            names = sorted(self.params)
            name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else msg.param_id.decode().rstrip("\x00")
            if msg.param_index >= 0 and msg.param_index < len(names):
                name = names[msg.param_index]
            if name in self.params:
                self._param_value(port, name)
        elif kind == "PARAM_SET" and self._for_us(msg):
            name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else msg.param_id.decode().rstrip("\x00")
            if name.startswith("SIM_RC") and name[6:].isdigit() and 1 <= int(name[6:]) <= RC_CHANNELS:
                self.params[name] = msg.param_value
                self.set_rc(int(name[6:]), int(msg.param_value))
            if name in self.params:
                if name in ("COM_OF_LOSS_T", "SIM_GUIDED_TO") and msg.param_value > 0:
                    v.timeout_s = float(msg.param_value)
                self.params[name] = msg.param_value
                self._param_value(None, name)
        elif kind == "MISSION_REQUEST_LIST":
            self.send(self.mav.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(), 0,
                                                    getattr(msg, "mission_type", 0)), only=port)

    def _command(self, port: _Port, msg) -> None:
        c = msg.command
        v = self.vehicle
        ok, denied, unsupported = mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_DENIED, mav.MAV_RESULT_UNSUPPORTED
        if c == mav.MAV_CMD_DO_SET_MODE:
            name = self.flavour.mode_name(int(msg.param2) if self.flavour.name == "ardupilot"
                                          else (int(msg.param2) << 16) | (int(msg.param3) << 24))
            self._ack(port, msg, c, ok if v.set_mode(name) else denied)
        elif c == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            v.set_armed(msg.param1 > 0.5)
            self._ack(port, msg, c, ok)
        elif c == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid, interval_us = int(msg.param1), msg.param2
            if mid not in self.intervals and mid not in (mav.MAVLINK_MSG_ID_ATTITUDE_TARGET,):
                self._ack(port, msg, c, unsupported)
                return
            interval = 0.0 if interval_us < 0 else (self._default_intervals().get(mid, 0.1)
                                                    if interval_us == 0 else interval_us / 1e6)
            if interval > 0.0:
                interval = max(interval, 1.0 / self.cfg.rates.max_hz)     # the autopilot's own rate cap
            self.intervals[mid] = interval
            self.next_due.setdefault(mid, 0.0)
            self._ack(port, msg, c, ok)
        elif c == mav.MAV_CMD_REQUEST_MESSAGE:
            mid = int(msg.param1)
            if mid == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
                self._ack(port, msg, c, ok)
                caps = 8192 | 64 | 2 | 4 | 8
                major, minor = (1, 15) if self.flavour.name == "px4" else (4, 5)    # what the SITL pretends to run
                self.send(self.mav.autopilot_version_encode(caps, (major << 24) | (minor << 16), 0, 0, 0, [0] * 8, [0] * 8,
                                                            [0] * 8, 0, 0, 0), only=port)
            elif mid in self.intervals:
                self._ack(port, msg, c, ok)
                tm = self._telemetry(mid)
                if tm is not None:
                    self.send(tm, only=port)
            else:
                self._ack(port, msg, c, unsupported)
        else:
            self._ack(port, msg, c, unsupported)

    # --- running --------------------------------------------------------------------------

    def _log_truth(self) -> None:
        v = self.vehicle
        s, o = v.plant.state, v.outputs
        f = lambda a: float(a[0])
        pos = [f(s.x), f(s.y), f(s.z)]
        self.truth_log.log("/truth/state", {
            "position_ned_m": pos, "velocity_ned_mps": [f(s.vx), f(s.vy), f(s.vz)], "roll_rad": f(s.roll),
            "pitch_rad": f(s.pitch), "yaw_rad": f(s.yaw), "thrust_n": f(s.thrust_n), "aoa_rad": f(o.aoa_rad),
            "airspeed_mps": f(o.airspeed_mps), "mode": v.mode, "throttle": v.throttle})
        self.truth_log.pose(pos, quat_from_zxy(f(s.roll), f(s.pitch), f(s.yaw), xp=SCALAR), topic="/truth/pose")

    def set_rc(self, channel: int, pwm: int) -> None:
        """The pilot moves a switch: RC channel ``channel`` (1-based) to ``pwm`` microseconds."""
        self.vehicle.rc_pwm[channel - 1] = int(pwm)

    def serve(self, duration_s: float | None = None) -> None:
        """Run in this thread until ``stop()`` or ``duration_s`` of simulated time."""
        dt = self.vehicle.dt
        start = time.monotonic()
        step = 0
        events_seen = 0
        while not self.stop_event.is_set():
            if duration_s is not None and self.vehicle.t >= duration_s:
                break
            self._receive()
            behind = int((time.monotonic() - start) / dt) - step
            for _ in range(min(max(behind, 1), MAX_CATCH_UP_STEPS)):
                self.vehicle.step()
                step += 1
                if self.truth_log is not None and step % self.truth_every == 0:
                    self._log_truth()
            if behind > MAX_CATCH_UP_STEPS:
                step += behind - MAX_CATCH_UP_STEPS     # cannot keep up: let simulated time slip
            while events_seen < len(self.vehicle.events):
                e = self.vehicle.events[events_seen]
                self.log(f"[{e.t_s:7.2f} s] {e.text}")
                events_seen += 1
            self._send_due()
            self._flush()
            wait = start + step * dt - time.monotonic()
            if wait > 0:
                self.stop_event.wait(wait) if wait > 0.002 else time.sleep(wait)

    def start(self) -> "SitlServer":
        self.thread = threading.Thread(target=self.serve, name="saos-sitl", daemon=True)
        self.thread.start()
        return self

    def stop(self) -> None:
        self.stop_event.set()
        if self.thread is not None:
            self.thread.join(timeout=2.0)
        self._close_ports()

    def _close_ports(self) -> None:
        for p in self.ports:
            self.selector.unregister(p.sock if p.sock is not None else p.fd)
            if p.sock is not None:
                p.sock.close()
            else:
                os.close(p.fd)
                os.close(p.slave_fd)
        self.ports = []

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
