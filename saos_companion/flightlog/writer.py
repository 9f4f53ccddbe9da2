"""The flight log writer: one MCAP file per run, written by a background thread.

The control loop only calls :meth:`FlightLog.log` (or its helpers), which appends a small tuple to a
bounded queue (a deque: no lock round trip) and returns; a full queue drops the item and counts it
(the count is logged). The writer thread encodes JSON (NaN becomes null), registers schemas and
channels on first use, and every ``flush_s`` finishes the open chunk and fsyncs, so a crash or power
loss costs at most about one second. ``close`` drains the queue and writes the summary (an indexed,
complete file).

A long flight is written in parts: once a part reaches ``part_bytes`` the writer finishes it (summary
and index: a complete file of its own) and goes on in the next, ``<name>.part<N>.mcap``. Each part
carries the same metadata and attachments and a ``part`` metadata record that names the flight, its
index, the part before it and (written as it is finished) the part after it, so ``flightlog.reader``
reads the chain as one flight. The writer's in-memory chunk index, which grows with every chunk
written, is so bounded by one part.

The writer shares the interpreter lock with the control loop. A loop that logs calls ``pause()`` when
its tick starts and ``resume(until_ns)`` when it ends: the writer works only in that window, which ends
before the next deadline, so it never holds the lock when the loop wakes up.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import math
import os
import platform
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any, Callable

from mcap.writer import CompressionType, Writer

from .. import __version__
from .schemas import schema_for
from .window import TickWindow

PROFILE = ""
QUEUE_SIZE = 100_000
FLUSH_S = 1.0
CHUNK_BYTES = 64 * 1024     # small chunks: compressing one is short, so the writer leaves its window in time
PART_BYTES = 64 * 1024 * 1024   # a new part of the log after this many bytes (bounds the index held in memory)
PART_RECORD = "part"        # the metadata record that links the parts of one flight
LEVEL = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}
_ENCODER = json.JSONEncoder(separators=(",", ":"), allow_nan=False)


def _clean(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, bytes):
        return obj.decode("latin-1")
    if hasattr(obj, "item"):          # numpy scalars
        return _clean(obj.item())
    return obj


def encode(obj: Any) -> bytes:
    """Compact JSON; NaN and infinities become null (JSON has no NaN)."""
    try:
        return _ENCODER.encode(obj).encode()
    except (ValueError, TypeError):
        return _ENCODER.encode(_clean(obj)).encode()


def stamp(t_ns: int) -> dict:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def pose_items(position, q_wxyz, t: int, topic: str = "/pose", child: str = "aircraft") -> list[tuple[str, int, dict]]:
    """A pose (NED, quaternion w, x, y, z) as foxglove.PoseInFrame on ``topic`` and its transform ned -> ``child``."""
    w, x, y, z = q_wxyz
    pos = {"x": position[0], "y": position[1], "z": position[2]}
    rot = {"x": x, "y": y, "z": z, "w": w}
    return [(topic, t, {"timestamp": stamp(t), "frame_id": "ned", "pose": {"position": pos, "orientation": rot}}),
            ("/tf" if topic == "/pose" else topic + "/tf", t,
             {"transforms": [{"timestamp": stamp(t), "parent_frame_id": "ned", "child_frame_id": child,
                              "translation": pos, "rotation": rot}]})]


def log_file_name(directory: Path, aircraft: str, kind: str = "flight") -> Path:
    now = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    path = Path(directory) / f"saos-{kind}-{aircraft}-{now}.mcap"
    n = 1
    while path.exists():
        n += 1
        path = Path(directory) / f"saos-{kind}-{aircraft}-{now}-{n}.mcap"
    return path


class FlightLog:
    """``log(topic, payload, t_ns)`` from any thread; payload a dict, or a pymavlink message (raw topics)."""

    def __init__(self, path: str | Path, metadata: dict[str, dict[str, str]] | None = None,
                 attachments: dict[str, tuple[str, bytes]] | None = None, device: str = "saos",
                 queue_size: int = QUEUE_SIZE, flush_s: float = FLUSH_S, clock: Callable[[], int] = time.time_ns,
                 part_bytes: int | None = PART_BYTES):
        """``part_bytes``: start a new linked part once a part is this big (None: one file however long)."""
        self.path = Path(path)                 # the flight's name: its first part
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.clock = clock
        self.part_bytes = part_bytes
        self.part = 1
        self.paths = [self.path]
        self.flight_id = f"{self.path.stem}-{os.getpid()}-{clock()}"
        self._metadata = {"foxglove": {"deviceName": device},
                          "build": {"saos_version": __version__, "python": platform.python_version(),
                                    "platform": platform.platform()},
                          **{name: {k: str(v) for k, v in data.items()} for name, data in (metadata or {}).items()}}
        self._attachments = dict(attachments or {})
        self.schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self._open_part(self.path, previous="")      # header, metadata and attachments on disk first
        self.queue: deque = deque()
        self.queue_size = queue_size
        self.flush_s = flush_s
        self.sequence: dict[str, int] = {}
        self.dropped = 0
        self.written = 0
        self.reported_drops = 0
        self.error: str | None = None
        self.closed = False
        self.window = TickWindow()           # the writer works between the control loop's ticks
        self.thread = threading.Thread(target=self._run, name="saos-log", daemon=True)
        self.thread.start()

    # --- producer side (the control loop) ---------------------------------------------------

    def log(self, topic: str, payload: Any, t_ns: int | None = None) -> None:
        """One message; ``payload`` a dict, a pymavlink message, or a callable returning the dict (called
        on the writer thread, so the control loop does not pay for building it)."""
        if self.closed:
            return
        if len(self.queue) >= self.queue_size:
            self.dropped += 1
            return
        self.queue.append((topic, self.clock() if t_ns is None else t_ns, payload))

    def pause(self) -> None:
        """The control loop starts a tick: the writer waits (``window.TickWindow``)."""
        self.window.pause()

    def resume(self, until_ns: float = math.inf) -> None:
        """The tick is done; the writer may work until ``until_ns`` (monotonic), shortly before the next one."""
        self.window.resume(until_ns)

    def defer(self, build: Callable[..., list[tuple[str, int, Any]]], *args: Any) -> None:
        """Entries built on the writer thread: ``build(*args)`` returns (topic, t_ns, payload) items. The
        control loop queues one entry a tick this way (a full queue drops it and counts one)."""
        if self.closed:
            return
        if len(self.queue) >= self.queue_size:
            self.dropped += 1
            return
        self.queue.append(("**", 0, (build, args)))

    def log_many(self, items: list[tuple[str, int, Any]]) -> None:
        """Several (topic, t_ns, payload) in one queue entry: one lock round trip per control tick."""
        if self.closed or not items:
            return
        if len(self.queue) >= self.queue_size:
            self.dropped += len(items)
            return
        self.queue.append(("*", 0, items))

    def event(self, message: str, level: str = "info", name: str = "saos", t_ns: int | None = None) -> None:
        t = self.clock() if t_ns is None else t_ns
        self.log("/log", {"timestamp": stamp(t), "level": LEVEL.get(level, 2), "message": message, "name": name,
                          "file": "", "line": 0}, t)

    def pose(self, position, q_wxyz, t_ns: int | None = None, topic: str = "/pose", child: str = "aircraft") -> None:
        for item in pose_items(position, q_wxyz, self.clock() if t_ns is None else t_ns, topic, child):
            self.log(item[0], item[2], item[1])

    # --- parts --------------------------------------------------------------------------------

    def _open_part(self, path: Path, previous: str) -> None:
        self.file = open(path, "wb")
        self.writer = Writer(self.file, compression=CompressionType.ZSTD, chunk_size=CHUNK_BYTES)
        self.writer.start(PROFILE, f"saos-companion/{__version__}")
        now = self.clock()
        for name, data in self._metadata.items():
            self.writer.add_metadata(name, data)
        self.writer.add_metadata(PART_RECORD, {"flight": self.flight_id, "index": str(self.part),
                                               "previous": previous})
        for name, (media_type, data) in self._attachments.items():
            self.writer.add_attachment(now, now, name, media_type, data)
        self.schemas.clear()                  # a part stands alone: its own schemas and channels
        self.channels.clear()
        self._sync()

    def part_path(self, index: int) -> Path:
        return self.path if index == 1 else self.path.with_name(f"{self.path.stem}.part{index}{self.path.suffix}")

    def _next_part(self) -> None:
        """Finish this part (complete, indexed, linked to the next) and go on in a new one."""
        nxt = self.part_path(self.part + 1)
        self.writer.add_metadata(PART_RECORD + "_next", {"flight": self.flight_id, "next": nxt.name})
        self.writer.finish()
        self.file.close()
        previous = self.paths[-1].name
        self.part += 1
        self.paths.append(nxt)
        self._open_part(nxt, previous)

    # --- writer thread ----------------------------------------------------------------------

    def _channel(self, topic: str, payload: Any) -> int:
        cid = self.channels.get(topic)
        if cid is None:
            name, schema = schema_for(topic, payload)
            sid = self.schemas.get(name)
            if sid is None:
                sid = self.writer.register_schema(name, "jsonschema", encode(schema))
                self.schemas[name] = sid
            cid = self.writer.register_channel(topic, "json", sid)
            self.channels[topic] = cid
        return cid

    def _write(self, topic: str, t_ns: int, payload: Any) -> None:
        if topic == "**":
            build, args = payload
            payload, topic = build(*args), "*"
        if topic == "*":
            for item in payload:
                self._wait_for_window()          # a control tick may have started meanwhile
                self._write(*item)
            return
        if callable(payload):
            payload = payload()
        data = payload.to_dict() if topic.startswith("/mavlink/") else payload
        cid = self._channel(topic, payload)
        seq = self.sequence.get(topic, 0) + 1          # per topic, counting on across parts
        self.sequence[topic] = seq
        self.writer.add_message(cid, t_ns, encode(data), t_ns, seq & 0xFFFFFFFF)
        self.written += 1

    def _sync(self) -> None:
        self.writer.flush()
        self.file.flush()
        os.fsync(self.file.fileno())

    def _report_drops(self) -> None:
        if self.dropped > self.reported_drops:
            n = self.dropped - self.reported_drops
            self.reported_drops = self.dropped
            t = self.clock()
            self._write("/log", t, {"timestamp": stamp(t), "level": 3, "message": f"log queue full: {n} messages "
                                    "dropped", "name": "saos-log", "file": "", "line": 0})

    def _wait_for_window(self) -> None:
        self.window.wait_open(lambda: self.closed)   # the window is over: until the loop's next resume()

    def _run(self) -> None:
        next_flush = time.monotonic() + self.flush_s
        closing = False
        while True:
            try:
                if self.queue:
                    item = self.queue.popleft()
                    if item[0] is None:          # close sentinel
                        closing = True
                    else:
                        if not self.closed:
                            self._wait_for_window()
                        self._write(*item)
                        if self.part_bytes is not None and self.file.tell() >= self.part_bytes:
                            self._next_part()
                elif closing:
                    self._report_drops()
                    return
                else:                            # nothing queued: sleep until the loop's next window
                    self.window.wait(lambda: bool(self.queue))
                now = time.monotonic()
                if now >= next_flush:
                    self._report_drops()
                    self._sync()
                    # on a fixed schedule, so the time a sync takes does not stretch what a crash loses
                    next_flush += self.flush_s
                    if next_flush <= now:            # fell behind (a long stall): no burst of syncs
                        next_flush = now + self.flush_s
            except Exception as exc:     # a disk error must not take the flight down: stop logging, say so
                self.error = f"{type(exc).__name__}: {exc}"
                self.closed = True
                return

    def close(self) -> None:
        """Drain, write the summary, close the file (idempotent)."""
        self.window.release()
        if self.thread.is_alive():
            self.queue.append((None, 0, None))
            self.closed = True
            self.thread.join(timeout=60)
        if not self.file.closed:
            try:
                self.writer.finish()
            finally:
                self.file.close()


def config_attachment(path: Path) -> tuple[str, bytes]:
    data = Path(path).read_bytes()
    return "application/yaml", data


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]
