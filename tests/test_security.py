"""Security of the link: MAVLink 2 signing end to end (companion and SITL), unsigned traffic rejected
and counted, commands only from configured ground stations, and no socket beyond what the config
names. Real UDP sockets on loopback."""

from __future__ import annotations

import os
import socket
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from saos_companion.cli import main  # noqa: E402
from saos_companion.params import ConfigError  # noqa: E402
from saos_companion.runtime.config import load_companion_config  # noqa: E402
from saos_companion.runtime.link import MavLink  # noqa: E402
from saos_companion.runtime.signing import load_signing_key, signing_timestamp  # noqa: E402
from saos_companion.runtime.supervisor import State  # noqa: E402

from test_runtime import Flight, engaged  # noqa: E402

KEY = bytes(range(32))


def _key_file(tmp_path, content: bytes = KEY.hex().encode(), mode: int = 0o600):
    p = tmp_path / "signing.key"
    p.write_bytes(content)
    p.chmod(mode)
    return p


# --- the key file ---------------------------------------------------------------------------

def test_key_file_formats_and_permissions(tmp_path):
    assert load_signing_key(_key_file(tmp_path), "k") == KEY                       # 64 hex characters
    assert load_signing_key(_key_file(tmp_path, KEY.hex().encode() + b"\n"), "k") == KEY
    assert load_signing_key(_key_file(tmp_path, KEY), "k") == KEY                  # 32 raw bytes
    for content, mode, phrase in ((KEY.hex().encode(), 0o644, "readable by others"),
                                  (KEY.hex().encode(), 0o640, "readable by others"),
                                  (b"short", 0o600, "64 hexadecimal characters or exactly 32 bytes")):
        with pytest.raises(ConfigError) as exc:
            load_signing_key(_key_file(tmp_path, content, mode), "link.signing_key_file")
        (line,) = exc.value.messages
        assert line.startswith("link.signing_key_file: ") and phrase in line
    with pytest.raises(ConfigError, match="cannot read"):
        load_signing_key(tmp_path / "missing.key", "k")
    with pytest.raises(ConfigError, match="not a regular file"):
        load_signing_key(tmp_path, "k")


