"""The companion on simulated time: its core and shell against the simulated autopilot, in memory.

``simflight.SimFlight`` runs the SITL's vehicle and the companion on one fake clock with real MAVLink
frames between them (no sockets, no sleeps), so each case flies its seconds of simulated time exactly
as over a link, in less wall time and without the host's stalls. Engage, hold, the autopilot's own
failsafe, a lossy link, pose loss, preset and reference changes from every source, the search, the
AoA fallback, the parameter protocol, the run summary, and commands from another thread while ticks
run. The link itself (UDP, serial, signing, garbage) is tested in test_runtime, test_fuzz and
test_security.
"""

from __future__ import annotations

import math
import sys
import threading
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from saos_companion.control.presets import FLYABLE_PRESETS, preset_flags
from saos_companion.runtime.mavparams import PARAMS
from saos_companion.runtime.operator import MoveReference
from saos_companion.runtime.summary import summarise
from saos_companion.runtime.supervisor import State
from saos_companion.runtime.view import handle_key

from simflight import GroundStation, SimFlight


def _fly_engaged(f: SimFlight, within_s: float = 6.0) -> None:
    assert f.run(within_s, until=lambda: f.engaged), [e.text for e in f.comp.events]


@pytest.mark.parametrize("flavour, plant_model", [("px4", "point_mass"), ("ardupilot", "point_mass"),
                                                  ("px4", "sixdof"), ("ardupilot", "sixdof")])
def test_companion_engages_and_holds_the_reference(flavour, plant_model):
    f = SimFlight(flavour, sitl={"plant_model": plant_model})
    _fly_engaged(f)
    assert f.vehicle.mode == f.sitl.flavour.accepting_mode and f.vehicle.flying_setpoint
    if plant_model == "sixdof":     # the rigid body flown by the flavour's own yaw logic
        assert f.vehicle.plant.autopilot.p.yaw_mode == ("coordinated" if flavour == "px4" else "rudder_mix")
    accepted = f.vehicle.setpoints_accepted
    f.run(6.0)
    # the 6-DOF's PX4-like pitch loop lags the command by ~0.1 deg, and at zero throttle that drifts it
    # along the arc by a few cm/s (docs/fidelity.md): here the test is that the MAVLink path flies it
    assert f.engaged and f.error_m() < (0.1 if plant_model == "point_mass" else 0.3)
    assert f.vehicle.setpoints_accepted - accepted == pytest.approx(600, abs=2)     # every tick, 100 Hz
    ls = f.comp.link.stats
    assert ls.bad_data == 0 and not f.comp.telemetry.rejected and ls.sequence_gaps == 0


@pytest.mark.parametrize("flavour, plant_model", [("px4", "point_mass"), ("ardupilot", "sixdof")])
def test_the_successor_hovers_over_mavlink_without_a_failsafe(flavour, plant_model):
    """SAOS-F flown by the companion against the simulated autopilot (10 s here; both flavours on both
    plants for 5 minutes each in bench/hover.py): engaged throughout, no failsafe, a setpoint every tick,
    near its reference."""
    f = SimFlight(flavour, sitl={"plant_model": plant_model}, companion={"preset": "SAOS-F"})
    _fly_engaged(f)
    accepted = f.vehicle.setpoints_accepted
    f.run(10.0)
    assert f.engaged and f.comp.preset == "SAOS-F"
    assert not any(e.transition is not None and e.transition.after == State.FAILSAFE for e in f.comp.events)
    assert f.vehicle.setpoints_accepted - accepted == pytest.approx(1000, abs=3)
    assert f.error_m() < (0.3 if plant_model == "point_mass" else 0.4)


