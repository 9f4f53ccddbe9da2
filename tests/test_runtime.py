"""The companion against the simulated autopilot over real UDP sockets on loopback, both flavours: the link
itself (a real-time flight through it, a ground station routed through the autopilot, garbage on it).
Everything the core decides is tested on simulated time in test_core.py."""

from __future__ import annotations

import math
import os
import socket
import threading
import time

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from saos_companion.runtime.commands import free_udp_port  # noqa: E402
from saos_companion.runtime.companion import Companion  # noqa: E402
from saos_companion.runtime.config import load_companion_config  # noqa: E402
from saos_companion.runtime.supervisor import State  # noqa: E402
from saos_companion.runtime.view import handle_key  # noqa: E402
from sitl.autopilot.config import load_sitl_config  # noqa: E402
from sitl.autopilot.server import SitlServer  # noqa: E402


class Flight:
    """A SITL server thread and a companion loop thread on fresh loopback ports."""

    def __init__(self, flavour="px4", sitl=None, companion=None, gcs=False):
        self.port = free_udp_port()
        self.gcs_port = free_udp_port() if gcs else 0
        s_over = {"flavour": flavour, "link.companion_port": self.port, "link.gcs_port": self.gcs_port,
                  "link.companion_local_port": 0, "link.gcs_local_port": 0,
                  **(sitl or {})}
        self.sitl = SitlServer(load_sitl_config("default", s_over)).start()
        # SITL and companion share one test process (and its interpreter lock): the staleness timeouts
        # get room for that; the tests check behaviour, not the default timeout values
        c_over = {"link.connection": f"udpin:127.0.0.1:{self.port}", "engage.mode": "request",
                  "safety.telemetry_timeout_s": 0.25, "safety.pose_timeout_s": 0.25, **(companion or {})}
        self.comp = Companion(load_companion_config("default", c_over))
        import threading as _t
        self.threads_at_start = [t.name for t in _t.enumerate()]
        self.comp.request_engage()
        self.thread = threading.Thread(target=self.comp.run, daemon=True)
        self.thread.start()

    def wait_for(self, predicate, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            time.sleep(0.02)
        return False

    def error_m(self):
        s = self.sitl.vehicle.plant.state
        return math.dist((s.x[0], s.y[0], s.z[0]), self.comp.ref.position_ned_m)

    def stop_companion(self):
        self.comp.stop()
        self.thread.join(timeout=2)

    def close(self):
        self.stop_companion()
        self.comp.close()
        self.sitl.stop()
        assert not self.sitl.thread.is_alive() and not self.thread.is_alive()


@pytest.fixture
def flights():
    made = []

    def make(*args, **kw):
        f = Flight(*args, **kw)
        made.append(f)
        return f

    yield make
    for f in made:
        f.close()


def engaged(f):
    return f.comp.supervisor.state == State.ENGAGED


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_companion_engages_and_holds_the_reference_over_udp(flights, flavour):
    f = flights(flavour)
    assert f.wait_for(lambda: engaged(f), 6.0), f.comp.events
    assert f.sitl.vehicle.mode == f.sitl.flavour.accepting_mode and f.sitl.vehicle.flying_setpoint
    accepted = f.sitl.vehicle.setpoints_accepted
    time.sleep(3.0)
    assert engaged(f) and f.error_m() < 0.1
    assert f.sitl.vehicle.setpoints_accepted - accepted > 200
    assert f.comp.link.stats.bad_data == 0 and not f.comp.telemetry.rejected
    assert f.comp.link.stats.sequence_gaps == 0                      # loopback loses nothing


def _gcs(f):
    """A ground station as QGroundControl connects: listening where the vehicle sends, answering it."""
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{f.gcs_port}", source_system=255, source_component=190,
                                      dialect="ardupilotmega")
    assert conn.wait_heartbeat(timeout=3.0) is not None
    conn.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE)
    return conn


def _await(conn, kind, timeout=3.0, cond=lambda m: True):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = conn.recv_match(type=kind, blocking=True, timeout=0.1)
        if m is not None and cond(m):
            return m
    return None


def test_a_ground_station_on_its_own_port_reaches_the_companion_through_the_autopilot(flights):
    """pymavlink's own connection (mavutil) on the SITL's GCS port: commands and parameters are routed to
    component 191 and the replies come back to the sender (the decisions behind them: test_core.py)."""
    f = flights("px4", gcs=True)
    assert f.wait_for(lambda: engaged(f), 6.0)
    comp = f.comp
    gcs = _gcs(f)
    time.sleep(0.3)
    gcs.mav.command_long_send(1, 191, mav.MAV_CMD_USER_1, 0, 3, 0, 0, 0, 0, 0, 0)   # index 3 = AOS-E
    ack = _await(gcs, "COMMAND_ACK", cond=lambda m: m.command == mav.MAV_CMD_USER_1)
    assert ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED and comp.preset == "AOS-E"
    assert (ack.target_system, ack.target_component) == (255, 190)
    gcs.mav.param_set_send(1, 191, b"SAOS_PRESET", 5.0, mav.MAV_PARAM_TYPE_REAL32)
    pv = _await(gcs, "PARAM_VALUE", cond=lambda m: m.param_id == "SAOS_PRESET")
    assert pv is not None and pv.param_value == 5.0 and comp.preset == "AOS-E-SW"
    gcs.mav.command_long_send(1, 191, mav.MAV_CMD_USER_2, 0, 1.2, math.nan, math.nan, 0, 0, 0, 0)
    assert _await(gcs, "COMMAND_ACK", cond=lambda m: m.command == mav.MAV_CMD_USER_2) is not None
    assert comp.ref.position_ned_m[0] == pytest.approx(1.2)
    handle_key(comp, "2")                            # the keyboard, from this thread, while the loop runs
    assert f.wait_for(lambda: comp.preset == "AOS-A", 1.0)
    assert {"mavlink", "mavlink-param", "keyboard"} <= {e.source for e in comp.events if "preset" in e.text}
    gcs.close()


def test_garbage_on_the_link_and_nan_fields_do_not_crash_it(flights):
    f = flights("ardupilot", sitl={"faults.nan_pct": 3.0})
    assert f.wait_for(lambda: engaged(f), 6.0)
    rng = np.random.default_rng(0)
    local = f.comp.link.conn.port.getsockname()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for _ in range(300):
            s.sendto(rng.integers(0, 256, rng.integers(1, 300)).astype(np.uint8).tobytes(), local)
            s.sendto(bytes([0xFD]) + rng.integers(0, 256, 40).astype(np.uint8).tobytes(), f.sitl.address)
    time.sleep(3.0)
    assert f.thread.is_alive() and engaged(f), f.comp.events
    # the listening companion parses the stranger's garbage and counts it; its replies still go to the
    # autopilot alone (a udpout link never even reads it: tests/test_fuzz.py); the SITL's parser took its share
    assert f.comp.link.stats.bad_data > 0 and f.comp.link.conn.clients == {f.sitl.address}
    assert f.sitl.ports[0].stats.bad_data > 0
    assert sum(f.comp.telemetry.rejected.values()) > 10
    assert f.error_m() < 0.15
