"""The MAVLink link to the autopilot (pymavlink ``mavutil``; any connection string it accepts).

``MavLink`` talks through a real connection; ``MemoryLink`` (the same filtering, counting and
encoding, on lists in memory, stamped by an injected clock) stands in for it where a test drives the
companion on simulated time. Only messages from the configured autopilot system/component are passed
on as telemetry; commands and parameter requests addressed to *our* component are passed on only from
the configured ground-station system ids. With a signing key every message is signed and unsigned (or
wrongly signed) ones are dropped and counted.
Over ``udpin`` (listening where the autopilot sends, as PX4 SITL's offboard link expects) everything
we send goes to the address the autopilot's own messages last came from: a stranger's datagram is
parsed and counted, never answered, and cannot take the setpoint stream away.
Everything is stamped on arrival with the monotonic clock. Garbage on the link is counted, never
raised. Sending never blocks the loop (UDP), and a failing write is counted.
"""

from __future__ import annotations

import os
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable

os.environ.setdefault("MAVLINK20", "1")   # before pymavlink is imported: MAVLink 2 framing

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from .config import LinkConfig  # noqa: E402
from .core import Received  # noqa: E402
from .signing import load_signing_key, parse_system_ids, signing_timestamp  # noqa: E402

SETPOINT_TYPE_MASK = 7      # attitude + thrust, body rates ignored


class LinkError(Exception):
    """The connection cannot be opened (one line for the user)."""


@dataclass
class LinkStats:
    received: int = 0
    from_autopilot: int = 0
    foreign: int = 0            # other systems/components, ignored
    bad_data: int = 0
    sent_setpoints: int = 0
    send_errors: int = 0
    bytes_received: int = 0
    bytes_sent: int = 0
    sequence_gaps: int = 0      # messages the autopilot sent that never arrived (MAVLink sequence numbers)
    rejected_unsigned: int = 0  # signing on: messages without a valid signature, dropped
    rejected_commands: int = 0  # commands/parameter sets to us from a system that is not a configured GCS
    by_type: dict[str, int] = field(default_factory=dict)