@pytest.mark.parametrize("flavour, timeout_s", [("px4", 1.0), ("ardupilot", 3.0)])
def test_when_setpoints_stop_the_autopilot_failsafe_takes_over(flavour, timeout_s):
    f = SimFlight(flavour)
    assert f.run(6.0, until=lambda: f.vehicle.flying_setpoint)
    f.run(1.0)
    f.companion_alive = False                        # the companion dies: no more setpoints
    t_stop = f.vehicle.t
    assert f.run(timeout_s + 1.0, until=lambda: not f.vehicle.flying_setpoint)
    took_over = f.vehicle.t - t_stop
    assert timeout_s - 0.02 <= took_over <= timeout_s + 0.02     # the last setpoint came one tick before
    assert f.vehicle.mode == ("HOLD" if flavour == "px4" else "GUIDED")   # ArduPlane stays in GUIDED, axes revert
    f.run(2.0)                                       # the autopilot's own hold keeps it flying
    assert f.error_m() < 0.4


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_holds_with_packet_loss_and_jitter(flavour):
    f = SimFlight(flavour, sitl={"faults.loss_pct": 20.0, "faults.jitter_ms": 30.0},
                  companion={"safety.telemetry_timeout_s": 0.25, "safety.pose_timeout_s": 0.25})
    # a lossy link can swallow the first heartbeat, mode requests and the heartbeat that reports the mode
    _fly_engaged(f, 15.0)
    f.run(8.0)
    assert f.engaged and f.error_m() < 0.15, [f"{e.t_s:.2f} {e.text}" for e in f.comp.events]
    assert not f.comp.recorder.failsafes
    dropped = f.sitl.ports[0].stats.dropped_out
    assert dropped > 1000
    assert 0.9 * dropped < f.comp.link.stats.sequence_gaps < 1.1 * dropped     # the gaps are the losses


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_pose_loss_stops_setpoints_within_two_periods_of_the_timeout(flavour):
    f = SimFlight(flavour, sitl={"faults.pose_dropout_s": [5.0, 3.0]})
    _fly_engaged(f, 5.0)
    assert f.run(6.0, until=lambda: f.comp.supervisor.state == State.FAILSAFE), f.comp.events
    f.run(0.3)
    comp = f.comp
    last_pose = comp.telemetry.pose.t_ns
    after = [r.t_ns for r in f.records if r.setpoint is not None and r.t_ns > last_pose]
    assert after and max(after) - last_pose <= comp.cfg.safety.pose_timeout_s * 1e9 + 2 * comp.period_ns
    assert "pose stale" in comp.supervisor.reason
    (fs,) = comp.recorder.failsafes                  # one typed transition, a warning
    assert fs.transition.before == State.ENGAGED and fs.level == "warning"
    assert len(f.setpoints()) == comp.link.stats.sent_setpoints == sum(r.setpoint is not None for r in f.records)


def test_preset_and_reference_from_rc_ground_station_parameter_and_keyboard():
    f = SimFlight("px4", companion={"switch.rc_reference_channel": 7})
    comp, cfg = f.comp, f.cfg
    _fly_engaged(f)
    comp.set_preset("BASE", "test")
    f.sitl.set_rc(6, 1500)
    f.run(0.5)
    f.sitl.set_rc(6, 1900)                                          # the pilot flips the switch up
    assert f.run(1.0, until=lambda: comp.preset == "SAOS")
    f.sitl.set_rc(6, 1100)
    assert f.run(1.0, until=lambda: comp.preset == "BASE")
    gcs = GroundStation(f)
    gcs.command(mav.MAV_CMD_USER_1, 3)                               # index 3 = AOS-E
    f.run(0.05)
    (ack,) = gcs.replies("COMMAND_ACK")
    assert ack.command == mav.MAV_CMD_USER_1 and ack.result == mav.MAV_RESULT_ACCEPTED and comp.preset == "AOS-E"
    assert (ack.target_system, ack.target_component) == (255, 190)
    gcs.param_set("SAOS_PRESET", 5.0)
    f.run(0.05)
    (pv,) = gcs.replies("PARAM_VALUE")
    assert pv.param_id == "SAOS_PRESET" and pv.param_value == 5.0 and comp.preset == "AOS-E-SW"
    handle_key(comp, "2")                       # the keyboard's thread posts; the next tick applies it
    f.run(0.02)
    assert comp.preset == "AOS-A"
    gcs.command(mav.MAV_CMD_USER_1, 6)                               # index 6 = the successor, SAOS-F
    f.run(0.05)
    assert gcs.replies("COMMAND_ACK")[-1].result == mav.MAV_RESULT_ACCEPTED and comp.preset == "SAOS-F"
    assert comp.ctrl.feature_flags() == preset_flags("SAOS-F")
    handle_key(comp, "2")
    f.run(0.02)
    handle_key(comp, "7")
    f.run(0.02)
    assert comp.preset == "SAOS-F"
    sources = [e.source for e in comp.events if "preset" in e.text]
    assert {"rc6", "mavlink", "mavlink-param", "keyboard"} <= set(sources)
    # the reference moves by the same routes: ground-station command, parameter, RC switch, keyboard
    gcs.command(mav.MAV_CMD_USER_2, 1.2, math.nan, math.nan)
    f.run(0.05)
    assert gcs.replies("COMMAND_ACK")[-1].command == mav.MAV_CMD_USER_2
    assert comp.ref.position_ned_m == pytest.approx((1.2, 0.0, cfg.reference_ned_m[2]))
    gcs.param_set("SAOS_REF_Y", 0.1)
    f.run(0.05)
    assert gcs.replies("PARAM_VALUE")[-1].param_id == "SAOS_REF_Y"
    assert comp.ref.position_ned_m[1] == pytest.approx(0.1)
    f.sitl.set_rc(7, 1500)
    f.run(0.5)
    f.sitl.set_rc(7, 1900)                                          # high band: 0.2 m up from the configured one
    assert f.run(1.0, until=lambda: comp.ref.position_ned_m[2] == pytest.approx(cfg.reference_ned_m[2] - 0.2))
    handle_key(comp, "w")
    f.run(0.02)
    assert comp.ref.position_ned_m[0] == pytest.approx(cfg.reference_ned_m[0] + 0.1)
    assert {"mavlink", "mavlink-param", "rc7", "keyboard"} <= {e.source for e in comp.events if "reference" in e.text}
    # a reference outside the flight box is refused, said so as a warning, and denied to the sender
    gcs.command(mav.MAV_CMD_USER_2, 10.0, 0.0, -2.0)
    f.run(0.05)
    assert gcs.replies("COMMAND_ACK")[-1].result == mav.MAV_RESULT_DENIED
    assert comp.events[-1].level == "warning" and "outside the flight box" in comp.events[-1].text
    # every step flew the reference and the preset in force at its tick, as the record says
    for r in f.records:
        if r.output is not None:
            assert list(r.output.record.position_error_m) == pytest.approx(
                [a - b for a, b in zip(r.reference_ned_m, r.input.position_ned_m)], abs=1e-9)
    assert f.engaged


