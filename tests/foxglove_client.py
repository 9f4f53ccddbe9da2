"""A Foxglove WebSocket client for the tests, on the ``websockets`` package (a client nobody here wrote).

It speaks the protocol as Foxglove's specification gives it (github.com/foxglove/ws-protocol, docs/spec.md):
offers its subprotocols at the handshake, reads ``serverInfo`` and ``advertise`` (JSON text frames),
subscribes, and decodes binary Message Data frames (opcode 0x01, uint32 subscription id, uint64 log time in
nanoseconds, little-endian, then the payload); parameters with ``getParameters`` / ``setParameters`` /
``subscribeParameterUpdates``; ``status`` messages are kept.
"""

from __future__ import annotations

import json
import socket
import struct
import time
from collections import defaultdict

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

SUBPROTOCOLS = ("foxglove.websocket.v1", "foxglove.sdk.v1")     # an old client's and foxglove-sdk 0.30's
MESSAGE_DATA = 0x01


class FoxgloveClient:
    def __init__(self, port: int, subprotocols=SUBPROTOCOLS, max_queue: int | None = 16, timeout_s: float = 15.0,
                 host: str = "127.0.0.1", receive_buffer: int | None = None):
        """Connects, retrying until ``timeout_s`` (the server may still be starting). ``receive_buffer``: the
        socket's SO_RCVBUF (small: a client that stops reading soon stops the server's sending, as a slow
        link would, instead of the kernel taking megabytes on loopback)."""
        end = time.monotonic() + timeout_s
        while True:
            sock = socket.socket()
            if receive_buffer is not None:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer)
            try:
                sock.connect((host, port))
                # entered as a context manager would be (websockets 17 warns about a bare connect())
                self.ws = connect(f"ws://{host}:{port}", sock=sock, subprotocols=list(subprotocols),
                                  max_queue=max_queue, open_timeout=5).__enter__()
                break
            except (ConnectionRefusedError, OSError):
                sock.close()
                if time.monotonic() > end:
                    raise
                time.sleep(0.2)
        self.subprotocol = self.ws.subprotocol
        self.info = json.loads(self.ws.recv(timeout=5))
        assert self.info["op"] == "serverInfo", self.info
        self.channels: dict[int, dict] = {}          # id -> the advertised channel
        self.subscriptions: dict[int, str] = {}      # our subscription id -> topic
        self.messages: dict[str, list[tuple[int, dict]]] = defaultdict(list)   # topic -> [(log time ns, payload)]
        self.texts: list[dict] = []                  # every other JSON message (parameterValues, status, ...)
        self.frames = 0
        self.bytes = 0                               # of the binary frames
        self.subscribe_new = False                   # subscribe to each channel as it is advertised

    def send(self, **op) -> None:
        self.ws.send(json.dumps(op))

    def subscribe(self, channel_ids) -> None:
        subs = []
        for cid in channel_ids:
            sid = len(self.subscriptions) + 1
            self.subscriptions[sid] = self.channels[cid]["topic"]
            subs.append({"id": sid, "channelId": cid})
        if subs:
            self.send(op="subscribe", subscriptions=subs)

    def subscribe_all(self) -> None:
        """Everything advertised so far, and (from now on) whatever is advertised later."""
        self.subscribe_new = True
        taken = set(self.subscriptions.values())
        self.subscribe([cid for cid, c in self.channels.items() if c["topic"] not in taken])

    def _handle(self, m) -> None:
        if isinstance(m, bytes):
            op, sid, t_ns = struct.unpack_from("<BIQ", m)
            assert op == MESSAGE_DATA, op
            self.frames += 1
            self.bytes += len(m)
            self.messages[self.subscriptions[sid]].append((t_ns, json.loads(m[13:])))
            return
        j = json.loads(m)
        if j["op"] == "advertise":
            for c in j["channels"]:
                self.channels[c["id"]] = c
            if self.subscribe_new:
                self.subscribe([c["id"] for c in j["channels"]])
        else:
            self.texts.append(j)

    def pump(self, seconds: float, until=None) -> bool:
        """Read for ``seconds``, or until ``until()`` holds; whether it did."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                m = self.ws.recv(timeout=0.05)
            except TimeoutError:
                m = None
            except ConnectionClosed:
                return until is not None and until()
            if m is not None:
                self._handle(m)
            if until is not None and until():
                return True
        return until is None

    def topic_of(self, name: str) -> dict | None:
        return next((c for c in self.channels.values() if c["topic"] == name), None)

    def statuses(self) -> list[dict]:
        return [t for t in self.texts if t["op"] == "status"]

    def close(self) -> None:
        self.ws.close()
