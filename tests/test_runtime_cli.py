"""`saos demo`, `saos sitl` and `saos run` as a user starts them: subprocesses, signals, bad input."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from saos_companion.cli import main
from saos_companion.config import resolve_config_path
from saos_companion.runtime.config import load_companion_config
from saos_companion.runtime.commands import free_udp_port

SAOS = [sys.executable, "-m", "saos_companion.cli"]
# the flight path as a companion computer without the simulator runs it (an import of sitl fails)
SAOS_WITHOUT_SITL = [sys.executable, str(Path(__file__).with_name("without_sitl.py"))]


def test_demo_flies_base_then_the_successor_and_reports(tmp_path, capsys):
    """BASE then SAOS-F (the wheel check in .ci/ flies the default BASE then SAOS)."""
    done = subprocess.run(SAOS + ["demo", "--duration", "13", "--no-log", "--presets", "BASE,SAOS-F"],
                          capture_output=True, text=True, timeout=90)
    assert done.returncode == 0, done.stderr
    text = done.stdout
    assert "ENGAGING -> ENGAGED" in text and "preset BASE -> SAOS-F" in text
    table = text.split("hover per preset")[1]
    assert "BASE" in table and "SAOS-F" in table and "failsafes: 0" in text
    assert "Traceback" not in done.stderr
    from saos_companion.cli import main
    assert main(["demo", "--presets", "BASE"]) == 2
    assert capsys.readouterr().err.strip().startswith("--presets BASE: expected two of")


def test_run_stops_cleanly_on_sigterm_and_the_log_closes(tmp_path):
    port = free_udp_port()
    sitl = subprocess.Popen(SAOS + ["sitl", "--port", str(port), "--local-port", "0", "--gcs-port", "0", "--quiet", "--duration", "60"])
    run = None
    try:
        # two processes on one (virtual) machine that freezes for ~0.1 s now and then: the staleness
        # checks get the demo's room (0.25 s; the default 0.1 s is for a companion computer)
        config = tmp_path / "companion.yaml"
        default = resolve_config_path("default", "companion").read_text()
        config.write_text(default.replace("telemetry_timeout_s: 0.1", "telemetry_timeout_s: 0.25")
                          .replace("pose_timeout_s: 0.1", "pose_timeout_s: 0.25"))
        assert load_companion_config(config).safety.pose_timeout_s == 0.25
        err_path = tmp_path / "stderr.txt"
        with open(err_path, "w") as err_file:
            run = subprocess.Popen(SAOS_WITHOUT_SITL + ["run", "--config", str(config),
                                                        "--connection", f"udpin:127.0.0.1:{port}",
                                           "--engage", "request", "--engage-now", "--no-view",
                                           "--log-dir", str(tmp_path)],
                                   stdout=subprocess.PIPE, stderr=err_file, text=True,
                                   env={**os.environ, "PYTHONUNBUFFERED": "1"})
            lines: list[str] = []
            reader = threading.Thread(target=lambda: lines.extend(run.stdout), daemon=True)
            reader.start()
            # start-up (imports, the SITL's first telemetry) takes 2 s here and more on a loaded machine:
            # stop it once it flies, not after a fixed time
            end = time.monotonic() + 30.0
            while time.monotonic() < end and not any("-> ENGAGED" in line for line in lines):
                time.sleep(0.05)
            time.sleep(1.0)                                   # a second of flight with the log open
            run.send_signal(signal.SIGTERM)
            run.wait(timeout=10)
            reader.join(timeout=5)
        out, err = "".join(lines), err_path.read_text()
        assert run.returncode == 0, err
        assert "ENGAGED" in out and "hover per preset" in out and "Traceback" not in err
        from saos_companion.flightlog.reader import open_log
        log_path = next(tmp_path.glob("*.mcap"))
        log = open_log(log_path)
        assert not log.truncated and log.topic("/control/setpoint")      # closed with its summary
        summary = subprocess.run(SAOS_WITHOUT_SITL + ["log", "summary", str(log_path)], capture_output=True,
                                 text=True, timeout=60)
        assert summary.returncode == 0 and "ENGAGED" in summary.stdout, summary.stderr
    finally:
        if run is not None and run.poll() is None:           # it did not stop on SIGTERM: do not leave it
            run.kill()
            run.wait(timeout=5)
        sitl.terminate()
        sitl.wait(timeout=5)


def test_bad_connection_string_is_one_line(capsys):
    assert main(["run", "--connection", "/dev/does-not-exist", "--duration", "1", "--no-view", "--no-log"]) == 2
    err = capsys.readouterr().err
    assert "cannot open '/dev/does-not-exist'" in err and len(err.strip().splitlines()) == 1


def test_sitl_port_in_use_is_one_line(capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        assert main(["sitl", "--local-port", str(port), "--gcs-port", "0", "--duration", "1", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"cannot open UDP port {port} on 127.0.0.1 (companion link)" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_sitl_bad_dropout_and_flavour(capsys):
    assert main(["sitl", "--pose-dropout", "soon", "--quiet"]) == 2
    assert "START:DURATION" in capsys.readouterr().err