def test_parameter_protocol_lists_reads_and_sets_the_declared_parameters():
    f = SimFlight("ardupilot", engage=False)
    gcs = GroundStation(f)
    f.run(0.5)
    gcs.send(gcs.enc.param_request_list_encode(1, 191))
    f.run(0.05)
    values = gcs.replies("PARAM_VALUE")
    assert [v.param_id for v in values] == [p.name for p in PARAMS]
    assert [v.param_index for v in values] == list(range(len(PARAMS))) and {v.param_count for v in values} == {4}
    preset = "AOS-E-SW" if f.comp.preset == "SAOS" else f.comp.preset          # SAOS is AOS-E-SW
    assert values[0].param_value == FLYABLE_PRESETS.index(preset)
    assert [v.param_value for v in values[1:]] == pytest.approx(f.cfg.reference_ned_m)
    gcs.send(gcs.enc.param_request_read_encode(1, 191, b"SAOS_REF_Z", -1))      # by name
    gcs.send(gcs.enc.param_request_read_encode(1, 191, b"", 1))                 # by index
    gcs.send(gcs.enc.param_request_read_encode(1, 191, b"NOT_OURS", -1))        # not ours: no answer
    gcs.param_set("NOT_OURS", 1.0)
    f.run(0.05)
    assert [v.param_id for v in gcs.replies("PARAM_VALUE")[len(values):]] == ["SAOS_REF_Z", "SAOS_REF_X"]
    gcs.param_set("SAOS_PRESET", 2.5)            # not an index: refused, the value in force is the answer
    f.run(0.05)
    assert gcs.replies("PARAM_VALUE")[-1].param_value == FLYABLE_PRESETS.index(preset)
    assert "refused preset index" in f.comp.events[-1].text


