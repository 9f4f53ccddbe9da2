"""The MAVLink receive path under random and mutated frames (the CI-sized run of ``bench/fuzz.py``).

Seeded datagrams — random bytes, valid MAVLink 2 and 1 frames of every type the companion reads with
random field values (NaN, inf, huge, denormal, random bits), bit-flipped, truncated, duplicated and
spliced frames, and garbage payloads with a recomputed valid CRC — go over a real loopback socket
into a real ``Companion`` (``MavLink.drain``, ``Companion._drain``, ``Companion.tick``). The checks
are the bench's: no exception escapes, every stored input and every controller input is valid by
docs/runtime.md's limits (checked independently of telemetry.py), every SET_ATTITUDE_TARGET on the
wire has a finite unit quaternion and a thrust in [0, 1], and with hostile traffic only (heartbeats
that claim an armed autopilot in OFFBOARD, every input value invalid) the companion never leaves
WAITING and sends no setpoint. The full million: ``python bench/fuzz.py``.
"""

from __future__ import annotations

import socket
import threading
import time

import pytest

import bench_modules

from saos_companion.flightlog.reader import open_log
from saos_companion.flightlog.writer import FlightLog
from saos_companion.runtime.supervisor import State

fuzz = bench_modules.load("fuzz")          # the oracle of bench/fuzz.py

DRAWS = 40_000           # per stream; about 2 s each on a 2-core machine
TYPES = fuzz.ALL_TYPES


def _fuzz(stream, draws, seed, types=TYPES, log=None, overrides=None):
    target = fuzz.FuzzTarget(overrides, log=log)
    fz = fuzz.Fuzzer(seed, hostile=stream == "hostile", types=types, safety=target.safety)
    datagrams = [d for _, d in fz.datagrams(draws)]
    target.feed(datagrams)
    return target, target.finish(), fz


def _assert_invariants(target, res):
    assert res.datagrams_received == res.datagrams_sent > 0        # every datagram reached the parser
    assert res.store_violations == [], res.store_violations[:3]
    assert res.send_violations == [], res.send_violations[:3]
    assert res.wire_violations == [], res.wire_violations[:3]
    ls = target.comp.link.stats
    assert res.wire_setpoints == ls.sent_setpoints                   # what left is what the link counted
    assert ls.send_errors == 0


def test_mixed_fuzz_sends_only_valid_setpoints_from_valid_inputs(tmp_path):
    log = FlightLog(tmp_path / "fuzz.mcap")
    target, res, fz = _fuzz("mixed", DRAWS, seed=11, log=log)
    comp = target.comp
    try:
        _assert_invariants(target, res)
        ls, tel = comp.link.stats, comp.telemetry
        assert all(fz.counts[k] > 0.8 * w * DRAWS for k, w in zip(fuzz.KINDS, fuzz.WEIGHTS))
        assert ls.bad_data > 0.2 * DRAWS and ls.foreign > 0 and ls.received > 0.4 * DRAWS
        assert sum(tel.rejected.values()) > 0.03 * DRAWS
        assert set(tel.rejected) >= {"LOCAL_POSITION_NED", "ODOMETRY", "ATTITUDE_QUATERNION", "HIGHRES_IMU",
                                     "VFR_HUD", "AIRSPEED", "AOA_SSA"}
        # plausible frames are in the mix (as from an autopilot): it engages and sends, so the checks above
        # looked at real setpoints, and it fails safe again when the garbage makes an input stale
        assert res.steps > 100 and ls.sent_setpoints > 100
        assert {State.ENGAGED, State.FAILSAFE} <= res.states
    finally:
        target.close()
        log.close()
    assert log.error is None                             # garbage is logged, the writer did not stop
    back = open_log(log.path)
    assert len(back.topic("/mavlink/out/SET_ATTITUDE_TARGET")) == ls.sent_setpoints
    assert len(back.topic("/control/setpoint")) == ls.sent_setpoints


def test_hostile_fuzz_alone_never_engages_or_sends():
    target, res, fz = _fuzz("hostile", DRAWS, seed=12)
    comp = target.comp
    try:
        _assert_invariants(target, res)
        assert comp.flavour is not None and comp.heartbeat_ns is not None     # an "autopilot" was heard ...
        assert res.states == {State.WAITING}                                  # ... but no input ever was valid
        assert res.steps == 0 and comp.link.stats.sent_setpoints == 0 and res.wire_setpoints == 0
        tel = comp.telemetry
        assert tel.pose is None and tel.attitude is None and tel.airspeed is None and tel.aoa is None
        assert sum(tel.rejected.values()) > 0.15 * DRAWS
        assert set(tel.accepted) <= {"RC_CHANNELS", "NAMED_VALUE_FLOAT"}    # no checked input, names other than AOA
    finally:
        target.close()


