"""systemd's watchdog fed by the control loop: READY once the loop runs, pings while it keeps its schedule,
none when it hangs or stays late; a brief host stall costs no restart. The rule on exact synthetic loop
timing (the deadline schedule with its skip-ahead, as ``Companion.run`` keeps it); the hang with a real
AF_UNIX datagram socket standing in for systemd's NOTIFY_SOCKET and the companion flying the in-process
SITL over loopback UDP."""

from __future__ import annotations

import socket
import threading
import time

import pytest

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


PERIOD = 10_000_000                                         # 100 Hz
MS = 1_000_000


def fly(wd, t0, seconds, stalls=(), late=lambda k: False):
    """The loop on its deadline schedule from ``t0`` for ``seconds``: nothing runs during a stall (start, end),
    the first tick after it starts late and the schedule skips ahead; ``late(k)``: tick k starts two periods
    late. Returns the times of the pings sent."""
    pings, k = [], 0
    while k * PERIOD < seconds * 1e9:
        deadline = t0 + k * PERIOD
        start = deadline + (2 * PERIOD if late(k) else 0)
        for a, b in stalls:
            if a <= start < b:
                start = b
        before = wd.pings
        wd.tick(start + MS, start - deadline, MS)               # each step takes 1 ms
        if wd.pings > before:
            pings.append(start + MS)
        k = max(k + 1, (start + MS - t0) // PERIOD + 1)         # a late tick: skip, do not burst
    return pings


def _gaps_s(pings):
    return [(b - a) / 1e9 for a, b in zip(pings, pings[1:])]


@pytest.mark.parametrize("stall_s", [0.25, 1.0])
def test_a_brief_host_stall_costs_no_restart(stall_s):
    """The VM freezes the process (0.25 s is common here, 1 s rare): the interval holding it is bad, but one bad
    interval still pings, so the gap between pings stays inside WatchdogSec and systemd keeps the companion."""
    n = RecordingNotifier(2.0)                              # WatchdogSec=2s: a ping every 0.67 s
    wd = LoopWatchdog(n, PERIOD)
    t0 = 10**12
    stall = (t0 + 3 * 10**9, t0 + 3 * 10**9 + int(stall_s * 1e9))
    pings = fly(wd, t0, 8.0, stalls=[stall])
    assert n.sent[0] == "READY=1" and n.sent.count("READY=1") == 1
    assert max(_gaps_s(pings)) < 2.0 and wd.withheld == 0
    assert len(pings) >= 8.0 / (2.0 / 3) - 2


def test_sustained_lateness_stops_the_pings():
    """Two thirds of the ticks two periods late for 3 s (an overrun storm): from the second bad interval on, no
    ping, so systemd restarts it; once the loop is on time again, the pings come back."""
    n = RecordingNotifier(2.0)
    wd = LoopWatchdog(n, PERIOD)
    t0 = 10**12
    storm = range(200, 500)                                  # ticks of the deadline schedule: 2 .. 5 s
    pings = fly(wd, t0, 8.0, late=lambda k: k in storm and k % 3 != 0)
    gaps = _gaps_s(pings)
    assert max(gaps) > 2.0 and wd.withheld >= 3             # longer than WatchdogSec: restarted
    storm_start, storm_end = t0 + 2 * 10**9, t0 + 5 * 10**9
    assert [p for p in pings if storm_start + 1.4e9 < p < storm_end] == []
    assert len([p for p in pings if p > storm_end + 1e9]) >= 3     # on time again: pinging again


def test_rare_or_moderate_lateness_costs_nothing():
    """A late tick now and then (a GC pause), or one in eight late (each costing the deadline after it too: a
    fifth of the schedule missed, which the earlier 90 %-of-ticks rule took for an overrun storm): the loop
    still flies its schedule, a restart would cost more than the lateness, and every interval pings."""
    for late in (lambda k: k % 250 == 0, lambda k: k % 8 == 0):
        n = RecordingNotifier(2.0)
        wd = LoopWatchdog(n, PERIOD)
        pings = fly(wd, 10**12, 5.0, late=late)
        assert wd.withheld == 0 and max(_gaps_s(pings)) < 0.8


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
        # replace the companion's notifier with ours before its loop's first tick matters (1 s: this
        # machine itself stalls a sleeping loop by up to ~0.25 s now and then). This test is about a hang;
        # the lateness rule is tested above on exact timing and under the stand-in systemd
        # (test_supervised): here the SITL shares the companion's process and a loaded test machine can
        # keep half the ticks late for a second, which must not count (on_time_share 0)
        f.comp.watchdog = LoopWatchdog(systemd.notifier(1.0), f.comp.period_ns, f.comp._status_line,
                                       on_time_share=0.0)
        assert f.wait_for(lambda: engaged(f), 8.0)
        time.sleep(2.2)
        ready, pings = systemd.times("READY=1"), systemd.times("WATCHDOG=1")
        assert len(ready) == 1 and len(pings) >= 5                # every third of a second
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
