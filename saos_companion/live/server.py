"""The live view's server: a Foxglove WebSocket server (``foxglove-sdk``) fed from the control loop's ticks.

A subscriber of the companion (``Companion.subscribe``): ``publish(bundle)`` on the loop thread only
appends the tick's bundle to a bounded queue (a full queue drops the oldest, counted) and returns. A thread
of its own turns each bundle into the flight log's channels (``recorder.channels``, the same topics,
schemas and JSON as the MCAP file, stamped with the same Unix times) plus the scene's moving parts
(``scene.LiveScene``), and hands them to the SDK, which sends them to every subscribed client. Each channel
goes out at most ``rate_hz`` (events always: a person watching needs no more, and the log keeps every
message); a channel nobody subscribes to costs nothing past its first message: its payload is never built. Like the log's
writer, the thread works only between ticks (``flightlog.window``), so it never holds the interpreter lock
when the loop wakes up. A client that stops reading costs bounded memory: the SDK keeps at most
``BACKLOG`` messages per client and drops the oldest.

Parameters (``params.LIVE_PARAMS``): a client's set becomes an operator command posted to the companion's
queue; the reply holds the values in force (the change shows a tick later, as a parameter update, and
every event the command caused, a refusal with its reason included, as a status message).

The SDK speaks the WebSocket subprotocol ``foxglove.sdk.v1`` only (foxglove-sdk 0.30): clients that offer
nothing but ``foxglove.websocket.v1`` (older Foxglove and Lichtblick releases) are refused at the handshake.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from typing import Any, Callable

from ..flightlog.schemas import schema_for
from ..flightlog.window import TickWindow
from ..flightlog.writer import encode, pose_items
from ..params import ConfigError
from ..runtime.recorder import channels
from . import params as live_params
from .scene import FRAMES_TOPIC, SCENE_TOPIC, LiveScene

DEFAULT_PORT = 8765
DEFAULT_HOST = "127.0.0.1"
DEFAULT_RATE_HZ = 50.0
UNTHROTTLED = ("/log",)       # every event goes out
QUEUE_TICKS = 2_000           # ticks queued at most (20 s at 100 Hz); beyond, the oldest go
BACKLOG = 1_024               # messages the SDK holds per client before it drops the oldest
STATIC_EVERY_S = 5.0          # the static scene again this often (and at once when a client subscribes to it)
STOP_WAIT_S = 2.0             # how long closing waits for the clients to take the server's close
MISSING = ("the live view needs the foxglove-sdk package, which is not installed here: "
           "pip install 'saos-companion[live]'")


def _foxglove():
    try:
        import foxglove
        from foxglove.websocket import Capability, ServerListener
    except ImportError:
        raise ConfigError([MISSING]) from None
    return foxglove, Capability, ServerListener


def require_foxglove() -> None:
    """One clear line, before anything opens, when the live view's package is missing."""
    _foxglove()


def parse_port(text: str | int, default: int) -> int:
    """``--live``'s optional PORT ("" or None: ``default``)."""
    if text in ("", None):
        return default
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise ConfigError([f"--live {text}: expected a TCP port 0..65535 (0: any free one)"])
    return port


