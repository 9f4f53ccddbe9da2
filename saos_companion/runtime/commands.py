"""``saos run`` and ``saos demo`` (called lazily by the CLI); they print, the runtime does not."""

from __future__ import annotations

import math
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from ..params import ConfigError
from .companion import Companion
from .config import load_companion_config
from .link import LinkError, MavLink
from .summary import summarise


def _install_sigterm(comp: Companion):
    def handler(signum, frame):
        comp.stop()
    try:
        return signal.signal(signal.SIGTERM, handler)
    except ValueError:           # not in the main thread
        return None


def open_flight_log(cfg, config_name, out: Console, kind: str = "flight"):
    """The MCAP log of this run, with the configs attached, or None if logging is off."""
    if not cfg.log.enabled:
        return None
    import datetime
    import os

    from ..config import resolve_aircraft_path, resolve_config_path
    from ..flightlog.writer import FlightLog, log_file_name, sha256
    attachments = {}
    for label, path in (("companion.yaml", resolve_config_path(config_name, "companion")),
                        ("aircraft.yaml", resolve_aircraft_path(cfg.aircraft))):
        try:
            attachments[label] = ("application/yaml", path.read_bytes())
        except OSError:
            pass
    path = log_file_name(Path(cfg.log.directory), cfg.aircraft, kind)
    try:
        log = FlightLog(path, metadata={"flight": {
            "aircraft": cfg.aircraft, "preset": cfg.preset or "(aircraft file)", "connection": cfg.link.connection,
            "reference_ned_m": str(list(cfg.reference_ned_m)), "start_utc": datetime.datetime.utcnow().isoformat() + "Z",
            "config_sha256": sha256(attachments.get("companion.yaml", ("", b""))[1]), "pid": str(os.getpid())}},
            attachments=attachments, device=cfg.aircraft, part_bytes=int(cfg.log.part_mb * 1024 * 1024))
    except OSError as exc:
        raise ConfigError([f"log.directory {cfg.log.directory}: cannot write a log there: {exc.strerror or exc}"]) from None
    out.print(f"logging to {path}")
    return log


def close_flight_log(log, out: Console) -> None:
    if log is None:
        return
    log.close()
    note = f" ({log.dropped} dropped)" if log.dropped else ""
    err = f"; logging stopped early: {log.error}" if log.error else ""
    parts = f" and {len(log.paths) - 1} linked parts after it" if len(log.paths) > 1 else ""
    out.print(f"log: {log.written} messages written{note} to {log.path}{parts}{err}")


def scene_of(cfg):
    """The scene geometry ``live.scene`` names (None: none configured)."""
    if not cfg.live.scene:
        return None
    from ..live.scene import load_scene
    return load_scene(cfg.live.scene)


def log_scene(log, cfg, geometry) -> None:
    """The 3D scene a log opens with (its moving parts follow from the ticks: ``recorder.LogSink``)."""
    if log is not None:
        from ..live.scene import start_items
        log.log_many(start_items(geometry, cfg.safety.flight_box_ned_m, time.time_ns()))


def start_live(comp: Companion, geometry, port: int, host: str, out: Console):
    """The live view of this companion: its channels, the scene, the parameters through its command queue."""
    from ..live.scene import start_items
    from ..live.server import LiveServer
    box = comp.cfg.safety.flight_box_ned_m
    live = LiveServer(host, port, name=f"saos {comp.cfg.aircraft}", start=lambda t: start_items(geometry, box, t),
                      post=comp.post, configured=comp.cfg.reference_ned_m, rate_hz=comp.cfg.live.rate_hz)
    comp.subscribe(live)
    out.print(f"live view: {live.url} (Foxglove: Open connection -> Foxglove WebSocket; layout docs/foxglove/saos.json)")
    return live


def stop_live(live, out: Console) -> None:
    if live is None:
        return
    live.close()
    note = f", {live.dropped} ticks dropped (publisher behind)" if live.dropped else ""
    err = f"; the live view stopped early: {live.error}" if live.error else ""
    slow = "; a client that stopped reading was left behind" if live.stop_pending else ""
    out.print(f"live view: {live.published} messages published{note}{err}{slow}")


def live_overrides(args) -> dict:
    from ..live.server import parse_port
    over: dict = {}
    if args.live is not None:
        over["live.enabled"] = True
        if args.live != "":
            over["live.port"] = parse_port(args.live, 0)
    if args.live_host:
        over["live.host"] = args.live_host
    return over


