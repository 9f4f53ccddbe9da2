"""Clients nobody here wrote, with their own defaults: MAVProxy (from PyPI) listening where it listens when
given nothing else sees `saos sitl`, decodes its mode and changes it, in both flavours; the flavours' mode
numbers against pymavlink's own tables (``mavutil``), not against our copy."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from saos_companion.runtime.commands import free_udp_port  # noqa: E402
from saos_companion.runtime.config import load_companion_config  # noqa: E402
from saos_companion.runtime.flavours import ARDUPLANE, PX4  # noqa: E402
from sitl.autopilot.config import load_sitl_config  # noqa: E402
from sitl.autopilot.server import SitlServer  # noqa: E402

# PX4's Hold is its AUTO_LOITER sub-mode, which pymavlink names LOITER (PX4 src/modules/commander/px4_custom_mode.h)
PYMAVLINK_PX4_NAME = {"HOLD": "LOITER"}
# what MAVProxy listens on when it finds no serial port and is given no --master (mavproxy.py: wifi_device)
MAVPROXY_DEFAULT_MASTER = "0.0.0.0:14550"


def test_px4_mode_numbers_are_pymavlinks():
    for name, number in PX4.modes.items():
        theirs = PYMAVLINK_PX4_NAME.get(name, name)
        _, main, sub = mavutil.px4_map[theirs]
        assert number == (main << 16) | (sub << 24), name
        assert mavutil.interpret_px4_mode(0, number) == theirs


def test_arduplane_mode_numbers_are_pymavlinks():
    theirs = mavutil.mode_mapping_byname(mav.MAV_TYPE_FIXED_WING)
    assert {name: theirs[name] for name in ARDUPLANE.modes} == ARDUPLANE.modes


def test_the_default_ports_are_px4_sitls():
    """The vehicle sends to the ground-station port (14550) and to the offboard port (14540), where the
    companion listens by default; PX4 SITL's own ends are 18570 and 14580."""
    link = load_sitl_config("default").link
    assert (link.gcs_port, link.gcs_local_port, link.companion_port, link.companion_local_port) == \
        (14550, 18570, 14540, 14580)
    assert load_companion_config("default").link.connection == "udpin:127.0.0.1:14540"


class MavProxy:
    """MAVProxy in its interactive shell, driven through stdin, its output collected."""

    def __init__(self, cwd):
        self.proc = subprocess.Popen([sys.executable, "-m", "MAVProxy.mavproxy", f"--master={MAVPROXY_DEFAULT_MASTER}",
                                      "--no-state"], cwd=cwd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        self.out: list[str] = []
        threading.Thread(target=lambda: self.out.extend(iter(self.proc.stdout.readline, "")), daemon=True).start()

    def text(self) -> str:
        return "".join(self.out)

    def wait_for(self, what: str, timeout: float, after: int = 0) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if what in self.text()[after:]:
                return True
            time.sleep(0.05)
        return False

    def command(self, line: str) -> int:
        mark = len(self.text())
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        return mark

    def close(self) -> None:
        self.proc.kill()          # its shell has no exit command and takes seconds over SIGTERM; it saved nothing
        self.proc.wait(timeout=5.0)


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_mavproxy_with_its_default_listening_port_sees_the_vehicle_and_its_mode(flavour, tmp_path):
    if not _port_free(14550):
        pytest.fail("UDP 14550 is taken on this machine (a ground station running?): this test needs the port "
                    "MAVProxy listens on by default")
    # the bundled SITL file as it is, except its own ends on free ports and the offboard stream to a free port
    sitl = SitlServer(load_sitl_config("default", {"flavour": flavour, "link.companion_port": free_udp_port(),
                                                   "link.companion_local_port": 0, "link.gcs_local_port": 0})).start()
    proxy = MavProxy(tmp_path)
    try:
        hold = PYMAVLINK_PX4_NAME.get(sitl.vehicle.mode, sitl.vehicle.mode) if flavour == "px4" else sitl.vehicle.mode
        assert proxy.wait_for("Detected vehicle 1:1", 20.0), proxy.text()
        assert proxy.wait_for(f"Mode {hold}", 5.0), proxy.text()
        if flavour == "ardupilot":
            mark = proxy.command("mode FBWA")                 # by name, through MAVProxy's own table
            target = "FBWA"
        else:   # MAVProxy's mode-by-name passes PX4's tuple on unpacked; DO_SET_MODE from pymavlink's table instead
            _, main, sub = mavutil.px4_map["POSCTL"]
            mark = proxy.command(f"long DO_SET_MODE {mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED} {main} {sub}")
            target = "POSCTL"
        assert proxy.wait_for(f"Mode {target}", 5.0, after=mark), proxy.text()
        assert sitl.vehicle.mode == target
        # the vehicle answers MAVProxy where it spoke from (its listening socket), on the ground-station link
        gcs = next(p for p in sitl.ports if p.name == "gcs")
        assert gcs.peer[1] == 14550 and gcs.stats.received > 0
    finally:
        proxy.close()
        sitl.stop()