class LiveServer:
    """``post``: the companion's command queue (None: no parameters); ``start``: the items (topic, Unix ns,
    payload) a client gets first and again every ``STATIC_EVERY_S``, as a function of the time; ``configured``:
    the configured reference (the parameters' offsets count from it)."""

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, name: str = "saos",
                 start: Callable[[int], list[tuple[str, int, Any]]] | None = None,
                 post: Callable[[Any], None] | None = None, configured: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 queue_ticks: int = QUEUE_TICKS, clock: Callable[[], int] = time.time_ns,
                 static_every_s: float = STATIC_EVERY_S, rate_hz: float = DEFAULT_RATE_HZ,
                 backlog: int = BACKLOG):
        foxglove, capability, listener_base = _foxglove()
        self._fox = foxglove
        self.start_items = start
        self.post = post
        self.configured = tuple(configured)
        self.clock = clock
        self.context = foxglove.Context()
        self.channels: dict[str, Any] = {}
        self.queue: deque = deque()
        self.queue_ticks = queue_ticks
        self.min_interval_ns = int(1e9 / rate_hz)
        self._last_sent: dict[str, int] = {}  # topic -> the log time of its last message out
        self.static_every_s = static_every_s
        self.dropped = 0
        self.published = 0                    # messages handed to the SDK (for subscribed channels)
        self.published_bytes = 0
        self.error: str | None = None
        self.scene = LiveScene()
        self.window = TickWindow()
        self.latest = None                    # the last tick's record (the parameters' values in force)
        self._shown: dict[str, Any] | None = None   # the parameter values the clients last got
        self._static_due = True
        self._static_bytes: list[tuple[str, bytes]] = []     # the start items, encoded once (see _static)
        self.closed = False
        self.stop_pending = False             # closed, but a client had not taken the close (see close())
        server = self

        class Listener(listener_base):        # the SDK's threads call these
            def on_subscribe(self, client, channel) -> None:
                if channel.topic in (SCENE_TOPIC, FRAMES_TOPIC):
                    server._static_due = True

            def on_get_parameters(self, client, param_names, request_id=None):
                return server._parameters(param_names)

            def on_set_parameters(self, client, parameters, request_id=None):
                return server._set(parameters)

        caps = [capability.Parameters] if post is not None else []
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port, capabilities=caps,
                                                server_listener=Listener(), context=self.context,
                                                message_backlog_size=backlog)
        except Exception as exc:           # the SDK raises its own error type for a port in use
            raise ConfigError([f"--live: cannot serve on {host}:{port}: {exc}"]) from None
        self.port = self.server.port
        self.host = host
        if start is not None:      # built and encoded once, here, before the loop runs: the static scene takes
            for topic, _, payload in start(clock()):      # ~10 ms, more than a window between two ticks
                self._channel(topic, payload)
                self._static_bytes.append((topic, encode(payload)))
        self.thread = threading.Thread(target=self._run, name="saos-live", daemon=True)
        self.thread.start()

    @property
    def url(self) -> str:
        return f"ws://{'localhost' if self.host in ('127.0.0.1', '::1') else self.host}:{self.port}"

    # --- producer side (the control loop's thread) -----------------------------------------------

    def publish(self, bundle) -> None:
        self.latest = bundle.record
        self._put(("tick", bundle))

    def publish_items(self, items: list[tuple[str, int, Any]]) -> None:
        """Items of our own (the simulator's truth), published as they are."""
        self._put(("items", items))

    def _put(self, entry) -> None:
        if self.closed:
            return
        if len(self.queue) >= self.queue_ticks:
            self.queue.popleft()               # the oldest go: a live view wants the latest
            self.dropped += 1
        self.queue.append(entry)
        if self.window.is_open():              # no loop around us (the simulator): wake the thread
            self.window.bell.ring()

    def pause(self) -> None:
        self.window.pause()

    def resume(self, until_ns: float = math.inf) -> None:
        self.window.resume(until_ns)

    # --- parameters (the SDK's threads) ------------------------------------------------------------

    def _values(self) -> dict[str, Any]:
        return {} if self.latest is None else live_params.values(self.latest, self.configured)

    def _parameter_list(self, names=None) -> list:
        P = self._fox.Parameter
        return [P(name, value=value) for name, value in self._values().items() if not names or name in names]

    def _parameters(self, names) -> list:
        return self._parameter_list(names)

    def _set(self, parameters) -> list:
        for p in parameters:
            value = p.get_value() if p.value is not None else None
            self.post(live_params.command(p.name, value, self.configured))
        return self._parameter_list([p.name for p in parameters])    # in force until the command's tick

    # --- the publishing thread ---------------------------------------------------------------------

    def _channel(self, topic: str, payload: Any):
        ch = self.channels.get(topic)
        if ch is None:
            name, schema = schema_for(topic, payload)
            ch = self._fox.Channel(topic, schema=self._fox.Schema(name=name, encoding="jsonschema",
                                                                  data=encode(schema)),
                                   message_encoding="json", context=self.context)
            self.channels[topic] = ch
        return ch

    def _emit(self, topic: str, t_ns: int, payload: Any) -> None:
        ch = self._channel(topic, payload)
        if not ch.has_sinks():                 # nobody subscribed: not even built
            return
        if callable(payload):
            payload = payload()
        data = payload.to_dict() if topic.startswith("/mavlink/") else payload
        raw = encode(data)
        ch.log(raw, log_time=t_ns)
        self.published += 1
        self.published_bytes += len(raw)

    def _tick(self, bundle) -> None:
        last = self._last_sent
        for topic, t_ns, payload in channels(bundle) + self.scene.update(bundle):
            if topic not in UNTHROTTLED and t_ns - last.get(topic, -self.min_interval_ns) < self.min_interval_ns:
                continue
            last[topic] = t_ns
            self.window.wait_open(lambda: self.closed)     # a control tick may have started meanwhile
            self._emit(topic, t_ns, payload)
        shown = live_params.values(bundle.record, self.configured)
        if shown != self._shown and self.post is not None:
            self._shown = shown
            P = self._fox.Parameter
            self.server.publish_parameter_values([P(k, value=v) for k, v in shown.items()])
        level = self._fox.StatusLevel
        for e in bundle.events:
            if e.source == live_params.SOURCE:           # what the client's own commands did, refusals included
                self.server.publish_status(e.text, level.Warning if e.level != "info" else level.Info)

    def _static(self) -> None:
        """The start items again (their stamps the start's: the entities live until replaced)."""
        self._static_due = False
        t = self.clock()
        for topic, raw in self._static_bytes:
            ch = self.channels[topic]
            if ch.has_sinks():
                ch.log(raw, log_time=t)
                self.published += 1
                self.published_bytes += len(raw)

    def _run(self) -> None:
        next_static = time.monotonic() + self.static_every_s
        while not self.closed:
            try:
                if self._static_due or time.monotonic() >= next_static:
                    self.window.wait_open(lambda: self.closed)
                    self._static()
                    next_static = time.monotonic() + self.static_every_s
                if not self.queue:
                    self.window.wait(lambda: bool(self.queue) or self.closed, 0.1)
                    continue
                kind, entry = self.queue.popleft()
                self.window.wait_open(lambda: self.closed)
                if kind == "tick":
                    self._tick(entry)
                else:
                    for item in entry:
                        self._emit(*item)
            except Exception as exc:     # the live view must not take the flight down: stop it, say so
                self.error = f"{type(exc).__name__}: {exc}"
                self.closed = True

    def close(self) -> None:
        """Stop publishing and the server. The SDK's ``stop`` waits for every client to take its close, which
        a client that stopped reading never does: it gets ``STOP_WAIT_S``, then is left to the process's exit
        (``stop_pending``), so the end of a flight never waits for a laptop."""
        self.closed = True
        self.window.release()
        self.thread.join(timeout=5)
        stopper = threading.Thread(target=self.server.stop, name="saos-live-stop", daemon=True)
        stopper.start()
        stopper.join(STOP_WAIT_S)
        self.stop_pending = stopper.is_alive()


class LiveTruth:
    """The simulator's truth to a live server (``SitlServer(truth_log=...)`` calls ``log`` and ``pose`` as
    on a ``FlightLog``), and to a flight log too when one is given."""

    def __init__(self, live: LiveServer, log=None):
        self.live, self.file = live, log

    def log(self, topic: str, payload: Any, t_ns: int | None = None) -> None:
        t = time.time_ns() if t_ns is None else t_ns
        self.live.publish_items([(topic, t, payload)])
        if self.file is not None:
            self.file.log(topic, payload, t)

    def pose(self, position, q_wxyz, t_ns: int | None = None, topic: str = "/pose", child: str = "aircraft") -> None:
        items = pose_items(position, q_wxyz, time.time_ns() if t_ns is None else t_ns, topic, child)
        self.live.publish_items(items)
        if self.file is not None:
            self.file.log_many(items)
