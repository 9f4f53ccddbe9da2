"""A scripted ground station listening where the SITL sends its ground-station stream (as QGroundControl
listens on UDP 14550): it selects modes as a pilot would and watches the vehicle's mode in its HEARTBEAT
(for tests and benchmarks that play the pilot)."""

from __future__ import annotations

import os
import socket
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from saos_companion.runtime.flavours import FLAVOURS  # noqa: E402

GCS_SYSTEM, GCS_COMPONENT = 255, 190


class ScriptedGcs:
    def __init__(self, port: int, flavour: str = "px4", host: str = "127.0.0.1", vehicle_system: int = 1):
        self.flavour = FLAVOURS[flavour]
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.settimeout(0.05)
        self.addr: tuple | None = None          # the vehicle's end, once it has been heard
        self.vehicle_system = vehicle_system
        self.enc = mav.MAVLink(None, srcSystem=GCS_SYSTEM, srcComponent=GCS_COMPONENT)
        self.parser = mav.MAVLink(None)
        self.parser.robust_parsing = True
        self.mode: str | None = None

    def send(self, msg) -> None:
        if self.addr is not None:              # nothing to answer before the vehicle has spoken
            self.sock.sendto(msg.pack(self.enc), self.addr)

    def select(self, name: str) -> None:
        """DO_SET_MODE as the pilot's mode switch or a ground station sends it."""
        c = self.flavour.modes[name]
        if self.flavour.name == "px4":
            p2, p3 = (c >> 16) & 0xFF, (c >> 24) & 0xFF
        else:
            p2, p3 = c, 0
        self.send(mav.MAVLink_command_long_message(self.vehicle_system, 1, mav.MAV_CMD_DO_SET_MODE, 0,
                                                   mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, p2, p3, 0, 0, 0, 0))

    def poll(self, seconds: float) -> None:
        """Read the mode from the vehicle's stream, answering with our HEARTBEAT as a ground station does."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.send(self.enc.heartbeat_encode(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE))
            try:
                data, addr = self.sock.recvfrom(65536)
            except (socket.timeout, ConnectionRefusedError):
                continue
            self.addr = addr
            for m in self.parser.parse_buffer(data) or []:
                if (m.get_type() == "HEARTBEAT" and m.get_srcSystem() == self.vehicle_system
                        and m.get_srcComponent() == 1):
                    self.mode = self.flavour.mode_name(m.custom_mode)

    def close(self) -> None:
        self.sock.close()