def test_search_started_paused_and_reset_in_flight_and_its_moves_are_events():
    """From a reference in too little updraft, the search (started by a ground-station command) moves the
    reference; keyboard pauses it, the RC switch restarts it, MAV_CMD_USER_3 -1 resets it."""
    start = (-1.0, 0.0, -2.1)
    f = SimFlight("px4", companion={"switch.rc_search_channel": 8, "reference_ned_m": list(start)},
                  sitl={"start_ned_m": list(start)})
    comp = f.comp
    _fly_engaged(f)
    gcs = GroundStation(f)
    gcs.command(mav.MAV_CMD_USER_3, 1)
    f.run(0.05)
    assert gcs.replies("COMMAND_ACK")[-1].result == mav.MAV_RESULT_ACCEPTED
    assert f.run(25.0, until=lambda: any(e.source == "search" for e in comp.events)), comp.events
    moved = comp.ref.position_ned_m
    assert moved != start
    updates = [r for r in f.records if r.search_updated]
    assert updates and all(r.search.reference_ned_m == r.reference_ned_m for r in updates)
    handle_key(comp, "g")
    f.run(0.02)
    assert comp.search.names() == ["paused"]
    f.sitl.set_rc(8, 1100)
    f.run(0.4)
    f.sitl.set_rc(8, 1900)                       # switch up: start again
    assert f.run(1.0, until=lambda: comp.search.names() == ["running"])
    gcs.command(mav.MAV_CMD_USER_3, -1)
    assert f.run(1.0, until=lambda: comp.search.names() == ["idle"])
    assert comp.ref.position_ned_m == pytest.approx(start)
    gcs.command(mav.MAV_CMD_USER_3, 7)           # no such action: denied
    f.run(0.05)
    assert gcs.replies("COMMAND_ACK")[-1].result == mav.MAV_RESULT_DENIED
    assert {"mavlink", "keyboard", "rc8"} <= {e.source for e in comp.events if e.text.startswith("search")}


def test_saos_flies_through_an_aoa_dropout_on_the_pitch_model():
    """The AoA stream stops for 5 s mid-flight: not a failsafe; SAOS falls back to BASE's lift model
    and keeps the hover (regression: it rolled over within 1.5 s)."""
    f = SimFlight("px4", sitl={"faults.aoa_dropout_s": [5.0, 5.0]}, companion={"preset": "SAOS"})
    _fly_engaged(f, 5.0)
    worst = 0.0
    while f.t_s < 11.0:
        f.run(0.05)
        worst = max(worst, f.error_m())
    assert f.engaged and not f.comp.recorder.failsafes and worst < 0.15
    fallback = [r for r in f.records if r.input is not None and not r.input.aoa_valid and r.t_s > 5.5]
    assert len(fallback) > 400                       # the dropout (5..10 s) was flown through on the pitch model


def test_summary_error_is_measured_against_the_reference_in_force_at_each_tick():
    f = SimFlight("px4")
    _fly_engaged(f)
    f.run(6.0)
    f.comp.post(MoveReference((0.0, 0.0, -0.2), "test", relative=True))      # 0.2 m up, mid-flight
    f.run(6.0)
    final = np.array(f.comp.ref.position_ned_m)
    settle = 3.0
    (saos,) = summarise(f.comp, settle_s=settle)["presets"]
    samples = list(f.comp.samples)
    rows = [s for s in samples if s.state == "ENGAGED" and s.sent and s.t_s - samples[0].t_s >= settle]
    pos = np.array([s.position for s in rows])
    in_force = np.array([s.reference for s in rows])
    assert saos.mean_error_m == pytest.approx(np.linalg.norm(pos - in_force, axis=1).mean(), rel=1e-9)
    assert saos.mean_error_m < 0.08, saos
    # against the final reference alone, the six seconds before the move would count as 20 cm off
    assert np.linalg.norm(pos - final, axis=1).mean() > max(0.1, 2 * saos.mean_error_m)


