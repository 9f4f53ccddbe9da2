"""systemd's watchdog fed by the control loop: READY once the loop runs, pings only while it keeps its
schedule, none when it hangs or drowns in overruns. A real AF_UNIX datagram socket stands in for
systemd's NOTIFY_SOCKET; the companion flies the in-process SITL over loopback UDP."""

from __future__ import annotations

import socket
import threading
import time

from saos_companion.runtime.sdnotify import Notifier
from saos_companion.runtime.watchdog import LoopWatchdog

from test_runtime import Flight, engaged


class FakeSystemd:
    def __init__(self, tmp_path):
        self.path = str(tmp_path / "notify.sock")
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(self.path)
        self.sock.settimeout(0.05)
        self.got: list[tuple[float, str]] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._listen, daemon=True)
        self.thread.start()

    def _listen(self):
        while not self.stop.is_set():
            try:
                data = self.sock.recv(4096)
            except socket.timeout:
                continue
            t = time.monotonic()
            self.got.extend((t, line) for line in data.decode().splitlines())

    def notifier(self, watchdog_s: float) -> Notifier:
        return Notifier.from_env({"NOTIFY_SOCKET": self.path, "WATCHDOG_USEC": str(int(watchdog_s * 1e6))})

    def times(self, line: str) -> list[float]:
        return [t for t, text in self.got if text == line]

    def wait_for(self, line: str, timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if self.times(line):
                return True
            time.sleep(0.01)
        return False

    def close(self):
        self.stop.set()
        self.thread.join()
        # a datagram that arrived as the listener saw the stop flag is still queued: keep it
        self.sock.setblocking(False)
        while True:
            try:
                data = self.sock.recv(4096)
            except (BlockingIOError, InterruptedError):
                break
            self.got.extend((time.monotonic(), line) for line in data.decode().splitlines())
        self.sock.close()


class RecordingNotifier(Notifier):
    def __init__(self, interval_s: float):
        super().__init__(address="/nonexistent", watchdog_interval_s=interval_s)
        self.sent: list[str] = []

    def _send(self, line, status=""):
        self.sent.append(line or "STATUS")
        return True


def test_pings_are_withheld_while_the_loop_is_too_often_late():
    n = RecordingNotifier(0.2)                              # ping every 0.1 s
    period = 10_000_000                                     # 100 Hz
    wd = LoopWatchdog(n, period)
    t = 0
    for k in range(100):                                    # 1 s on time
        t += period
        wd.tick(t, 100_000, 2_000_000)
    assert n.sent[0] == "READY=1" and 9 <= n.sent.count("WATCHDOG=1") <= 11
    before = n.sent.count("WATCHDOG=1")
    for k in range(100):                                    # 1 s with every 5th tick a period late: 20 % late
        t += period
        wd.tick(t, 2 * period if k % 5 == 0 else 100_000, 2_000_000)
    # (the first interval still holds mostly on-time ticks of the phase before)
    assert n.sent.count("WATCHDOG=1") <= before + 1 and wd.withheld >= 8
    for k in range(100):                                    # a rare late tick (a GC pause) costs nothing
        t += period
        wd.tick(t, 2 * period if k == 50 else 100_000, 2_000_000)
    assert n.sent.count("WATCHDOG=1") >= before + 10
    assert n.sent.count("READY=1") == 1


def test_no_notifications_outside_systemd():
    wd = LoopWatchdog(Notifier.from_env({}), 10_000_000)
    wd.tick(1, 0, 0)
    assert not wd.ready_sent and wd.pings == 0


def test_the_flying_loop_pings_and_a_hung_loop_goes_silent(tmp_path):
    systemd = FakeSystemd(tmp_path)
    hang = threading.Event()
    release = threading.Event()
    f = None
    try:
        f = Flight("px4")
        # replace the companion's notifier with ours before its loop's first tick matters
        # (1 s: this machine itself stalls a sleeping loop by up to ~0.25 s now and then). This test is
        # about a hang; withholding pings from a late loop is the test above, on exact timing: here a
        # loaded test machine making a tenth of the ticks late must not count (on_time_share 0)
        f.comp.watchdog = LoopWatchdog(systemd.notifier(1.0), f.comp.period_ns, f.comp._status_line,
                                       on_time_share=0.0)
        assert f.wait_for(lambda: engaged(f), 8.0)
        time.sleep(2.2)
        ready, pings = systemd.times("READY=1"), systemd.times("WATCHDOG=1")
        assert len(ready) == 1 and len(pings) >= 4
        gaps = [b - a for a, b in zip(pings, pings[1:])]
        assert max(gaps) < 1.0                               # always inside the watchdog timeout
        assert any(text.startswith("STATUS=ENGAGED") for _, text in systemd.got)
        # the loop hangs inside a tick: no more pings, though every other thread is fine
        original = f.comp.tick

        def stuck(now_ns=None):
            if hang.is_set():
                release.wait(5.0)
            return original(now_ns)
        f.comp.tick = stuck
        hang.set()
        t_hang = time.monotonic()
        time.sleep(1.5)
        late = [t for t in systemd.times("WATCHDOG=1") if t > t_hang + 0.05]
        assert late == []                                    # systemd would restart it after 1 s
    finally:
        release.set()
        if f is not None:
            f.close()
            # the loop thread sends it on its way out, which on a loaded machine can be the last
            # thing before close() returns: give the listener a moment before shutting it
            systemd.wait_for("STOPPING=1", 2.0)
        systemd.close()
    assert systemd.times("STOPPING=1"), f"no STOPPING=1; notifier send errors: {f.comp.watchdog.notifier.send_errors}"