def run_companion(args, out: Console) -> int:
    overrides = live_overrides(args)
    if args.scene is not None:
        overrides["live.scene"] = args.scene
    if args.connection:
        overrides["link.connection"] = args.connection
    if args.engage:
        overrides["engage.mode"] = args.engage
    if args.preset:
        overrides["preset"] = args.preset
    if args.log_dir:
        overrides["log.directory"] = args.log_dir
    if args.no_log:
        overrides["log.enabled"] = False
    cfg = load_companion_config(args.config, overrides)
    geometry = scene_of(cfg)                     # a bad scene file or a missing package: before anything opens
    if cfg.live.enabled:
        from ..live.server import require_foxglove
        require_foxglove()
    try:
        link = MavLink(cfg.link)                 # first: no log file for a link that cannot open
    except LinkError as exc:
        raise ConfigError([str(exc)]) from None
    log = open_flight_log(cfg, args.config, out)
    comp = Companion(cfg, link=link, log=log)
    log_scene(log, cfg, geometry)
    try:
        live = start_live(comp, geometry, cfg.live.port, cfg.live.host, out) if cfg.live.enabled else None
    except ConfigError:
        comp.close()
        close_flight_log(log, out)
        raise
    previous = _install_sigterm(comp)
    try:
        if args.engage_now:
            comp.request_engage()
        if args.no_view or not out.is_terminal:
            comp.on_event = lambda e: out.print(f"{e.t_s:8.2f} s  {e.source}: {e.text}")
            comp.run(args.duration)
        else:
            from .view import run_with_view
            run_with_view(comp, args.duration, out)
    except KeyboardInterrupt:
        pass
    finally:
        comp.stop()
        comp.close()           # setpoints have stopped: the loop is no longer running
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    print_summary(comp, out)
    stop_live(live, out)
    close_flight_log(log, out)
    return 0


def print_summary(comp: Companion, out: Console) -> None:
    s = summarise(comp)
    if comp.flavour is None:
        out.print(f"no autopilot was heard on {comp.cfg.link.connection} (system {comp.cfg.link.autopilot_system}, "
                  f"component {comp.cfg.link.autopilot_component})")
    table = Table(title="hover per preset (engaged, 5 s after each switch left out)")
    for col in ("preset", "time", "position STD", "mean error", "mean throttle", "allocation"):
        table.add_column(col, justify="left" if col in ("preset", "allocation") else "right")
    for p in s["presets"]:
        alloc = ", ".join(f"{k} {100 * v:.0f} %" for k, v in sorted(p.allocation_share.items()))
        table.add_row(p.preset, f"{p.seconds:.1f} s", f"{100 * p.position_std_m:.1f} cm",
                      f"{100 * p.mean_error_m:.1f} cm", f"{100 * p.mean_throttle:.1f} %", alloc)
    out.print(table)
    states = ", ".join(f"{k} {v:.1f} s" for k, v in s["states_s"].items())
    out.print(f"supervisor: {states}; failsafes: {len(s['failsafes'])}"
              + "".join(f"\n  {e.t_s:.2f} s {e.text}" for e in s["failsafes"]))
    pe, lat, step = s["period_error_us"], s["latency_us"], s["step_us"]
    out.print(f"loop: {s['ticks']} ticks at {comp.aircraft.controller.rate_hz:g} Hz, {s['overruns']} overruns; period "
              f"error p50 {pe[0]:.0f} us, p99 {pe[1]:.0f} us, max {pe[2]:.0f} us; controller step p50 {step[0]:.0f} us;"
              f" input age at send p50 {lat[0] / 1000:.1f} ms, p99 {lat[1] / 1000:.1f} ms")
    ls = s["link"]
    out.print(f"link: {ls.received} messages / {ls.bytes_received} bytes in ({ls.bad_data} bad, {ls.foreign} foreign, "
              f"{ls.sequence_gaps} lost by sequence number), {ls.sent_setpoints} setpoints / {ls.bytes_sent} bytes out; "
              f"telemetry rejected: {s['rejected'] or 'none'}")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def demo_presets(text: str) -> tuple[str, str]:
    """``--presets FIRST,SECOND``: the preset flown first and the one switched to at half time."""
    from ..control.presets import PRESETS
    names = [p.strip().upper() for p in text.split(",") if p.strip()]
    if len(names) != 2 or any(n not in PRESETS for n in names):
        raise ConfigError([f"--presets {text}: expected two of {', '.join(PRESETS)}, e.g. BASE,SAOS-F"])
    return names[0], names[1]