def test_summary_from_the_rings_columns_matches_one_sample_at_a_time_after_the_ring_wrapped():
    """The summary reads the sample ring's columns (no object per tick); written out here one sample at a
    time from the ring's own iterator, over a flight with a preset switch and a reference move, on a
    ring too small for the flight (it wrapped: the oldest samples are gone)."""
    from saos_companion.runtime.history import SampleRing
    from saos_companion.runtime.operator import SetPreset
    f = SimFlight("px4")
    f.comp.recorder.samples = SampleRing(900)
    _fly_engaged(f)
    f.run(4.0)
    f.comp.post(SetPreset("BASE", "test"))
    f.run(3.0)
    f.comp.post(MoveReference((0.0, 0.0, -0.1), "test", relative=True))
    f.run(3.0)
    settle = 1.0
    samples = list(f.comp.samples)
    assert len(samples) == 900 and f.ticks > 1000
    groups: dict = {}
    switch_t, last = -math.inf, None
    for s in samples:
        if s.preset != last:
            switch_t, last = s.t_s, s.preset
        if s.state == "ENGAGED" and s.sent and s.position is not None and s.t_s - switch_t >= settle:
            groups.setdefault(s.preset, []).append(s)
    got = summarise(f.comp, settle_s=settle)
    assert [p.preset for p in got["presets"]] == list(groups) and len(groups) == 2
    for p in got["presets"]:
        rows = groups[p.preset]
        pos, ref = np.array([r.position for r in rows]), np.array([r.reference for r in rows])
        assert p.seconds == pytest.approx(len(rows) / f.comp.aircraft.controller.rate_hz, rel=1e-12)
        assert p.position_std_m == pytest.approx(float(np.sqrt(pos.var(axis=0).sum())), rel=1e-12)
        assert p.mean_error_m == pytest.approx(float(np.linalg.norm(pos - ref, axis=1).mean()), rel=1e-12)
        assert p.mean_throttle == pytest.approx(float(np.mean([r.throttle for r in rows])), rel=1e-12, abs=1e-15)
        modes = [r.mode for r in rows]
        assert p.allocation_share == pytest.approx({m: modes.count(m) / len(rows) for m in dict.fromkeys(modes)})
    states = [s.state for s in samples]
    assert got["states_s"] == pytest.approx({k: states.count(k) / f.comp.aircraft.controller.rate_hz for k in dict.fromkeys(states)})


def test_failsafes_are_counted_from_typed_transitions_not_from_text():
    f = SimFlight("px4", sitl={"faults.pose_dropout_s": [4.0, 1.0]},
                  companion={"engage.reengage": True, "safety.failsafe_action": "hold"})
    _fly_engaged(f)
    f.run(5.0)
    s = summarise(f.comp)
    transitions = [e.transition for e in f.comp.events if e.transition is not None]
    assert len(s["failsafes"]) == sum(t.after == State.FAILSAFE for t in transitions) >= 1
    assert all(e.level == "warning" for e in s["failsafes"])
    # hold: the companion asked for the fallback mode, by the flavour's own encoding of DO_SET_MODE
    hold = [m for m in f.sent if m.get_type() == "COMMAND_LONG" and m.command == mav.MAV_CMD_DO_SET_MODE
            and (int(m.param2) << 16 | int(m.param3) << 24) == f.sitl.flavour.modes["HOLD"]]
    assert hold and any("requested HOLD" in e.text for e in f.comp.events)


def test_commands_from_other_threads_while_ticks_run_never_tear_the_state():
    """A keyboard thread hammers preset and reference keys while the loop thread ticks: every tick's
    controller flies the flags of the preset it records and the reference it records, and every key is
    applied exactly once, in order."""
    f = SimFlight("ardupilot")
    _fly_engaged(f)
    comp = f.comp
    keys = [k for i in range(300) for k in ("246"[i % 3], "wsadrf"[i % 6])]
    done = threading.Event()
    seen: list = []

    def keyboard():
        for k in keys:
            handle_key(comp, k)
            time.sleep(0.0003)                           # a fast typist: keys spread over many ticks
        done.set()
    switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-5)                          # switch threads as often as the interpreter can
    try:
        typist = threading.Thread(target=keyboard)
        typist.start()
        while not done.is_set() or len(comp.queue):
            f.step()
            r = f.records[-1] if f.records else None
            if r is not None and r.output is not None and (not seen or seen[-1][0] is not r):
                seen.append((r, comp.ctrl.feature_flags()))
        typist.join()
    finally:
        sys.setswitchinterval(switch)
    f.run(0.02)
    assert len(seen) > 50
    for r, flags in seen:
        assert flags == preset_flags(r.preset)
        assert list(r.output.record.position_error_m) == pytest.approx(
            [a - b for a, b in zip(r.reference_ned_m, r.input.position_ned_m)], abs=1e-9)
    presets = [e.text.split()[-1] for e in comp.events if e.source == "keyboard" and e.text.startswith("preset")]
    wanted = [FLYABLE_PRESETS[int(k) - 1] for k in keys if k.isdigit()]
    assert presets == [p for i, p in enumerate(wanted) if p != (wanted[i - 1] if i else None)]
    moves = [e for e in comp.events if e.source == "keyboard" and e.text.startswith("reference")]
    assert len(moves) == sum(not k.isdigit() for k in keys)
    # the moves are relative steps that cancel in pairs (w/s, a/d, r/f: 50 of each): back where it began
    assert comp.ref.position_ned_m == pytest.approx(f.cfg.reference_ned_m, abs=1e-9)
    assert f.engaged