class Link:
    """What both links share: which messages are passed on, the counters, and the messages we send."""

    def __init__(self, cfg: LinkConfig, encoder: Any, clock: Callable[[], int] = time.monotonic_ns):
        self.cfg = cfg
        self.mav = encoder
        self.clock = clock
        self.gcs_ids = parse_system_ids(cfg.gcs_system_ids, "link.gcs_system_ids")
        self.signing = False
        self.stats = LinkStats()
        self.t0_ns = clock()
        self.on_send = None            # called with every message sent (the flight log)
        self._seq_last: int | None = None
        self._seq_expected = self._seq_got = 0

    @property
    def fd(self) -> int | None:
        return None

    def boot_ms(self) -> int:
        return int((self.clock() - self.t0_ns) // 1_000_000) & 0xFFFFFFFF

    # --- receive --------------------------------------------------------------------------

    def _next_message(self):
        raise NotImplementedError

    def _arrival_ns(self) -> int:
        """When the message just read arrived: now (it is read as soon as it is readable)."""
        return self.clock()

    def _from_autopilot(self) -> None:
        """The message just read came from the autopilot."""

    def drain(self, limit: int = 1000) -> list[Received]:
        """Everything that has arrived, stamped now (call often: the stamp is the arrival time)."""
        out = []
        for _ in range(limit):
            try:
                msg = self._next_message()
            except Exception:      # a corrupt frame pymavlink cannot even report
                self.stats.bad_data += 1
                continue
            if msg is None:
                break
            rx = self._accept(msg, self._arrival_ns())
            if rx is not None:
                out.append(rx)
        return out

    def _accept(self, msg, t: int) -> Received | None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            if self.signing and "signature" in str(getattr(msg, "reason", "")):
                self.stats.rejected_unsigned += 1
            else:
                self.stats.bad_data += 1
            return None
        self.stats.received += 1
        self.stats.bytes_received += len(msg.get_msgbuf())
        self.stats.by_type[kind] = self.stats.by_type.get(kind, 0) + 1
        src_ok = msg.get_srcSystem() == self.cfg.autopilot_system and (
            self.cfg.autopilot_component == 0 or msg.get_srcComponent() == self.cfg.autopilot_component)
        to_us = (getattr(msg, "target_system", None) in (0, self.cfg.source_system)
                 and getattr(msg, "target_component", None) == self.cfg.source_component)
        if src_ok:
            self.stats.from_autopilot += 1
            self._from_autopilot()
            self._count_sequence(msg.get_seq())
        elif not to_us:
            self.stats.foreign += 1
            return None
        elif msg.get_srcSystem() not in self.gcs_ids:      # addressed to us, but not by a known GCS
            self.stats.rejected_commands += 1
            return None
        return Received(msg, t, src_ok, to_us)

    def _count_sequence(self, seq: int) -> None:
        """Messages lost on the way, from the autopilot's 8-bit sequence numbers; a late (reordered)
        packet is not a loss (pymavlink's own counter takes it for 255 lost ones)."""
        if self._seq_last is None:
            self._seq_last, self._seq_expected, self._seq_got = seq, 1, 1
            return
        step = (seq - self._seq_last) % 256
        self._seq_got += 1
        if 0 < step < 128:
            self._seq_expected += step
            self._seq_last = seq
        self.stats.sequence_gaps = max(self._seq_expected - self._seq_got, 0)

    # --- send -----------------------------------------------------------------------------

    def _send(self, encode, *args) -> bool:
        """Encode with ``encode`` (a pymavlink ``*_encode`` method) and send; never raises."""
        try:
            msg = encode(*args)
            self.mav.send(msg)
        except Exception:
            self.stats.send_errors += 1
            return False
        self.stats.bytes_sent += len(msg.get_msgbuf())
        if self.on_send is not None:
            self.on_send(msg)
        return True

    def heartbeat(self, active: bool = True) -> None:
        self._send(self.mav.heartbeat_encode, mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                   mav.MAV_STATE_ACTIVE if active else mav.MAV_STATE_CRITICAL)

    def command(self, command: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self._send(self.mav.command_long_encode, self.cfg.autopilot_system, self.cfg.autopilot_component, command, 0,
                   *p)

    def setpoint(self, q, throttle: float) -> bool:
        ok = self._send(self.mav.set_attitude_target_encode, self.boot_ms(), self.cfg.autopilot_system,
                        self.cfg.autopilot_component, SETPOINT_TYPE_MASK, [float(c) for c in q], 0.0, 0.0, 0.0,
                        float(throttle))
        if ok:
            self.stats.sent_setpoints += 1
        return ok

    def ack(self, command: int, result: int, target_system: int, target_component: int) -> None:
        self._send(self.mav.command_ack_encode, command, result, 0, 0, target_system, target_component)

    def param_value(self, name: str, value: float, index: int, count: int) -> None:
        self._send(self.mav.param_value_encode, name.encode(), float(value), mav.MAV_PARAM_TYPE_REAL32, count, index)

    def close(self) -> None:
        pass


class MavLink(Link):
    def __init__(self, cfg: LinkConfig):
        try:
            self.conn = mavutil.mavlink_connection(cfg.connection, baud=cfg.baud, source_system=cfg.source_system,
                                                   source_component=cfg.source_component, dialect="ardupilotmega",
                                                   robust_parsing=True, autoreconnect=True)
        except Exception as exc:   # pymavlink raises many kinds (serial, socket, value)
            raise LinkError(f"cannot open {cfg.connection!r}: {exc}") from None
        self._udp = isinstance(self.conn, mavutil.mavudp)
        self._listening = self._udp and self.conn.udp_server
        self._datagram_from = None      # udpin: where the datagram being parsed came from
        if self._udp and not self.conn.udp_server:
            # udpout: a connected socket takes datagrams only from the autopilot's address and port, and
            # binds only the interface that faces it (not every address of the machine)
            try:
                self.conn.port.connect(self.conn.destination_addr)
            except OSError as exc:
                self.conn.close()
                raise LinkError(f"cannot reach {cfg.connection!r}: {exc.strerror or exc}") from None
        super().__init__(cfg, self.conn.mav)
        self.signing = bool(cfg.signing_key_file)
        if self.signing:
            key = load_signing_key(cfg.signing_key_file, "link.signing_key_file")
            self.conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=lambda _mav, _msg_id: False,
                                    initial_timestamp=signing_timestamp(time.time()), link_id=cfg.signing_link_id)

    @property
    def fd(self) -> int | None:
        return getattr(self.conn, "fd", None)

    def _from_autopilot(self) -> None:
        if self._listening and self._datagram_from is not None:
            self.conn.clients = {self._datagram_from}        # our replies: to the autopilot only

    def _next_message(self):
        """The next parsed message, or None. Over UDP a frame never spans datagrams: what is left of a
        broken frame when a new datagram arrives is dropped, so it cannot swallow the next valid one
        (pymavlink parses UDP as one byte stream)."""
        if not self._udp:
            return self.conn.recv_msg()
        msg = self.mav.parse_char(b"")            # frames still queued from the last datagram
        if msg is not None:
            self.conn.post_message(msg)
            return msg
        if self._listening:             # pymavlink's udpin answers every sender: we pick the autopilot
            try:
                data, self._datagram_from = self.conn.port.recvfrom(mavutil.UDP_MAX_PACKET_LEN)
            except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                return None
        else:
            data = self.conn.recv()
        if not data:
            return None
        if self.mav.buf_len() > 0:                # a partial frame from the previous datagram
            self.stats.bad_data += 1
            self.mav.buf, self.mav.buf_index = bytearray(), 0
            self.mav.expected_length = mav.HEADER_LEN_V1 + 2
            self.mav.have_prefix_error = False
        msg = self.mav.parse_char(data)
        if msg is not None:
            self.conn.post_message(msg)
        return msg

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception:
            pass


class _Outbox:
    """The file pymavlink writes our frames to: one datagram per message."""

    def __init__(self, sink: Callable[[bytes], None]):
        self.sink = sink

    def write(self, data: bytes) -> None:
        self.sink(bytes(data))


class MemoryLink(Link):
    """The link in memory: ``deliver`` puts the other side's datagrams in, ``take`` gets ours out.

    Frames are packed and parsed by pymavlink exactly as on the wire, every received message is
    stamped with ``clock()`` at the moment it was delivered, and the filters and counters are ``Link``'s.
    """

    def __init__(self, cfg: LinkConfig, clock: Callable[[], int] = time.monotonic_ns,
                 on_datagram: Callable[[bytes], None] | None = None):
        """``on_datagram``: where our datagrams go (default: kept for ``take``)."""
        self._outgoing: deque[bytes] = deque()
        encoder = mav.MAVLink(_Outbox(on_datagram or self._outgoing.append), srcSystem=cfg.source_system,
                              srcComponent=cfg.source_component)
        super().__init__(cfg, encoder, clock)
        self.parser = mav.MAVLink(None)
        self.parser.robust_parsing = True
        self._incoming: deque[tuple[int, bytes]] = deque()
        self._parsed: deque = deque()
        self._stamp = 0

    def deliver(self, datagram: bytes) -> None:
        """A datagram from the other side (the autopilot, or a ground station through it), arriving now."""
        self._incoming.append((self.clock(), datagram))

    def take(self) -> list[bytes]:
        """Our datagrams since the last call."""
        out = list(self._outgoing)
        self._outgoing.clear()
        return out

    def _next_message(self):
        while not self._parsed:
            if not self._incoming:
                return None
            self._stamp, datagram = self._incoming.popleft()
            self._parsed.extend(self.parser.parse_buffer(datagram) or [])
        return self._parsed.popleft()

    def _arrival_ns(self) -> int:
        return self._stamp
