"""MCAP flight logs: every channel read back, payloads valid against their schemas, crash safety,
truncation, recovery, and `saos log` on what a SITL flight wrote."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import jsonschema
import numpy as np
import pytest

from saos_companion.cli import main
from saos_companion.flightlog import inspect
from saos_companion.flightlog.reader import open_log
from saos_companion.flightlog.writer import FlightLog
from saos_companion.params import ConfigError
from saos_companion.runtime.commands import free_udp_port, open_flight_log

from simflight import SimFlight

SAOS = [sys.executable, "-m", "saos_companion.cli"]
EXPECTED = {"/pose", "/tf", "/log", "/state/input", "/control/step", "/control/setpoint", "/supervisor",
            "/loop/timing", "/mavlink/in/HEARTBEAT", "/mavlink/in/ATTITUDE_QUATERNION",
            "/mavlink/in/LOCAL_POSITION_NED", "/mavlink/in/HIGHRES_IMU", "/mavlink/in/VFR_HUD",
            "/mavlink/in/NAMED_VALUE_FLOAT", "/mavlink/in/COMMAND_ACK", "/mavlink/out/SET_ATTITUDE_TARGET",
            "/mavlink/out/HEARTBEAT", "/mavlink/out/COMMAND_LONG"}


@pytest.fixture(scope="module")
def flight_log(tmp_path_factory):
    """A 14 s SITL flight (simulated time) with a preset switch at 8 s and the pose lost at 12 s (a failsafe)."""
    folder = tmp_path_factory.mktemp("logs")
    from rich.console import Console
    f = SimFlight("px4", sitl={"faults.pose_dropout_s": [12.0, 5.0]},
                  companion={"preset": "BASE", "log.directory": str(folder)},
                  log=lambda cfg: open_flight_log(cfg, "default", Console(file=open(os.devnull, "w"))))
    f.run(8.0)
    f.comp.set_preset("SAOS", "test")          # as a timer thread would: posted, applied at the next tick
    f.run(6.0)
    f.comp.close()
    f.log.close()
    return f.log.path, f.comp


def test_every_channel_is_written_and_read_back(flight_log):
    path, comp = flight_log
    log = open_log(path)
    assert not log.truncated and EXPECTED <= set(log.topics())
    assert {"foxglove", "build", "flight"} <= set(log.metadata) and log.metadata["foxglove"]["deviceName"] == "eclipson_c"
    assert set(log.attachments) == {"companion.yaml", "aircraft.yaml"}
    assert b"reference_ned_m" in log.attachments["companion.yaml"][1]
    assert len(log.topic("/control/setpoint")) == comp.link.stats.sent_setpoints
    assert len(log.topic("/mavlink/out/SET_ATTITUDE_TARGET")) == comp.link.stats.sent_setpoints
    assert len(log.topic("/mavlink/in/HIGHRES_IMU")) == comp.link.stats.by_type["HIGHRES_IMU"]
    times = [m.log_time_ns for m in log.messages]
    assert times == sorted(times)


def test_payloads_validate_against_their_schemas(flight_log):
    log = open_log(flight_log[0])
    validators = {name: jsonschema.Draft202012Validator(json.loads(text)) for name, text in log.schemas.items()}
    seen = set()
    for m in log.messages:
        validators[m.schema].validate(m.data)
        seen.add(m.schema)
    assert {"foxglove.PoseInFrame", "foxglove.FrameTransforms", "foxglove.Log", "saos.StepRecord"} <= seen
    with pytest.raises(jsonschema.ValidationError):        # and the schemas do reject a wrong payload
        validators["foxglove.PoseInFrame"].validate({"timestamp": {"sec": 1, "nsec": 0}, "frame_id": "ned"})


def test_summary_tells_what_happened_in_the_flight(flight_log, capsys):
    path, comp = flight_log
    s = inspect.summarise(open_log(path))
    presets = [iv.preset for iv in s["intervals"]]
    assert presets[:2] == ["BASE", "SAOS"]
    assert all(iv.mean_error_m < 0.15 and iv.mean_throttle < 0.05 for iv in s["intervals"][:2])
    assert len(s["failsafes"]) == 1 and "pose stale" in s["failsafes"][0][1]
    assert s["states_s"]["ENGAGED"] > 6.0 and s["modes_s"].get("reduced-yz", 0) > 0
    assert main(["log", "summary", str(path)]) == 0
    text = capsys.readouterr().out
    assert "/control/step" in text and "failsafes: 1" in text and "SAOS" in text


def test_plot_and_export(flight_log, tmp_path):
    path, _ = flight_log
    assert main(["log", "plot", str(path), "--out", str(tmp_path / "f.png")]) == 0
    assert (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG" and (tmp_path / "f_trajectory.png").exists()
    assert main(["log", "export", str(path), "--out", str(tmp_path / "csv")]) == 0
    rows = (tmp_path / "csv" / "control__setpoint.csv").read_text().splitlines()
    assert rows[0].startswith("log_time_s,q.0,q.1") and len(rows) > 100


def test_truncated_anywhere_the_inspector_still_answers(flight_log, tmp_path, capsys):
    data = flight_log[0].read_bytes()
    rng = np.random.default_rng(1)
    counts = []
    for cut in sorted(rng.integers(8, len(data), 10)):
        f = tmp_path / f"cut{cut}.mcap"
        f.write_bytes(data[:cut])
        log = open_log(f)
        counts.append(len(log.messages))
        inspect.summarise(log)
        inspect.export_csv(log, tmp_path / "x")
        assert log.truncated or cut == len(data)
    assert counts == sorted(counts) and counts[-1] > 0
    short = tmp_path / "short.mcap"
    short.write_bytes(data[:5])
    assert main(["log", "summary", str(short)]) == 2
    assert "not an MCAP file" in capsys.readouterr().err
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap at all")
    with pytest.raises(ConfigError, match="not an MCAP file"):
        open_log(bad)
    assert main(["log", "summary", str(tmp_path / "missing.mcap")]) == 2


def test_sigkill_mid_flight_loses_at_most_a_second_and_recover_completes_it(tmp_path, capsys):
    port = free_udp_port()
    sitl = subprocess.Popen(SAOS + ["sitl", "--port", str(port), "--local-port", "0", "--gcs-port", "0", "--quiet", "--duration", "60"])
    try:
        run = subprocess.Popen(SAOS + ["run", "--connection", f"udpin:127.0.0.1:{port}", "--engage", "request",
                                       "--engage-now", "--no-view", "--log-dir", str(tmp_path)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(7.0)
        killed_ns = time.time_ns()
        run.send_signal(signal.SIGKILL)
        run.wait(timeout=5)
    finally:
        sitl.terminate()
        sitl.wait(timeout=5)
    path = next(tmp_path.glob("*.mcap"))
    log = open_log(path)
    assert log.truncated
    last = max(m.log_time_ns for m in log.messages)
    assert (killed_ns - last) / 1e9 <= 1.1
    assert log.topic("/control/setpoint") and "flight" in log.metadata and "companion.yaml" in log.attachments
    assert main(["log", "recover", str(path), "--out", str(tmp_path / "fixed.mcap")]) == 0
    fixed = open_log(tmp_path / "fixed.mcap")
    assert not fixed.truncated and len(fixed.messages) == len(log.messages)
    assert set(fixed.attachments) == set(log.attachments) and fixed.metadata["flight"] == log.metadata["flight"]


def test_writer_never_blocks_and_counts_drops(tmp_path):
    log = FlightLog(tmp_path / "d.mcap", queue_size=10)
    t0 = time.perf_counter()
    for i in range(5000):
        log.log("/loop/timing", {"period_error_us": 1.0, "step_us": 2.0, "ticks": i, "overruns": 0, "log_dropped": 0})
    assert time.perf_counter() - t0 < 1.0
    log.close()
    back = open_log(tmp_path / "d.mcap")
    assert log.dropped > 0 and len(back.topic("/loop/timing")) + log.dropped == 5000
    reports = [m.data["message"] for m in back.topic("/log") if "dropped" in m.data["message"]]
    assert sum(int(r.split(": ")[1].split()[0]) for r in reports) == log.dropped


def test_nan_is_logged_as_null(tmp_path):
    log = FlightLog(tmp_path / "n.mcap")
    log.log("/loop/timing", {"period_error_us": float("nan"), "step_us": np.float64(3.0), "ticks": np.int64(4),
                             "overruns": 0, "log_dropped": 0})
    log.close()
    (m,) = open_log(tmp_path / "n.mcap").topic("/loop/timing")
    assert m.data["period_error_us"] is None and m.data["step_us"] == 3.0 and m.data["ticks"] == 4


def test_sitl_truth_and_sweep_runs_log_in_the_same_format(tmp_path):
    assert main(["sitl", "--duration", "2", "--quiet", "--port", str(free_udp_port()), "--local-port", "0", "--gcs-port", "0",
                 "--log", str(tmp_path / "truth.mcap")]) == 0
    truth = open_log(tmp_path / "truth.mcap")
    assert {"/truth/state", "/truth/pose"} <= set(truth.topics()) and len(truth.topic("/truth/state")) > 80
    assert main(["sweep", "--refs", "2", "--duration", "12", "--presets", "BASE,SAOS", "--log-refs", "1",
                 "--out", str(tmp_path / "sw"), "--no-plots", "--workers", "1"]) == 0
    runs = sorted(p.name for p in (tmp_path / "sw").glob("run-*.mcap"))
    assert runs == ["run-BASE-ref1.mcap", "run-SAOS-yz-ref1.mcap"]
    r = open_log(tmp_path / "sw" / runs[0])
    assert r.metadata["run"]["preset"] == "BASE" and r.topic("/truth/state")


def test_a_long_flight_is_written_in_linked_parts_and_read_as_one(tmp_path, capsys):
    """Small parts (200 kB) so that a few seconds' worth of messages make several: each part is a complete,
    indexed MCAP file (read by the mcap library's own reader), and the flight reads back whole, in order,
    from any of its parts; a lost part is named and the rest still read."""
    from mcap.reader import make_reader
    log = FlightLog(tmp_path / "saos-flight-x.mcap", metadata={"flight": {"aircraft": "x"}},
                    attachments={"companion.yaml": ("application/yaml", b"rate_hz: 100\n")}, part_bytes=200_000)
    n = 20_000
    for i in range(n):
        log.log("/loop/timing", {"period_error_us": 1.0, "step_us": 2.0, "ticks": i, "overruns": 0, "log_dropped": 0},
                1_000_000 * i)
        if i % 1000 == 0:
            log.event(f"tick {i}", t_ns=1_000_000 * i)
    log.close()
    assert len(log.paths) >= 3 and [p.name for p in log.paths[1:3]] == ["saos-flight-x.part2.mcap",
                                                                        "saos-flight-x.part3.mcap"]
    for p in log.paths:
        with p.open("rb") as fh:
            summary = make_reader(fh).get_summary()
        assert summary is not None and summary.chunk_indexes and p.stat().st_size < 200_000 + 70_000
    for start in (log.paths[0], log.paths[1], log.paths[-1]):
        back = open_log(start)
        assert not back.truncated and back.parts == log.paths and not back.missing_parts
        assert [m.data["ticks"] for m in back.topic("/loop/timing")] == list(range(n))
        assert back.metadata["flight"] == {"aircraft": "x"} and "companion.yaml" in back.attachments
    assert main(["log", "summary", str(log.paths[1])]) == 0
    assert f"one flight in {len(log.paths)} parts" in capsys.readouterr().out
    log.paths[1].unlink()
    back = open_log(log.paths[0])
    assert back.missing_parts == [log.paths[1].name] and back.parts == log.paths[:1]
    assert 0 < len(back.topic("/loop/timing")) < n
