"""A tiny sd_notify(3) client: tell systemd we are ready, alive, or stopping.

Under ``Type=notify`` systemd waits for ``READY=1`` before it calls the unit started, and with
``WatchdogSec=`` it restarts the service when ``WATCHDOG=1`` stops arriving. The protocol is one
datagram of newline-separated ``KEY=VALUE`` lines sent to the AF_UNIX socket named by
``NOTIFY_SOCKET``, so it is written here directly instead of pulling in a dependency (python-systemd
needs libsystemd headers to build, which a companion computer rarely has).

Every method is safe to call from the control loop: the socket is non-blocking, nothing raises, a
failed send only counts in ``send_errors`` and returns False. Without ``NOTIFY_SOCKET`` (run by hand,
in the tests, in a container) every method is a no-op that returns False.
"""

from __future__ import annotations

import os
import socket
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field


def _parse_watchdog(environ: Mapping[str, str]) -> float | None:
    """The watchdog timeout [s] meant for this process, or None.

    Same rules as sd_watchdog_enabled(3): WATCHDOG_USEC must be a positive integer, and when
    WATCHDOG_PID is set it must be our pid — otherwise the variables were inherited from a parent
    that systemd watches, and pinging on its behalf would hide the parent hanging.
    """
    usec_text = environ.get("WATCHDOG_USEC")
    if not usec_text:
        return None
    try:
        usec = int(usec_text)
    except ValueError:
        return None
    if usec <= 0:
        return None
    pid_text = environ.get("WATCHDOG_PID")
    if pid_text:
        try:
            pid = int(pid_text)
        except ValueError:
            return None
        if pid != os.getpid():
            return None
    return usec / 1e6


def _socket_address(path: str) -> str | bytes | None:
    """The sendto() address for NOTIFY_SOCKET, or None if we cannot use it.

    A leading '@' names a Linux abstract socket (the name starts with a NUL byte). Anything that is
    neither absolute nor abstract (e.g. newer systemd's ``vsock:`` for VMs) is not supported here,
    as sd_notify(3) itself refuses relative paths.
    """
    if path.startswith("@"):
        return b"\0" + path[1:].encode()
    if path.startswith("/"):
        return path
    return None


@dataclass
class Notifier:
    """Sends sd_notify messages to systemd; a no-op when not started by systemd.

    Build it with :meth:`from_env`. ``watchdog_interval_s`` is systemd's watchdog timeout for this
    process (None: no watchdog); ping every :attr:`ping_interval_s`.
    """

    address: str | bytes | None = None
    watchdog_interval_s: float | None = None
    send_errors: int = 0
    _sock: socket.socket | None = field(default=None, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    @classmethod
    def from_env(cls, environ: Mapping[str, str] = os.environ) -> "Notifier":
        """A notifier for NOTIFY_SOCKET / WATCHDOG_USEC / WATCHDOG_PID in ``environ``."""
        path = environ.get("NOTIFY_SOCKET", "")
        address = _socket_address(path) if path else None
        return cls(address=address, watchdog_interval_s=_parse_watchdog(environ))

    @property
    def enabled(self) -> bool:
        """True when there is a systemd notification socket to talk to."""
        return self.address is not None

    @property
    def ping_interval_s(self) -> float | None:
        """How often to send WATCHDOG=1 at the latest: half the timeout, as sd_watchdog_enabled(3)
        recommends, so that one late ping does not already cost a restart (the control loop's watchdog
        pings every third, to forgive one bad interval). None without a watchdog."""
        if self.watchdog_interval_s is None:
            return None
        return self.watchdog_interval_s / 2

    def ready(self, status: str = "") -> bool:
        """READY=1: the service is up (for us: the control loop runs); systemd starts waiting for
        watchdog pings and calls the unit started."""
        return self._send("READY=1", status)

    def watchdog(self) -> bool:
        """WATCHDOG=1: we are alive. Send only from the loop whose health it vouches for."""
        return self._send("WATCHDOG=1")

    def status(self, text: str) -> bool:
        """STATUS=...: a one-line state shown by ``systemctl status``."""
        return self._send(None, text)

    def stopping(self) -> bool:
        """STOPPING=1: an orderly shutdown has begun (so a missing ping now is not a hang)."""
        return self._send("STOPPING=1")

    def watchdog_trigger(self) -> bool:
        """WATCHDOG=trigger: ask systemd to treat us as hung now and apply Restart= at once."""
        return self._send("WATCHDOG=trigger")

    def close(self) -> None:
        """Close the socket; a later send opens a new one."""
        with self._lock:
            if self._sock is not None:
                self._sock.close()
                self._sock = None

    def _send(self, line: str | None, status: str = "") -> bool:
        if self.address is None:
            return False
        lines = [line] if line else []
        if status:
            # a newline in the text would start a new KEY=VALUE line: keep STATUS one line
            lines.append("STATUS=" + " ".join(status.splitlines()))
        if not lines:
            return False
        payload = "\n".join(lines).encode("utf-8", "replace")
        with self._lock:
            try:
                if self._sock is None:
                    self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
                    # never stall the control loop on a full queue: a dropped ping is counted instead
                    self._sock.setblocking(False)
                self._sock.sendto(payload, self.address)
                return True
            except OSError:
                self.send_errors += 1
                return False
