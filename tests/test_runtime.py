"""The companion against the simulated autopilot over real UDP sockets on loopback, both flavours."""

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


@pytest.mark.parametrize("flavour, plant_model", [("px4", "point_mass"), ("ardupilot", "point_mass"),
                                                  ("px4", "sixdof"), ("ardupilot", "sixdof")])
def test_companion_engages_and_holds_the_reference(flights, flavour, plant_model):
    f = flights(flavour, sitl={"plant_model": plant_model})
    assert f.wait_for(lambda: engaged(f), 6.0), f.comp.events
    assert f.sitl.vehicle.mode == f.sitl.flavour.accepting_mode and f.sitl.vehicle.flying_setpoint
    if plant_model == "sixdof":     # the rigid body flown by the flavour's own yaw logic
        assert f.sitl.vehicle.plant.autopilot.p.yaw_mode == ("coordinated" if flavour == "px4" else "rudder_mix")
    time.sleep(6.0)
    # the 6-DOF's PX4-like pitch loop lags the command by ~0.1 deg, and at zero throttle that drifts it
    # along the arc by a few cm/s (docs/fidelity.md): here the test is that the MAVLink path flies it
    assert engaged(f) and f.error_m() < (0.1 if plant_model == "point_mass" else 0.3)
    assert f.sitl.vehicle.setpoints_accepted > 400
    assert f.comp.link.stats.bad_data == 0 and not f.comp.telemetry.rejected
    assert f.comp.link.stats.sequence_gaps == 0                      # loopback loses nothing


@pytest.mark.parametrize("flavour, timeout_s", [("px4", 1.0), ("ardupilot", 3.0)])
def test_when_setpoints_stop_the_autopilot_failsafe_takes_over(flights, flavour, timeout_s):
    f = flights(flavour)
    assert f.wait_for(lambda: f.sitl.vehicle.flying_setpoint, 6.0)
    f.stop_companion()                               # the companion dies: no more setpoints
    t_stop = f.sitl.vehicle.t
    assert f.wait_for(lambda: not f.sitl.vehicle.flying_setpoint, timeout_s + 1.0)
    took_over = f.sitl.vehicle.t - t_stop
    assert timeout_s - 0.1 <= took_over <= timeout_s + 0.3
    expected_mode = "HOLD" if flavour == "px4" else "GUIDED"      # ArduPlane stays in GUIDED, axes revert
    assert f.sitl.vehicle.mode == expected_mode
    time.sleep(2.0)                                  # the autopilot's own hold keeps it flying
    assert f.error_m() < 0.4


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_holds_with_packet_loss_and_jitter(flights, flavour):
    f = flights(flavour, sitl={"faults.loss_pct": 20.0, "faults.jitter_ms": 30.0})
    # a lossy link can swallow the first heartbeat, mode requests and the heartbeat that reports the mode
    assert f.wait_for(lambda: engaged(f), 15.0), (f.sitl.flavour.name, f.port, f.comp.flavour and f.comp.flavour.name,
                                                 f.sitl.vehicle.mode, [e.text for e in f.comp.events], f.threads_at_start)
    time.sleep(8.0)
    assert engaged(f), [f"{e.t_s:.2f} {e.text}" for e in f.comp.events]
    assert f.error_m() < 0.15
    assert not [e for e in f.comp.events if "FAILSAFE" in e.text]
    dropped = f.sitl.ports[0].stats.dropped_out
    assert dropped > 100
    assert 0.5 * dropped < f.comp.link.stats.sequence_gaps < 2.0 * dropped + 50   # the gaps are the losses


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_pose_loss_stops_setpoints_within_two_periods_of_the_timeout(flights, flavour):
    f = flights(flavour, sitl={"faults.pose_dropout_s": [5.0, 3.0]})
    assert f.wait_for(lambda: engaged(f), 5.0)
    assert f.wait_for(lambda: f.comp.supervisor.state == State.FAILSAFE, 6.0), f.comp.events
    time.sleep(0.3)
    comp = f.comp
    last_pose = comp.telemetry.pose.t_ns
    sent = np.array(comp.stats.sent_ns)
    after = sent[sent > last_pose]
    limit = comp.cfg.safety.pose_timeout_s * 1e9 + 2 * comp.period_ns
    assert after.size > 0 and (after.max() - last_pose) <= limit
    assert "pose stale" in comp.supervisor.reason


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