def test_saos_run_refuses_a_key_others_can_read_in_one_line(tmp_path, capsys):
    key = _key_file(tmp_path, mode=0o644)
    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"link:\n  connection: udpout:127.0.0.1:9\n  signing_key_file: {key}\n")
    assert main(["run", "--config", str(cfg), "--no-log", "--duration", "0.1", "--no-view"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "link.signing_key_file" in err[0] and "chmod 600" in err[0]


def test_bad_gcs_system_ids_are_one_line_naming_the_key(tmp_path):
    with pytest.raises(ConfigError) as exc:
        load_companion_config("default", {"link.gcs_system_ids": "255, abc"})
    assert len(exc.value.messages) == 1 and "link.gcs_system_ids" in exc.value.messages[0]


# --- a fake autopilot: a UDP socket the companion's link talks to ---------------------------------

class FakeAutopilot:
    def __init__(self, key: bytes | None = None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(2.0)
        self.port = self.sock.getsockname()[1]
        self.enc = self._encoder(1, 1, key)
        self.peer = None

    @staticmethod
    def _encoder(system: int, component: int, key: bytes | None):
        m = mav.MAVLink(None, srcSystem=system, srcComponent=component)
        if key is not None:
            m.signing.secret_key = key
            m.signing.sign_outgoing = True
            m.signing.timestamp = signing_timestamp(time.time())
        return m

    def hello(self, link: MavLink) -> None:
        """The link sends first (udpout); remember where it is."""
        link.heartbeat()
        _, self.peer = self.sock.recvfrom(4096)

    def send(self, msg, enc=None) -> None:
        self.sock.sendto(msg.pack(enc or self.enc), self.peer)


def _link(port: int, **over) -> MavLink:
    return MavLink(load_companion_config("default", {"link.connection": f"udpout:127.0.0.1:{port}", **over}).link)


def _drain(link: MavLink, seconds: float = 0.3):
    got, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        got += link.drain()
        time.sleep(0.01)
    return got


def test_with_signing_unsigned_and_wrongly_signed_messages_are_rejected_and_counted(tmp_path):
    ap = FakeAutopilot(key=KEY)
    link = _link(ap.port, **{"link.signing_key_file": str(_key_file(tmp_path))})
    try:
        ap.hello(link)
        heartbeat = ap.enc.heartbeat_encode(mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_PX4, 0, 0, 0)
        ap.send(heartbeat)                                               # signed: accepted
        unsigned = FakeAutopilot._encoder(1, 1, None)
        wrong = FakeAutopilot._encoder(1, 1, bytes(32))
        setpoint = mav.MAVLink_set_attitude_target_message(0, 1, 191, 7, [1, 0, 0, 0], 0, 0, 0, 0.5)
        command = mav.MAVLink_command_long_message(1, 191, 31010, 0, 5, 0, 0, 0, 0, 0, 0)   # MAV_CMD_USER_1
        for enc in (unsigned, wrong):
            for msg in (heartbeat, setpoint, command):
                ap.send(msg, enc)
        got = _drain(link)
        assert [r.msg.get_type() for r in got] == ["HEARTBEAT"]
        assert link.stats.rejected_unsigned == 6 and link.stats.bad_data == 0
        # what the link sends is signed with our key: a verifier with the key accepts it, one without refuses
        link.heartbeat()
        data, _ = ap.sock.recvfrom(4096)
        ok = mav.MAVLink(None)
        ok.signing.secret_key = KEY
        ok.signing.allow_unsigned_callback = lambda *_: False
        assert ok.parse_buffer(data)[0].get_type() == "HEARTBEAT" and ok.signing.goodsig_count == 1
        strict = mav.MAVLink(None)
        strict.signing.secret_key = bytes(32)
        strict.robust_parsing = True
        assert strict.parse_buffer(data)[0].get_type() == "BAD_DATA"
    finally:
        link.close()


def test_commands_are_accepted_only_from_configured_ground_stations():
    ap = FakeAutopilot()
    link = _link(ap.port, **{"link.gcs_system_ids": "255, 250"})
    try:
        ap.hello(link)
        for system in (255, 42, 250, 1):
            enc = FakeAutopilot._encoder(system, 190 if system != 1 else 100, None)
            ap.send(mav.MAVLink_command_long_message(1, 191, 31010, 0, 5, 0, 0, 0, 0, 0, 0), enc)
        got = _drain(link)
        assert sorted(r.msg.get_srcSystem() for r in got) == [250, 255]
        assert link.stats.rejected_commands == 2                         # system 42, and system 1's camera
    finally:
        link.close()


def test_the_link_listens_only_to_the_autopilot_it_names():
    ap = FakeAutopilot()
    link = _link(ap.port)
    try:
        ap.hello(link)
        sock = link.conn.port
        assert sock.getsockname()[0] == "127.0.0.1" and sock.getpeername() == ("127.0.0.1", ap.port)
        stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        stranger.bind(("127.0.0.1", 0))
        enc = FakeAutopilot._encoder(1, 1, None)                         # even spoofing the autopilot's ids
        stranger.sendto(enc.heartbeat_encode(1, 12, 0, 0, 0).pack(enc), sock.getsockname())
        ap.send(ap.enc.heartbeat_encode(1, 12, 0, 0, 0))
        got = _drain(link)
        assert len(got) == 1 and link.stats.received == 1                # the stranger's datagram never arrives
        stranger.close()
    finally:
        link.close()


def test_a_listening_link_answers_only_the_autopilot():
    """udpin (where PX4 SITL's offboard link sends): a stranger's datagrams are read and counted, but what
    the companion sends goes to the address the autopilot's messages come from, and nowhere before that."""
    from saos_companion.runtime.commands import free_udp_port
    port = free_udp_port()
    link = MavLink(load_companion_config("default", {"link.connection": f"udpin:127.0.0.1:{port}"}).link)
    ap, stranger = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    try:
        for s in (ap, stranger):
            s.bind(("127.0.0.1", 0))
            s.settimeout(0.3)
        enc42 = FakeAutopilot._encoder(42, 1, None)
        stranger.sendto(enc42.heartbeat_encode(1, 12, 0, 0, 0).pack(enc42), ("127.0.0.1", port))
        assert _drain(link) == [] and link.stats.foreign == 1
        link.heartbeat()
        with pytest.raises(socket.timeout):
            stranger.recvfrom(4096)                                      # not answered
        enc = FakeAutopilot._encoder(1, 1, None)
        ap.sendto(enc.heartbeat_encode(1, 12, 0, 0, 0).pack(enc), ("127.0.0.1", port))
        stranger.sendto(b"\xfd garbage", ("127.0.0.1", port))
        stranger.sendto(enc42.heartbeat_encode(1, 12, 0, 0, 0).pack(enc42), ("127.0.0.1", port))
        got = _drain(link)
        assert [r.msg.get_srcSystem() for r in got] == [1] and link.stats.foreign == 2
        assert link.setpoint([1.0, 0.0, 0.0, 0.0], 0.2)
        data, _ = ap.recvfrom(4096)
        assert mav.MAVLink(None).parse_buffer(data)[0].get_type() == "SET_ATTITUDE_TARGET"
        with pytest.raises(socket.timeout):
            stranger.recvfrom(4096)
    finally:
        link.close()
        ap.close()
        stranger.close()


# --- end to end: signed companion against the signed SITL ----------------------------------------

def test_signed_companion_flies_the_signed_sitl_and_unsigned_commands_bounce(tmp_path):
    key = str(_key_file(tmp_path))
    f = Flight("px4", sitl={"link.signing_key_file": key}, companion={"link.signing_key_file": key}, gcs=True)
    try:
        assert f.wait_for(lambda: engaged(f), 8.0), [e.text for e in f.comp.events]
        time.sleep(2.0)
        assert engaged(f) and f.error_m() < 0.15
        accepted = f.sitl.vehicle.setpoints_accepted
        assert accepted > 100
        assert f.comp.link.stats.rejected_unsigned == 0 and f.sitl.ports[0].stats.rejected_unsigned == 0
        assert all(p.sock.getsockname()[0] == "127.0.0.1" for p in f.sitl.ports)    # the SITL: loopback only
        # an unsigned ground station: its mode change and setpoints are refused by the autopilot
        gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        enc = FakeAutopilot._encoder(255, 190, None)
        for _ in range(5):
            gcs.sendto(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 4, 3, 0, 0, 0, 0)
                       .pack(enc), f.sitl.local_address("gcs"))
            gcs.sendto(mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 1.0).pack(enc),
                       f.sitl.local_address("gcs"))
        assert f.wait_for(lambda: f.sitl.ports[1].stats.rejected_unsigned == 10, 2.0)
        assert f.sitl.vehicle.mode == f.sitl.flavour.accepting_mode and engaged(f)
        assert f.comp.supervisor.state == State.ENGAGED
        gcs.close()
    finally:
        f.close()
