"""Session-wide guards, for every test in every file: no SET_ATTITUDE_TARGET with a non-finite or
out-of-range value leaves this process, and none is in a flight log a test wrote.

1. In this process: pymavlink's ``MAVLink_set_attitude_target_message.pack`` (the dialect the companion's
   link uses; every send packs) is wrapped for the whole session. Each setpoint packed is checked: a
   finite quaternion of unit norm, finite body rates, a thrust in [0, 1]. A test during which a bad one
   is packed fails in its teardown, with the value. Whatever path sends it (``MavLink.setpoint``, a
   stray ``mav.send``), it is caught; the check costs a few microseconds per setpoint.
2. Flight logs: every MCAP log written in this process (``FlightLog.close`` is wrapped) and every
   companion log (``saos-*.mcap``, the name ``saos run``/``saos demo`` give theirs) a test leaves in its
   ``tmp_path`` is read for ``/mavlink/out/SET_ATTITUDE_TARGET`` and ``/control/setpoint``. The writer
   logs NaN as null, so a null there fails too. Reading a 14 s flight's setpoints takes about 0.1 s.

Companions in subprocesses (``saos run``/``saos demo`` started by a test) cannot be wrapped: their
setpoints are checked only through the logs they write into the test's ``tmp_path`` (test_runtime_cli,
test_flightlog do); ``saos demo --no-log`` goes unchecked.

A test that packs a bad setpoint on purpose takes the ones it expected with the ``setpoint_guard``
fixture (``setpoint_guard.take()``); whatever is left fails it.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")      # as the companion's link does, before pymavlink is imported

SETPOINT_TOPICS = ("/mavlink/out/SET_ATTITUDE_TARGET", "/control/setpoint")
NORM_TOL = 1e-3                                   # unit to float32 precision
COMPANION_LOGS = "saos-*.mcap"                    # flightlog.writer.log_file_name


def setpoint_problem(q, thrust, rates=(0.0, 0.0, 0.0)) -> str | None:
    """Why these SET_ATTITUDE_TARGET values must not be sent (None: they may)."""
    def finite(*values):
        return all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values)
    try:
        q = [float(c) if c is not None else None for c in q]
    except (TypeError, ValueError):
        return f"quaternion {q!r}"
    if len(q) != 4 or not finite(*q):
        return f"non-finite quaternion {q}"
    norm = math.sqrt(sum(c * c for c in q))
    if abs(norm - 1.0) > NORM_TOL:
        return f"quaternion {q} of norm {norm:.6f}"
    if not finite(*rates):
        return f"non-finite body rates {list(rates)}"
    if not (finite(thrust) and 0.0 <= thrust <= 1.0):
        return f"thrust {thrust!r}"
    return None


class SetpointGuard:
    def __init__(self):
        self.violations: list[tuple[str, str]] = []     # (test, what)
        self.test = "(outside a test)"
        self.packed = 0
        self.closed_logs: list[Path] = []               # written in this process, not yet checked
        self.checked_logs: set[Path] = set()
        self._mark = 0

    def record(self, what: str) -> None:
        self.violations.append((self.test, what))

    def take(self) -> list[str]:
        """The violations recorded during the current test, removed (a test that caused them on purpose)."""
        taken = [what for _, what in self.violations[self._mark:]]
        del self.violations[self._mark:]
        return taken

    def check_log(self, path: Path) -> None:
        path = Path(path).resolve()
        if path in self.checked_logs or not path.is_file():
            return
        self.checked_logs.add(path)
        for where, problem in log_setpoint_problems(path):
            self.record(f"{path.name} {where}: {problem}")


GUARD = SetpointGuard()


def log_setpoint_problems(path: Path, limit: int = 5) -> list[tuple[str, str]]:
    """The setpoints in an MCAP flight log that must not have been sent (complete or cut-off files)."""
    from mcap.reader import NonSeekingReader, make_reader
    out: list[tuple[str, str]] = []

    def check(channel, message):
        try:
            d = json.loads(message.data)
        except ValueError:
            return
        if channel.topic == "/control/setpoint":
            problem = setpoint_problem(d.get("q", ()), d.get("throttle"))
        else:
            problem = setpoint_problem(d.get("q", ()), d.get("thrust"), [d.get(f"body_{a}_rate") for a in
                                                                          ("roll", "pitch", "yaw")])
        if problem and len(out) < limit:
            out.append((f"{channel.topic} at {message.log_time / 1e9:.3f}", problem))

    with open(path, "rb") as fh:
        try:
            reader = make_reader(fh)
            summary = reader.get_summary()
        except Exception:                # not MCAP, or cut off: read below as far as it goes
            summary = None
        if summary is not None:
            if not {c.topic for c in summary.channels.values()} & set(SETPOINT_TOPICS):
                return out
            try:
                for _, channel, message in reader.iter_messages(topics=SETPOINT_TOPICS, log_time_order=False):
                    check(channel, message)
                return out
            except Exception:
                pass
    with open(path, "rb") as fh:
        try:
            for _, channel, message in NonSeekingReader(fh).iter_messages(topics=SETPOINT_TOPICS,
                                                                           log_time_order=False):
                check(channel, message)
        except Exception:                # the end of a crashed log, or no log at all
            pass
    return out


def _install() -> None:
    from pymavlink.dialects.v20 import ardupilotmega as mav

    from saos_companion.flightlog import writer

    cls = mav.MAVLink_set_attitude_target_message
    if getattr(cls.pack, "_saos_guard", False):
        return
    raw_pack, raw_close = cls.pack, writer.FlightLog.close

    def pack(self, mav_, force_mavlink1=False):
        GUARD.packed += 1
        problem = setpoint_problem(self.q, self.thrust, (self.body_roll_rate, self.body_pitch_rate,
                                                         self.body_yaw_rate))
        if problem:
            GUARD.record(f"SET_ATTITUDE_TARGET packed with {problem}")
        return raw_pack(self, mav_, force_mavlink1=force_mavlink1)

    def close(self):
        raw_close(self)
        GUARD.closed_logs.extend(getattr(self, "paths", [self.path]))     # every part of a long flight

    pack._saos_guard = True
    cls.pack = pack
    writer.FlightLog.close = close


_install()


@pytest.fixture(autouse=True)
def _no_bad_setpoints(request):
    """Fails the test (in its teardown) if a bad setpoint was packed or logged while it ran."""
    GUARD.test = request.node.nodeid
    GUARD._mark = len(GUARD.violations)
    yield
    while GUARD.closed_logs:
        GUARD.check_log(GUARD.closed_logs.pop())
    tmp = request.node.funcargs.get("tmp_path")
    if tmp is not None and Path(tmp).is_dir():
        for path in Path(tmp).rglob(COMPANION_LOGS):     # e.g. written by a `saos run` subprocess
            GUARD.check_log(path)
    new = [what for _, what in GUARD.violations[GUARD._mark:]]
    GUARD.test = "(between tests)"
    if new:
        pytest.fail(f"{len(new)} bad SET_ATTITUDE_TARGET (setpoint guard, tests/conftest.py): " + "; ".join(new[:5]),
                    pytrace=False)


@pytest.fixture
def setpoint_guard():
    """The session's setpoint guard: ``take()`` the violations this test caused on purpose."""
    return GUARD


def pytest_terminal_summary(terminalreporter):
    if GUARD.violations:
        terminalreporter.section("setpoint guard")
        for test, what in GUARD.violations[:20]:
            terminalreporter.write_line(f"{test}: {what}")


def pytest_sessionfinish(session, exitstatus):
    while GUARD.closed_logs:                      # logs closed after the last test's teardown
        GUARD.check_log(GUARD.closed_logs.pop())
    if GUARD.violations and session.exitstatus == 0:
        session.exitstatus = 1
