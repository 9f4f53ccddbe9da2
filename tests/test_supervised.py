"""The companion under a process supervisor, as systemd runs it (Type=notify, WatchdogSec,
Restart=on-failure): SIGKILL mid-flight, restart, hang. The supervisor here is a small harness
that speaks systemd's notify protocol over a real AF_UNIX socket; `saos sitl` and `saos run` are
real subprocesses talking UDP on loopback.

What must hold: the killed companion's log is readable up to at most 1 s before the kill; after
the restart it engages again only with fresh telemetry and the configured engage condition (PX4,
engage: auto — the pilot selects OFFBOARD); a brief stall costs no restart; a hung companion stops
pinging and gets restarted.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from saos_companion.flightlog.reader import open_log  # noqa: E402
from saos_companion.runtime.commands import free_udp_port  # noqa: E402
from saos_companion.runtime.flavours import FLAVOURS  # noqa: E402
from sitl.autopilot.gcs import ScriptedGcs  # noqa: E402

SAOS = [sys.executable, "-m", "saos_companion.cli"]
WATCHDOG_S = 1.5
RESTART_S = 0.5
PX4 = FLAVOURS["px4"]


class MiniSystemd:
    """Restart=on-failure, RestartSec, WatchdogSec and READY=1, for one service."""

    def __init__(self, cmd: list[str], workdir: Path):
        self.cmd, self.workdir = cmd, workdir
        self.sock_path = str(workdir / "notify.sock")
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(self.sock_path)
        self.sock.settimeout(0.05)
        self.instances: list[dict] = []
        self.watchdog_restarts = 0
        self.stop_event = threading.Event()
        self.lock = threading.Lock()
        self._start()
        self.thread = threading.Thread(target=self._supervise, daemon=True)
        self.thread.start()

    def _start(self) -> None:
        n = len(self.instances)
        out = open(self.workdir / f"stdout-{n}.txt", "w")
        env = {**os.environ, "NOTIFY_SOCKET": self.sock_path, "WATCHDOG_USEC": str(int(WATCHDOG_S * 1e6))}
        proc = subprocess.Popen(self.cmd, stdout=out, stderr=subprocess.STDOUT, env=env, cwd=self.workdir)
        self.instances.append({"proc": proc, "out": out, "started": time.monotonic(), "ready": None,
                               "last_ping": None, "pings": 0, "path": self.workdir / f"stdout-{n}.txt"})

    @property
    def current(self) -> dict:
        with self.lock:
            return self.instances[-1]

    def _supervise(self) -> None:
        while not self.stop_event.is_set():
            try:
                data = self.sock.recv(4096).decode()
            except socket.timeout:
                data = ""
            with self.lock:
                inst = self.instances[-1]
                now = time.monotonic()
                for line in data.splitlines():
                    if line == "READY=1" and inst["ready"] is None:
                        inst["ready"] = inst["last_ping"] = now
                    elif line == "WATCHDOG=1":
                        inst["last_ping"], inst["pings"] = now, inst["pings"] + 1
                proc = inst["proc"]
                hung = inst["last_ping"] is not None and now - inst["last_ping"] > WATCHDOG_S
                if hung:                                    # systemd: SIGABRT/SIGKILL, then restart
                    self.watchdog_restarts += 1
                    proc.kill()
                    proc.wait()
                if proc.poll() is not None and proc.returncode != 0 and not self.stop_event.is_set():
                    inst["out"].close()
                    time.sleep(RESTART_S)
                    self._start()

    def wait_ready(self, index: int, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self.lock:
                if len(self.instances) > index and self.instances[index]["ready"] is not None:
                    return True
            time.sleep(0.05)
        return False

    def output(self, index: int) -> str:
        return self.instances[index]["path"].read_text()

    def close(self) -> None:
        self.stop_event.set()
        self.thread.join()
        for inst in self.instances:
            if inst["proc"].poll() is None:
                inst["proc"].send_signal(signal.SIGCONT)
                inst["proc"].terminate()
                try:
                    inst["proc"].wait(timeout=10)
                except subprocess.TimeoutExpired:
                    inst["proc"].kill()
            inst["out"].close()
        self.sock.close()


def _wait(predicate, timeout: float, step=None) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        (step or (lambda: time.sleep(0.1)))()
    return False


def test_killed_restarted_and_hung_companion_under_a_supervisor(tmp_path):
    port, gcs_port = free_udp_port(), free_udp_port()
    sitl = subprocess.Popen(SAOS + ["sitl", "--port", str(port), "--local-port", "0", "--gcs-port", str(gcs_port),
                                    "--gcs-local-port", "0", "--quiet",
                                    "--duration", "120"])
    cfg = tmp_path / "companion.yaml"
    # two processes on a 2-core machine share it with the test: staleness timeouts with room (as `saos demo`)
    cfg.write_text(f"link:\n  connection: udpin:127.0.0.1:{port}\nengage:\n  mode: auto\n"
                   "safety:\n  telemetry_timeout_s: 0.25\n  pose_timeout_s: 0.25\n")
    logs = tmp_path / "logs"
    systemd = MiniSystemd(SAOS + ["run", "--config", str(cfg), "--no-view", "--log-dir", str(logs)], tmp_path)
    pilot = ScriptedGcs(gcs_port)
    try:
        assert systemd.wait_ready(0, 20.0), systemd.output(0)
        # engage: auto — the pilot's mode switch engages it
        assert _wait(lambda: "-> ENGAGED" in systemd.output(0), 15.0, lambda: (pilot.select("OFFBOARD"),
                                                                               pilot.poll(0.3))), systemd.output(0)
        pilot.poll(3.0)
        assert systemd.current["pings"] >= 3
        first = systemd.current["proc"]
        first.send_signal(signal.SIGKILL)
        killed_ns = time.time_ns()

        # restarted; PX4 left OFFBOARD when the setpoints stopped, so it must not engage by itself
        assert systemd.wait_ready(1, 20.0), systemd.output(1) if len(systemd.instances) > 1 else "no restart"
        pilot.poll(3.0)
        assert pilot.mode == PX4.fallback_mode
        second_out = systemd.output(1)
        assert "-> ENGAGED" not in second_out and "-> ENGAGING" in second_out   # PX4: streams, waits for the mode
        assert _wait(lambda: "-> ENGAGED" in systemd.output(1), 15.0, lambda: (pilot.select("OFFBOARD"),
                                                                               pilot.poll(0.3))), systemd.output(1)
        pilot.poll(1.0)

        # the killed run's log: readable, and it reaches to at most 1 s before the kill
        first_log, second_log = sorted(logs.glob("*.mcap"), key=lambda p: p.stat().st_mtime)[:2]
        log = open_log(first_log)
        assert log.truncated and log.topic("/control/setpoint")
        # a sync each second (FLUSH_S), plus what was still in the writer's queue: as test_flightlog
        assert (killed_ns - max(m.log_time_ns for m in log.messages)) / 1e9 <= 1.1

        # the restarted run: its first setpoint after fresh pose, attitude and IMU, all received after the kill
        log2 = open_log(second_log)
        first_sp = min(m.log_time_ns for m in log2.topic("/mavlink/out/SET_ATTITUDE_TARGET"))
        for kind in ("LOCAL_POSITION_NED", "ATTITUDE_QUATERNION", "HIGHRES_IMU"):
            got = [m.log_time_ns for m in log2.topic(f"/mavlink/in/{kind}")]
            assert got and killed_ns < min(got) < first_sp

        # a brief stall (the host freezes the process for 0.6 s, as this VM does now and then): no restart
        inst = systemd.current
        inst["proc"].send_signal(signal.SIGSTOP)
        time.sleep(0.6)
        inst["proc"].send_signal(signal.SIGCONT)
        pilot.poll(2.0)
        assert systemd.watchdog_restarts == 0 and systemd.current is inst and inst["proc"].poll() is None

        # a hang (SIGSTOP: the process exists, nothing runs): no pings, the supervisor restarts it
        systemd.current["proc"].send_signal(signal.SIGSTOP)
        assert systemd.wait_ready(2, WATCHDOG_S + 20.0)
        assert systemd.watchdog_restarts == 1
    finally:
        systemd.close()
        pilot.close()
        sitl.terminate()
        sitl.wait(timeout=10)