def run_demo(args, out: Console) -> int:
    """SITL in a subprocess + the companion here: engage, one preset then another (BASE then SAOS), summary."""
    if not (args.duration >= 10 and math.isfinite(args.duration)):
        raise ConfigError([f"--duration: expected at least 10 seconds, got {args.duration}"])
    first, second = demo_presets(getattr(args, "presets", None) or "BASE,SAOS")
    live_over = live_overrides(args)
    if live_over:
        from ..live.server import require_foxglove
        require_foxglove()
    from sitl.autopilot.config import load_sitl_config     # a simulator command: it may compute the scene
    from sitl.scene import scene_for
    sitl_cfg = load_sitl_config("default", {"flavour": args.flavour, "plant_model": args.plant_model})
    geometry = scene_for(sitl_cfg.plant or sitl_cfg.aircraft, sitl_cfg.wind, plant_model=sitl_cfg.plant_model)
    port = free_udp_port()
    sitl = subprocess.Popen([sys.executable, "-m", "saos_companion.cli", "sitl", "--flavour", args.flavour,
                             "--plant-model", args.plant_model,
                             "--port", str(port), "--local-port", "0", "--gcs-port", "0",
                             "--duration", str(args.duration + 15),
                             "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    plant = " (6-DOF plant)" if args.plant_model == "sixdof" else ""
    out.print(f"simulated {args.flavour} autopilot{plant} sending to udp 127.0.0.1:{port} (pid {sitl.pid}); companion "
              f"listening there, engaging "
              f"with {first}, switching to {second} at {args.duration / 2:g} s")
    # both processes share this machine: the demo gives the staleness checks room (0.25 s, default 0.1 s)
    cfg = load_companion_config("default", {"link.connection": f"udpin:127.0.0.1:{port}", "engage.mode": "request",
                                            "preset": first, "log.enabled": not args.no_log,
                                            "safety.telemetry_timeout_s": 0.25, "safety.pose_timeout_s": 0.25,
                                            **live_over})
    log = open_flight_log(cfg, "default", out, kind="demo")
    comp = Companion(cfg, on_event=lambda e: out.print(f"{e.t_s:7.2f} s  {e.source}: {e.text}"), log=log)
    log_scene(log, cfg, geometry)
    live = None
    previous = _install_sigterm(comp)
    try:
        if cfg.live.enabled:
            live = start_live(comp, geometry, cfg.live.port, cfg.live.host, out)
        t_end = time.monotonic() + 10.0
        while comp.heartbeat_ns is None and time.monotonic() < t_end and sitl.poll() is None:
            comp.tick()
            time.sleep(0.01)
        if comp.heartbeat_ns is None:
            err = sitl.stderr.read() if sitl.poll() is not None else ""
            raise ConfigError([f"demo: the simulated autopilot did not answer within 10 s {err.strip()}"])
        comp.request_engage()
        switch = threading.Timer(args.duration / 2, lambda: comp.set_preset(second, "demo"))
        switch.daemon = True
        switch.start()
        comp.run(args.duration)
        switch.cancel()
    except KeyboardInterrupt:
        pass
    finally:
        comp.stop()
        comp.close()
        sitl.terminate()
        try:
            sitl.wait(timeout=5)
        except subprocess.TimeoutExpired:
            sitl.kill()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    print_summary(comp, out)
    stop_live(live, out)
    close_flight_log(log, out)
    if log is not None:
        out.print(f"inspect it: saos log summary {log.path}   (or open it in Foxglove)")
    return 0


def run_preflight(args, out: Console) -> int:
    import sys as _sys

    from .preflight import FAIL, PASS, SKIP, WARN, Preflight, interactive_frame_check
    if not (args.seconds >= 1.0 and math.isfinite(args.seconds)):
        raise ConfigError([f"--seconds: expected at least 1, got {args.seconds}"])
    overrides = {"link.connection": args.connect} if args.connect else {}
    cfg = load_companion_config(args.config, overrides)
    try:
        pre = Preflight(cfg, say=out.print)
    except LinkError as exc:
        raise ConfigError([str(exc)]) from None
    interactive = not args.no_interactive and _sys.stdin.isatty()
    try:
        checks = pre.run(args.seconds, interactive_frame_check if interactive else None)
    finally:
        pre.link.close()
    style = {PASS: "green", WARN: "yellow", FAIL: "bold red", SKIP: "dim"}
    table = Table(title=f"saos preflight: {cfg.link.connection}")
    for col in ("check", "result", "measured", "needed", "what to change"):
        table.add_column(col)
    for c in checks:
        table.add_row(c.name, f"[{style[c.status]}]{c.status}[/]", c.measured, c.needed, c.fix)
    out.print(table)
    failed = [c.name for c in checks if c.status == FAIL]
    out.print("ready to fly" if not failed else f"not ready: {', '.join(failed)}")
    return 0 if not failed else 1
