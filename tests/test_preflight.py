"""`saos preflight` against the SITL: passes for both flavours, fails (and says which) on a missing stream
or a rate too low, over UDP and over a pseudo-terminal serial port."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from saos_companion.runtime.commands import free_udp_port
from saos_companion.runtime.companion import Companion
from saos_companion.runtime.config import load_companion_config
from saos_companion.runtime.preflight import FAIL, PASS, Preflight, interactive_frame_check
from saos_companion.runtime.supervisor import State
from sitl.autopilot.config import load_sitl_config
from sitl.autopilot.server import SitlServer

SAOS = [sys.executable, "-m", "saos_companion.cli"]
SAOS_WITHOUT_SITL = [sys.executable, str(Path(__file__).with_name("without_sitl.py"))]   # (an import of sitl fails)


def _sitl(**over):
    port = free_udp_port()
    cfg = load_sitl_config("default", {"link.companion_port": port, "link.companion_local_port": 0, "link.gcs_port": 0,
                                       **over})
    return SitlServer(cfg).start(), f"udpin:127.0.0.1:{port}"


def _preflight(connection, seconds=3.0, frame_check=None):
    """(3 s: in 2 s a 1 Hz heartbeat delayed by one of this machine's stalls can count once: 0.49 Hz < 0.5)"""
    pre = Preflight(load_companion_config("default", {"link.connection": connection}), say=lambda s: None)
    try:
        return {c.name: c for c in pre.run(seconds, frame_check)}, pre
    finally:
        pre.link.close()


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_preflight_passes_against_the_sitl(flavour):
    sitl, conn = _sitl(flavour=flavour)
    try:
        checks, _ = _preflight(conn)
    finally:
        sitl.stop()
    assert not [c for c in checks.values() if c.status == FAIL], checks
    assert checks["autopilot"].measured.startswith(flavour)
    for group in ("pose", "attitude", "imu", "airspeed", "aoa", "mode", "rc"):
        assert checks[group].status == PASS
    params = [n for n in checks if n.startswith("param ")]
    assert len(params) >= 3 and all(checks[n].status == PASS for n in params)


def test_preflight_fails_without_aoa_and_says_so(capsys):
    port = free_udp_port()
    sitl = subprocess.Popen(SAOS + ["sitl", "--port", str(port), "--local-port", "0", "--gcs-port", "0", "--quiet", "--duration", "30",
                                    "--aoa-dropout", "0:1000"])
    try:
        time.sleep(2.0)
        done = subprocess.run(SAOS_WITHOUT_SITL + ["preflight", "--connect", f"udpin:127.0.0.1:{port}", "--seconds",
                                                   "2", "--no-interactive"], capture_output=True, text=True,
                              timeout=60)
    finally:
        sitl.terminate()
        sitl.wait(timeout=5)
    assert done.returncode == 1
    row = next(line for line in done.stdout.splitlines() if line.startswith("│ aoa"))
    assert "FAIL" in row and "no messages" in row and "NAMED_VALUE_FLOAT" in row
    assert "not ready: aoa" in done.stdout


def test_preflight_fails_when_the_autopilot_caps_the_rates():
    sitl, conn = _sitl(flavour="ardupilot", **{"rates.max_hz": 40.0})
    try:
        checks, _ = _preflight(conn)
    finally:
        sitl.stop()
    for group in ("pose", "attitude", "imu"):
        hz = float(checks[group].measured.split(" Hz")[0].split()[-1])
        assert checks[group].status == FAIL and 36.0 <= hz <= 40.5      # capped at 40 Hz (a stall costs a few)
    assert "SCHED_LOOP_RATE" in checks["attitude"].fix
    assert checks["param SCHED_LOOP_RATE"].status != PASS


def test_mocap_frame_check_follows_the_aircraft_and_catches_a_swapped_frame():
    sitl, conn = _sitl()
    moves = []

    def carry(axis):
        def ask(prompt):      # the "user" carries the aircraft: teleport it 0.5 m and hold it there
            s = sitl.vehicle.plant.state
            target = {"NORTH": 0, "EAST": 1}[prompt.split()[6]]
            moved = axis[target]
            getattr(s, "xyz"[moved])[:] += 0.5
            moves.append(moved)
            for v in (s.vx, s.vy, s.vz):
                v[:] = 0.0
            return ""
        return ask

    try:
        checks, pre = _preflight(conn, 1.0, lambda p: interactive_frame_check(p, carry((0, 1))))
        swapped, _ = _preflight(conn, 1.0, lambda p: interactive_frame_check(p, carry((1, 0))))
    finally:
        sitl.stop()
    assert checks["mocap frame north"].status == PASS and checks["mocap frame east"].status == PASS
    assert swapped["mocap frame north"].status == FAIL


def test_serial_path_over_a_pseudo_terminal():
    """The SITL on a pty, the companion through /dev/pts/N,921600 exactly as through /dev/ttyAMA0,921600."""
    sitl = SitlServer(load_sitl_config("default", {"link.companion_transport": "pty", "link.gcs_port": 0})).start()
    try:
        serial = f"{sitl.serial_path},921600"
        checks, _ = _preflight(serial)
        assert not [c for c in checks.values() if c.status == FAIL], checks
        assert checks["bandwidth"].status == PASS and "921600 baud" in checks["bandwidth"].measured
        comp = Companion(load_companion_config("default", {"link.connection": serial, "engage.mode": "request",
                                                           "safety.telemetry_timeout_s": 0.25,
                                                           "safety.pose_timeout_s": 0.25}))
        comp.request_engage()
        t = threading.Thread(target=comp.run, kwargs={"duration_s": 7.0}, daemon=True)
        t.start()
        t.join(timeout=15)
        comp.close()
        assert comp.supervisor.state == State.ENGAGED and sitl.vehicle.setpoints_accepted > 300
        st = comp.link.stats
        assert st.bytes_received > 50_000 and st.bytes_sent > 10_000 and st.sequence_gaps == 0
    finally:
        sitl.stop()


def test_bandwidth_check_warns_when_streams_do_not_fit():
    sitl = SitlServer(load_sitl_config("default", {"link.companion_transport": "pty", "link.gcs_port": 0})).start()
    try:
        checks, _ = _preflight(f"{sitl.serial_path},57600")      # the link says 57600: 5.8 kB/s
    finally:
        sitl.stop()
    bw = checks["bandwidth"]
    assert bw.status != PASS and "57600 baud" in bw.measured and "raise the baud rate" in bw.fix
