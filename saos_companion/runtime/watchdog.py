"""systemd's watchdog, fed by the control loop — and only while that loop keeps its schedule.

systemd restarts the service when ``WATCHDOG=1`` stops arriving for ``WatchdogSec``. Pinging from
a side thread would keep a hung or hopelessly late control loop alive, so the loop itself calls
``LoopWatchdog.tick`` after every step, and a ping goes out every third of the timeout unless the
loop has been late for a sustained time:

- an interval between two pings is *bad* when fewer than half of the ticks its schedule called for
  ran on time (started within a period of their deadline and done within a period; a deadline the
  schedule skipped counts as missed);
- the first bad interval still pings; from the second bad interval in a row the pings stop, until an
  interval is good again.

The trade: a loop that hangs sends nothing and is restarted one timeout after its last ping; a loop
in an overrun storm is restarted within about 1.7 timeouts (a ping at the end of the first bad
interval, none after); a host stall shorter than about one interval, or lateness that leaves at
least half of the ticks on time, costs no restart — restarting a companion that is flying would
stop its setpoints for longer than the stall did. Either way a restarted companion engages again
only through the supervisor (fresh telemetry and the configured engage condition).
"""

from __future__ import annotations

from typing import Callable

from .sdnotify import Notifier

PINGS_PER_TIMEOUT = 3        # a ping every third of WatchdogSec
ON_TIME_SHARE = 0.5          # an interval with fewer of its scheduled ticks on time than this is bad
BAD_INTERVALS = 2            # pings stop from this many bad intervals in a row


class LoopWatchdog:
    def __init__(self, notifier: Notifier, period_ns: int, status: Callable[[], str] | None = None,
                 on_time_share: float = ON_TIME_SHARE, bad_intervals: int = BAD_INTERVALS):
        self.notifier = notifier
        self.period_ns = period_ns
        self.status = status
        self.on_time_share = on_time_share
        self.bad_intervals = bad_intervals
        timeout = notifier.watchdog_interval_s if notifier.enabled else None
        self.interval_ns = int(timeout * 1e9 / PINGS_PER_TIMEOUT) if timeout else None
        self.ready_sent = False
        self.interval_start_ns: int | None = None
        self.ticks = 0
        self.on_time = 0
        self.bad_run = 0             # bad intervals in a row
        self.pings = 0
        self.withheld = 0            # intervals that ended without a ping

    def tick(self, now_ns: int, lateness_ns: int, duration_ns: int) -> None:
        """After every control step: when it started relative to its deadline, and how long it took."""
        if not self.notifier.enabled:
            return
        if not self.ready_sent:                  # the loop runs: systemd may call the unit started
            self.ready_sent = True
            self.notifier.ready(self.status() if self.status else "")
        if self.interval_ns is None:
            return
        self.ticks += 1
        if lateness_ns <= self.period_ns and duration_ns <= self.period_ns:
            self.on_time += 1
        start = self.interval_start_ns
        if start is not None and now_ns - start < self.interval_ns:
            return
        scheduled = self.ticks if start is None else max(self.ticks, (now_ns - start) / self.period_ns)
        self.bad_run = 0 if self.on_time >= self.on_time_share * scheduled else self.bad_run + 1
        if self.bad_run < self.bad_intervals:
            self.notifier.watchdog()
            self.pings += 1
            if self.status is not None:
                self.notifier.status(self.status())
        else:
            self.withheld += 1
        self.interval_start_ns = now_ns
        self.ticks = self.on_time = 0

    def stopping(self) -> None:
        self.notifier.stopping()