def test_preset_switch_by_rc_mavlink_command_parameter_and_keyboard(flights):
    f = flights("px4", gcs=True, companion={"switch.rc_reference_channel": 7})
    assert f.wait_for(lambda: engaged(f), 6.0)
    comp = f.comp
    comp.set_preset("BASE", "test")
    f.sitl.set_rc(6, 1500)
    time.sleep(0.5)
    f.sitl.set_rc(6, 1900)                                          # the pilot flips the switch up
    assert f.wait_for(lambda: comp.preset == "SAOS", 2.0)
    f.sitl.set_rc(6, 1100)
    assert f.wait_for(lambda: comp.preset == "BASE", 2.0)
    gcs = _gcs(f)
    time.sleep(0.3)
    gcs.mav.command_long_send(1, 191, mav.MAV_CMD_USER_1, 0, 3, 0, 0, 0, 0, 0, 0)   # index 3 = AOS-E
    ack = _await(gcs, "COMMAND_ACK", cond=lambda m: m.command == mav.MAV_CMD_USER_1)
    assert ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED and comp.preset == "AOS-E"
    gcs.mav.param_set_send(1, 191, b"SAOS_PRESET", 5.0, mav.MAV_PARAM_TYPE_REAL32)
    pv = _await(gcs, "PARAM_VALUE", cond=lambda m: m.param_id == "SAOS_PRESET")
    assert pv is not None and pv.param_value == 5.0 and comp.preset == "AOS-E-SW"
    handle_key(comp, "2")
    assert comp.preset == "AOS-A"
    sources = [e.source for e in comp.events if "preset" in e.text]
    assert {"rc6", "mavlink", "mavlink-param", "keyboard"} <= set(sources)
    # the reference moves by the same routes: ground-station command, parameter, RC switch, keyboard
    gcs.mav.command_long_send(1, 191, mav.MAV_CMD_USER_2, 0, 1.2, math.nan, math.nan, 0, 0, 0, 0)
    assert _await(gcs, "COMMAND_ACK", cond=lambda m: m.command == mav.MAV_CMD_USER_2) is not None
    assert comp.ref.position_ned_m[0] == pytest.approx(1.2)
    gcs.mav.param_set_send(1, 191, b"SAOS_REF_Y", 0.1, mav.MAV_PARAM_TYPE_REAL32)
    assert _await(gcs, "PARAM_VALUE", cond=lambda m: m.param_id == "SAOS_REF_Y") is not None
    assert comp.ref.position_ned_m[1] == pytest.approx(0.1)
    f.sitl.set_rc(7, 1500)
    time.sleep(0.5)
    f.sitl.set_rc(7, 1900)                                          # high band: 0.2 m up from the configured one
    assert f.wait_for(lambda: comp.ref.position_ned_m[2] == pytest.approx(comp.cfg.reference_ned_m[2] - 0.2), 2.0)
    handle_key(comp, "w")
    assert comp.ref.position_ned_m[0] == pytest.approx(comp.cfg.reference_ned_m[0] + 0.1)
    assert {"mavlink", "mavlink-param", "rc7", "keyboard"} <= {e.source for e in comp.events if "reference" in e.text}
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


def test_search_started_paused_and_reset_in_flight_and_its_moves_are_events(flights):
    """From a reference in too little updraft, the search (started by a ground-station command) moves the
    reference; keyboard pauses it, the RC switch restarts it, MAV_CMD_USER_3 -1 resets it."""
    f = flights("px4", gcs=True, companion={"switch.rc_search_channel": 8, "reference_ned_m": [-1.0, 0.0, -2.1]},
                sitl={"start_ned_m": [-1.0, 0.0, -2.1]})
    assert f.wait_for(lambda: engaged(f), 6.0)
    comp = f.comp
    gcs = _gcs(f)
    time.sleep(0.3)
    gcs.mav.command_long_send(1, 191, mav.MAV_CMD_USER_3, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = _await(gcs, "COMMAND_ACK", cond=lambda m: m.command == mav.MAV_CMD_USER_3)
    assert ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED
    assert f.wait_for(lambda: any(e.source == "search" for e in comp.events), 25.0), comp.events
    assert comp.ref.position_ned_m != (-1.0, 0.0, -2.1)
    handle_key(comp, "g")
    assert comp.search.names() == ["paused"]
    f.sitl.set_rc(8, 1100)
    time.sleep(0.4)
    f.sitl.set_rc(8, 1900)                       # switch up: start again
    assert f.wait_for(lambda: comp.search.names() == ["running"], 2.0)
    gcs.mav.command_long_send(1, 191, mav.MAV_CMD_USER_3, 0, -1, 0, 0, 0, 0, 0, 0)
    assert f.wait_for(lambda: comp.search.names() == ["idle"], 2.0)
    assert comp.ref.position_ned_m == pytest.approx((-1.0, 0.0, -2.1))
    assert {"mavlink", "keyboard", "rc8"} <= {e.source for e in comp.events if e.text.startswith("search")}
    gcs.close()


def test_saos_flies_through_an_aoa_dropout_on_the_pitch_model():
    """The AoA stream stops for 5 s mid-flight: not a failsafe; SAOS falls back to BASE's lift model
    and keeps the hover (regression: it rolled over within 1.5 s)."""
    f = Flight("px4", sitl={"faults.aoa_dropout_s": [5.0, 5.0]}, companion={"preset": "SAOS"})
    try:
        assert f.wait_for(lambda: engaged(f), 5.0)
        worst = 0.0
        end = time.monotonic() + 9.0
        while time.monotonic() < end:
            worst = max(worst, f.error_m())
            time.sleep(0.05)
        assert engaged(f) and not [e for e in f.comp.events if "FAILSAFE" in e.text]
        assert worst < 0.15
        assert f.sitl.vehicle.t > 10.0                   # the dropout (5..10 s) was flown through
    finally:
        f.close()
