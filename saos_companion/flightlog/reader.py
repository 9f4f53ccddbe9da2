"""Reading flight logs, complete or cut off by a crash, in one file or in linked parts.

A complete file is read through its index. A file without a summary (the writer was killed) is read
linearly: every chunk written before the cut comes back, and the reader says the file is truncated.
A file that is not MCAP at all is one clear error. A long flight written in parts (``writer.py``) is
read as one: from any of its parts the reader follows the ``part`` links to the others, in order,
and says which linked part is missing if one is.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader

from ..params import ConfigError

MAGIC = b"\x89MCAP0\r\n"
PART_RECORD, NEXT_RECORD = "part", "part_next"      # as writer.py writes them


@dataclass
class Message:
    topic: str
    schema: str
    log_time_ns: int
    data: Any


@dataclass
class LogFile:
    path: Path
    truncated: bool
    messages: list[Message]
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, tuple[str, bytes]] = field(default_factory=dict)
    schemas: dict[str, str] = field(default_factory=dict)        # schema name -> JSON text
    undecodable: int = 0
    parts: list[Path] = field(default_factory=list)               # the files read, in order
    missing_parts: list[str] = field(default_factory=list)        # linked parts that are not there

    def topic(self, name: str) -> list[Message]:
        return [m for m in self.messages if m.topic == name]

    def topics(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for m in self.messages:
            out[m.topic] = out.get(m.topic, 0) + 1
        return out


def _decode(raw: bytes) -> Any:
    return json.loads(raw)


def open_log(path: str | Path) -> LogFile:
    """Read the whole flight (messages in log-time order), all its parts if it has several."""
    first = _open_file(Path(path))
    if PART_RECORD not in first.metadata:
        return first
    flight = first.metadata[PART_RECORD].get("flight")
    parts, missing = [first], []

    def linked(log: LogFile, name: str) -> LogFile | None:
        p = log.path.with_name(name)
        try:
            other = _open_file(p)
        except ConfigError:                  # not there, or not MCAP: the flight is read without it
            missing.append(name)
            return None
        return other if other.metadata.get(PART_RECORD, {}).get("flight") == flight else None

    while (prev := parts[0].metadata[PART_RECORD].get("previous")) and (got := linked(parts[0], prev)):
        parts.insert(0, got)
    while (nxt := parts[-1].metadata.get(NEXT_RECORD, {}).get("next")) and (got := linked(parts[-1], nxt)):
        parts.append(got)
    if len(parts) == 1 and not missing:
        return first
    head = parts[0]
    log = LogFile(head.path, any(p.truncated for p in parts), [m for p in parts for m in p.messages],
                  head.metadata, head.attachments, {k: v for p in parts for k, v in p.schemas.items()},
                  sum(p.undecodable for p in parts), [p.path for p in parts], missing)
    log.metadata.pop(NEXT_RECORD, None)
    log.messages.sort(key=lambda m: m.log_time_ns)          # a message queued late may sit in the next part
    return log


def _open_file(path: Path) -> LogFile:
    """One file."""
    try:
        with path.open("rb") as fh:
            head = fh.read(len(MAGIC))
    except FileNotFoundError:
        raise ConfigError([f"{path}: no such file"]) from None
    except OSError as exc:
        raise ConfigError([f"{path}: cannot read: {exc.strerror or exc}"]) from None
    if head != MAGIC:
        raise ConfigError([f"{path}: not an MCAP file"])
    try:
        return _read_indexed(path)
    except (McapError, struct.error, ValueError, KeyError, AssertionError, OverflowError, MemoryError):
        return _read_linear(path)


def _read_indexed(path: Path) -> LogFile:
    with path.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        if summary is None:
            raise McapError("no summary")
        log = LogFile(path, False, [], parts=[path])
        for schema, channel, msg in reader.iter_messages(log_time_order=True):
            _add(log, schema, channel, msg)
        for m in reader.iter_metadata():
            log.metadata[m.name] = dict(m.metadata)
        for a in reader.iter_attachments():
            log.attachments[a.name] = (a.media_type, a.data)
        for s in summary.schemas.values():
            log.schemas[s.name] = s.data.decode(errors="replace")
    return log


def _add(log: LogFile, schema, channel, msg) -> None:
    try:
        data = _decode(msg.data)
    except (ValueError, UnicodeDecodeError):
        log.undecodable += 1
        return
    log.messages.append(Message(channel.topic, schema.name if schema else "", msg.log_time, data))


def _read_linear(path: Path) -> LogFile:
    from mcap.records import Attachment, Metadata, Schema
    from mcap.stream_reader import StreamReader
    log = LogFile(path, True, [], parts=[path])
    with path.open("rb") as fh:
        reader = NonSeekingReader(fh)
        try:
            for schema, channel, msg in reader.iter_messages(log_time_order=False):
                _add(log, schema, channel, msg)
        except (McapError, struct.error, ValueError, EOFError, OverflowError, MemoryError):
            pass
    with path.open("rb") as fh:
        try:
            for record in StreamReader(fh, skip_magic=False).records:
                if isinstance(record, Metadata):
                    log.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Attachment):
                    log.attachments[record.name] = (record.media_type, record.data)
                elif isinstance(record, Schema):
                    log.schemas[record.name] = record.data.decode(errors="replace")
        except (McapError, struct.error, ValueError, EOFError, OverflowError, MemoryError):
            pass
    log.messages.sort(key=lambda m: m.log_time_ns)
    return log


def iter_topic(log: LogFile, topic: str) -> Iterator[Message]:
    return (m for m in log.messages if m.topic == topic)