def _intact_poisoned(kind, n, seed):
    """``n`` frames of ``kind`` the parser surely passes on, each with an invalid input: half garbage payloads
    with a recomputed CRC, half well-formed; MAVLink 1 where the id fits."""
    fz = fuzz.Fuzzer(seed, hostile=True, types=(kind,))
    v1_ok = fuzz._cls(kind).id < 256
    return [fz.garbage_crc_frame(kind, intact=True, v1=v1_ok and i % 4 == 1) if i % 2 else
            fz.valid_frame(v1=v1_ok and i % 4 == 2, kind=kind) for i in range(n)]


@pytest.mark.parametrize("kind", fuzz.CHECKED)
def test_every_frame_with_a_valid_crc_and_an_invalid_input_is_rejected(kind):
    n = 300
    target = fuzz.FuzzTarget()
    try:
        target.feed(_intact_poisoned(kind, n, seed=fuzz.CHECKED.index(kind)))
        res = target.finish()
        ls, tel = target.comp.link.stats, target.comp.telemetry
        assert ls.received == n and ls.bad_data == 0 and ls.from_autopilot == n     # all passed the parser
        assert tel.rejected.get(kind, 0) == n and kind not in tel.accepted          # ... and none validation
        assert getattr(tel, fuzz.GROUP_OF[kind]) is None
        assert res.store_violations == []
    finally:
        target.close()


def test_mixed_fuzz_with_scaled_imu_sends_only_from_valid_inputs():
    """Regression: SCALED_IMU had no range check and the controller stepped on 321 m/s^2."""
    target, res, _ = _fuzz("mixed", 20_000, seed=13, types=fuzz.ALL_TYPES)
    try:
        _assert_invariants(target, res)
    finally:
        target.close()


@pytest.mark.parametrize("trigger", ["deadline", "telemetry"])
def test_hostile_fuzz_into_the_running_loop(trigger):
    """The loop itself (``run``: select, drain between ticks, or stepping on IMU messages) under a stream of
    hostile datagrams: it keeps its rate, raises nothing and sends no setpoint."""
    target = fuzz.FuzzTarget({"loop.trigger": trigger})
    comp = target.comp
    errors = []

    def loop():
        try:
            comp.run(2.5)
        except BaseException as exc:              # noqa: BLE001 - reported below
            errors.append(exc)
    fz = fuzz.Fuzzer(14, hostile=True, types=TYPES, safety=target.safety)
    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    sent = 0
    try:
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            for _, data in fz.datagrams(20):
                target.sink.sendto(data, target.address)
                sent += 1
            time.sleep(0.004)                    # about 5 000 datagrams a second
        thread.join(5.0)
        res = target.finish()
        assert not thread.is_alive() and errors == []
        assert res.datagrams_received == sent > 5000
        assert comp.stats.ticks > (150 if trigger == "deadline" else 50)
        assert comp.link.stats.bad_data > 1000 and sum(comp.telemetry.rejected.values()) > 1000
        assert res.states == {State.WAITING} and comp.link.stats.sent_setpoints == 0 and res.wire_setpoints == 0
    finally:
        comp.stop()
        thread.join(5.0)
        target.close()


def test_fuzz_from_another_address_never_reaches_the_parser():
    """The udpout link is connected to the autopilot: datagrams from any other address are dropped unread."""
    target = fuzz.FuzzTarget()
    fz = fuzz.Fuzzer(15, types=TYPES)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
            for _, data in fz.datagrams(2000):
                other.sendto(data, target.address)
        target.feed([])
        time.sleep(0.05)
        target.comp.tick()
        assert target.result.datagrams_received == 0 and target.comp.link.stats.received == 0
    finally:
        target.close()


def test_a_truncated_datagram_does_not_cost_the_next_valid_frame():
    """Regression: pymavlink parses UDP as one byte stream, so a broken frame swallowed the next datagram."""
    target = fuzz.FuzzTarget()
    fz = fuzz.Fuzzer(17)
    try:
        good = [fz.valid_frame(kind="LOCAL_POSITION_NED") for _ in range(3)]
        target.feed([good[0][:20], good[1], good[2]])
        ls = target.comp.link.stats                  # (parsed: whether their values are valid is not the point)
        assert ls.by_type.get("LOCAL_POSITION_NED", 0) == 2 and ls.bad_data == 1
    finally:
        target.close()


def test_with_signing_unsigned_fuzz_is_all_dropped(tmp_path):
    key = tmp_path / "key"
    key.write_text("ab" * 32)
    key.chmod(0o600)
    target, res, _ = _fuzz("mixed", 10_000, seed=16, overrides={"link.signing_key_file": str(key)})
    try:
        _assert_invariants(target, res)
        ls, tel = target.comp.link.stats, target.comp.telemetry
        assert ls.rejected_unsigned > 0.2 * 10_000
        assert not tel.accepted and res.states == {State.WAITING} and ls.sent_setpoints == 0
    finally:
        target.close()
