"""The simulator's command-line actions (called lazily by ``saos_companion.cli``); they print."""

from __future__ import annotations

import argparse
import contextlib
import datetime
import math
import sys
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from saos_companion.params import ConfigError

from .feasibility import DEFAULT_BAND_MPS, compute_map, draw_map, slice_for
from .plant.aero import plant_aero
from .plant.config import load_plant_config
from .wind import load_wind_config, steady_wind


def run_map(aircraft: str, wind: str, out_png: Path, band: float | None, resolution: float, out: Console,
            plant_model: str = "point_mass") -> int:
    if resolution <= 0.0 or not math.isfinite(resolution):
        raise ConfigError([f"--resolution: expected a positive number of metres, got {resolution}"])
    if band is not None and (band < 0.0 or not math.isfinite(band)):
        raise ConfigError([f"--band: expected a non-negative number, got {band}"])
    plant = load_plant_config(aircraft)
    aero = plant_aero(plant, aircraft)
    wind_cfg = load_wind_config(wind)
    field_ = steady_wind(wind_cfg)
    fmap = compute_map(plant, aero, field_, resolution_m=resolution,
                       band_mps=DEFAULT_BAND_MPS if band is None else band, plant_model=plant_model,
                       **slice_for(wind_cfg, field_))
    speed = f", U0 {wind_cfg.ojf_ramp.speed_mps:g} m/s" if wind_cfg.type == "ojf_ramp" else ""
    try:
        draw_map(fmap, out_png, title=f"{plant.name} in {Path(str(wind)).stem}{speed}: white = zero-throttle hover")
    except ImportError:
        out.print("matplotlib is not installed (pip install 'saos-companion[plots]'): no PNG written")
    else:
        out.print(f"wrote {out_png}")
    s = fmap.summary()
    out.print(f"flyable slice area {s['flyable_area_m2']:.2f} m^2: zero-throttle feasible {s['feasible_area_m2']:.2f} "
              f"m^2, too much updraft {s['too_much_area_m2']:.2f} m^2, too little {s['too_little_area_m2']:.2f} m^2 "
              f"(band +-{fmap.band_mps:g} m/s)")
    if "along_min_m" not in s:
        out.print("no zero-throttle feasible point: this aircraft cannot wind-hover in this field without throttle")
        return 0
    out.print(f"feasible region: along the axis {s['along_min_m']:.2f} .. {s['along_max_m']:.2f} m, height "
              f"{s['height_min_m']:.2f} .. {s['height_max_m']:.2f} m above the floor")
    if "elevator_trim_min_rad" in s:
        out.print(f"6-DOF: elevator trim over the feasible region {math.degrees(s['elevator_trim_min_rad']):+.1f} .. "
                  f"{math.degrees(s['elevator_trim_max_rad']):+.1f} deg (throw +-"
                  f"{math.degrees(plant.sixdof.max_deflection_rad[1]):.0f} deg; beyond it the map is grey)")
    stations = s["stations"]
    keys = sorted(stations)
    step = max(len(keys) // 8, 1)
    for a in keys[::step]:
        lo, hi = stations[a]
        out.print(f"  at {a:+.2f} m: height {lo:.2f} .. {hi:.2f} m")
    return 0


def run_scene(args: argparse.Namespace, out: Console) -> int:
    """``saos sitl scene``: the live view's scene geometry of a field, as a scene file (and a PNG)."""
    from saos_companion.live.scene import save_scene, static_scene

    from .scene import scene_for
    if args.resolution <= 0.0 or not math.isfinite(args.resolution):
        raise ConfigError([f"--resolution: expected a positive number of metres, got {args.resolution}"])
    if args.band is not None and (args.band < 0.0 or not math.isfinite(args.band)):
        raise ConfigError([f"--band: expected a non-negative number, got {args.band}"])
    g = scene_for(args.aircraft, args.wind, args.resolution, args.band, getattr(args, "plant_model", None) or
                  "point_mass")
    target = Path(args.out)
    try:
        save_scene(g, target)
    except OSError as exc:
        raise ConfigError([f"--out {target}: cannot write there: {exc.strerror or exc}"]) from None
    out.print(f"wrote {target}: {g.description}; {len(g.region)} region cells, {len(g.wind)} wind arrows "
              f"(saos run --live --scene {target})")
    if args.png:
        try:
            from saos_companion.live.render import render
            render([static_scene(g, None, 0)], args.png, g.description)
        except ImportError:
            out.print("matplotlib is not installed (pip install 'saos-companion[plots]'): no PNG written")
        else:
            out.print(f"wrote {args.png}")
    return 0


def _sweep_values(args: argparse.Namespace) -> dict[str, Any]:
    import yaml
    values: dict[str, Any] = {}
    for key, attr in (("aircraft", "aircraft"), ("plant", "plant"), ("wind", "wind"), ("presets", "presets"),
                      ("axes", "axes"), ("references", "refs"), ("duration_s", "duration"), ("seed", "seed"),
                      ("initial", "initial"), ("log_references", "log_refs"), ("sim.plant_model", "plant_model")):
        v = getattr(args, attr, None)
        if v is not None:
            values[key] = v
    for item in args.set:
        if "=" not in item:
            raise ConfigError([f"--set {item}: expected KEY=VALUE"])
        key, raw = item.split("=", 1)
        try:
            values[key.strip()] = yaml.safe_load(raw)
        except yaml.YAMLError:
            raise ConfigError([f"--set {item}: {raw!r} is not a value"]) from None
    return values


def _fmt(v: float, digits: int) -> str:
    return "-" if not math.isfinite(v) else f"{v:.{digits}f}"


def print_tables(result, out: Console) -> None:
    from .report import group_label, summarise
    for sr in result.settings:
        sw = sr.setting.sweep
        plant = "6-DOF plant" if sw.sim.plant_model == "sixdof" else "point-mass plant"
        table = Table(title=f"{sr.setting.aircraft.airframe.name}, {plant} - {sr.refs.shape[1]} references x "
                            f"{sw.duration_s:g} s, start {sw.initial} - {sr.setting.label}")
        for col in ("configuration", "conv. rate", "div. rate", "circling", "steady thr.", "div: std/stall/left",
                    "mean STD [m]",
                    "mean throttle", "RMS roll", "RMS lateral", "reduced alloc.", "|offset| along/across/up"):
            table.add_column(col, justify="right" if col != "configuration" else "left")
        for row in summarise(sr):
            table.add_row(group_label(row["preset"], row["variant"]), f"{row['converged_pct']:.1f} %",
                          f"{row['diverged_pct']:.1f} %", f"{row['circling_pct']:.1f} %",
                          f"{row['steady_throttle_pct']:.1f} %",
                          f"{row['diverged_std']}/{row['diverged_stall']}/{row['diverged_left']}",
                          _fmt(row["mean_std_m"], 4), _fmt(row["mean_throttle_pct"], 1) + " %",
                          _fmt(row["rms_roll_deg"], 2) + " deg", _fmt(row["rms_lateral_mm"], 1) + " mm",
                          _fmt(row["reduced_pct"], 0) + " %",
                          f"{_fmt(row['offset_along_cm'], 1)}/{_fmt(row['offset_across_cm'], 1)}/"
                          f"{_fmt(row['offset_up_cm'], 1)} cm")
        out.print(table)
        print_circling_table(sr, out)
        out.print(f"its batches took {sr.wall_s:.1f} s for {sr.metrics['diverged'].size} runs x {sw.duration_s:g} s "
                  f"= {sr.metrics['diverged'].size * sw.duration_s / max(sr.wall_s, 1e-9):.0f}x real time per worker")


def print_circling_table(sr, out: Console) -> None:
    """What the circling runs look like, per configuration (sitl.circling), and the throttle."""
    from .report import group_label, summarise
    table = Table(title="circling (sustained x-z oscillation over the last "
                        f"{sr.setting.sweep.protocol.circling.analysis_s:g} s) and throttle, non-diverged runs")
    for col in ("configuration", "circling", "steady thr.", "unsettled", "circled, then diverged", "period",
                "amplitude along/up", "horizontal/vertical", "ellipse/diagonal", "ccw", "throttle (circling)", "spikes/min",
                "throttle integral"):
        table.add_column(col, justify="right" if col != "configuration" else "left")
    for row in summarise(sr):
        table.add_row(group_label(row["preset"], row["variant"]), f"{row['circling_pct']:.1f} %",
                      f"{row['steady_throttle_pct']:.1f} %", f"{row['unsettled_pct']:.1f} %",
                      str(row["circled_before_diverging"]), _fmt(row["circle_period_s"], 1) + " s",
                      f"{_fmt(row['circle_amplitude_along_cm'], 1)}/{_fmt(row['circle_amplitude_up_cm'], 1)} cm",
                      f"{row['circles_horizontal']}/{row['circles_vertical']}",
                      f"{row['circles_ellipse']}/{row['circles_diagonal']}", str(row["circles_counterclockwise"]),
                      _fmt(row["circling_throttle_pct"], 1) + " %", _fmt(row["throttle_spikes_per_min"], 2),
                      _fmt(row["throttle_integral_s"], 2) + " s")
    out.print(table)
    from .report import transitions
    moves = transitions(sr)
    if moves and moves[0]["circling_runs"]:
        out.print(f"BASE's {moves[0]['circling_runs']} circling runs, flown by the others at the same reference: "
                  + "; ".join(f"{t['to']} {t['converged']} converged, {t['circling']} circling, "
                              f"{t['steady_throttle'] + t['unsettled']} neither, {t['diverged']} diverged"
                              for t in moves))


def print_scenarios(out: Console) -> int:
    from .scenario import load_scenario, scenario_names
    for name in scenario_names():
        sc = load_scenario(name)
        out.print(f"[bold]{name}[/bold]: {sc.description}")
        for c in sc.changes:
            out.print(f"    {c.key} = {c.value}  ({c.source})")
    return 0


def scenario_values(args: argparse.Namespace):
    """The scenario named by ``--scenario`` (or ``default``) and the sweep values with the command
    line's on top."""
    from .scenario import load_scenario
    scenario = load_scenario(getattr(args, "scenario", None) or "default")
    return scenario, {**scenario.sweep, **_sweep_values(args)}


def run_options(args: argparse.Namespace):
    """``--workers``/``--scheduler``/``--chunk`` as the runner's options (sitl.runner)."""
    from .runner import RunOptions
    workers, scheduler = getattr(args, "workers", None), getattr(args, "scheduler", None)
    if workers is not None and scheduler:
        raise ConfigError(["--workers and --scheduler: give one (a cluster's workers are its own)"])
    options = RunOptions(workers=workers, scheduler=scheduler, chunk=getattr(args, "chunk", None))
    options.check()
    return options


@contextlib.contextmanager
def chunk_progress(out: Console, what: str):
    """A progress bar fed by the runner: chunks done of all, the running chunks' share (reported by
    the chunks themselves, in process or on the workers), ETA.

    The bar starts at the runner's first report, once its cluster is up: the embedded cluster forks
    its workers, and the bar's refresh thread must not be writing to the terminal then."""
    bar = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[chunks]}"),
                   TimeElapsedColumn(), TimeRemainingColumn(), console=out, transient=True)
    task: list[Any] = []

    def update(done: int, total: int, partial: float) -> None:
        if not task:
            bar.start()
            task.append(bar.add_task(what, total=None, chunks="starting"))
        bar.update(task[0], total=max(total, 1), completed=min(done + partial, total), chunks=f"{done}/{total} chunks")

    try:
        yield update
    finally:
        bar.stop()


def interrupted_runs(exc, stream) -> int:
    """Ctrl-C during a job that streams its runs: say how much is in and where; exit code 130."""
    done = sum(len(p) for p in exc.outcome.pieces)
    print(f"interrupted: {done} chunk(s) were in; their runs are in {stream.path}", file=sys.stderr)
    return 130


def report_outcome(outcome, out: Console) -> bool:
    """Where it flew and what failed (one plain line per failing reference); True if runs are missing."""
    start = f" (of which {outcome.startup_s:.1f} s starting the cluster)" if outcome.startup_s else ""
    out.print(f"flown in {outcome.wall_s:.1f} s wall{start}: {outcome.chunks} chunk(s) {outcome.where}")
    for failure in outcome.failures:
        print(failure.line(), file=sys.stderr)
    if outcome.missing_runs:
        print(f"{outcome.missing_runs} run(s) missing: the tables and files hold the others", file=sys.stderr)
    return bool(outcome.missing_runs)


def run_sweep_command(args: argparse.Namespace, out: Console) -> int:
    from .report import RunsStream, write_outputs
    from .runner import Interrupted
    from .sweep import load_sweep_params, parse_vary, resolve_settings, run_sweep
    if getattr(args, "scenario", None) == "":
        return print_scenarios(out)
    options = run_options(args)
    scenario, values = scenario_values(args)
    base = load_sweep_params(values)
    settings = resolve_settings(base, parse_vary(args.vary), values, fixed=scenario.fixed)
    out_dir = _writable_out_dir(args, "sweep")
    runs = len(settings)
    out.print(f"scenario {scenario.name}: {runs} setting(s) x {base.references} references x {base.duration_s:g} s; "
              f"writing to {out_dir}")
    stream = RunsStream(out_dir / "runs.csv")        # the runs as they arrive; rewritten in order at the end
    try:
        with chunk_progress(out, "sweep") as progress:
            result = run_sweep(settings, options, progress, on_piece=lambda b, lo, hi, sr: stream.add(sr))
    except Interrupted as exc:
        return interrupted_runs(exc, stream)
    finally:
        stream.close()
    missing = report_outcome(result.outcome, out)
    if not result.settings:
        print("no run finished: nothing to tabulate", file=sys.stderr)
        return 1
    print_tables(result, out)
    try:
        written = write_outputs(result, out_dir, plots=not args.no_plots, scenario=scenario.name)
    except ImportError:
        written = write_outputs(result, out_dir, plots=False, scenario=scenario.name)
        out.print("matplotlib is not installed (pip install 'saos-companion[plots]'): CSV and JSON only")
    out.print("wrote " + ", ".join(str(p) for p in written))
    return 1 if missing else 0


def print_search_table(result, out: Console) -> None:
    from .search_study import STD_MAX_M, THROTTLE_MAX, WINDOW_S, totals
    table = Table(title=f"position search: {result.starts.shape[1]} bad starts per configuration; success = a "
                        f"{WINDOW_S:g} s window with throttle < {THROTTLE_MAX * 100:g} % and STD < {STD_MAX_M:g} m")
    for col in ("configuration", "start", "starts", "success", "median time", "left field", "stalled"):
        table.add_column(col, justify="left" if col in ("configuration", "start") else "right")
    rows = sorted(result.rows, key=lambda r: result.groups.index((r.preset, r.axes, r.search)))
    by_group = {}
    for r in rows:
        by_group.setdefault((r.preset, r.axes, r.search), []).append(r)
    for tot in totals(result):
        for r in by_group[(tot.preset, tot.axes, tot.search)] + [tot]:
            table.add_row(r.label if r.case != "all" else "", r.case, str(r.starts),
                          f"{r.successes} ({100.0 * r.successes / max(r.starts, 1):.0f} %)",
                          _fmt(r.median_time_s, 1) + " s" if math.isfinite(r.median_time_s) else "-",
                          str(r.left), str(r.stalled), end_section=r.case == "all")
    out.print(table)
    from .search_study import CASES
    missing = [c for c in CASES if c not in set(result.labels)]
    if missing:
        out.print("no start could be placed " + ", ".join(missing) + " of the feasible region inside the search box "
                  "and the flyable field (with the success test failing there)")


def run_search_command(args: argparse.Namespace, out: Console) -> int:
    import csv

    from .search_study import StudyParams, run_search_study
    from .sweep import load_sweep_params, parse_vary, resolve_settings
    options = run_options(args)
    scoped = [item for item in args.set if item.split(".", 1)[0] in ("wind", "plant", "aircraft")]
    args.set = [item for item in args.set if item not in scoped]
    values = _sweep_values(args)
    settings = resolve_settings(load_sweep_params(values), parse_vary(scoped), values)
    setting = settings[0]
    for name, v in (("--starts", args.starts), ("--duration", args.duration)):
        if v is not None and (not math.isfinite(v) or v <= 0):
            raise ConfigError([f"{name}: expected a positive number, got {v}"])
    p = StudyParams(per_case=args.starts or StudyParams.per_case, duration_s=args.duration or StudyParams.duration_s,
                    seed=args.seed if args.seed is not None else StudyParams.seed)
    out_csv = Path(args.out)
    try:
        out_csv.parent.mkdir(parents=True, exist_ok=True)
        fh = out_csv.open("w", newline="")
    except OSError as exc:
        raise ConfigError([f"--out {out_csv}: cannot write there: {exc.strerror or exc}"]) from None
    from .runner import Interrupted
    from .search_study import CSV_HEADER, piece_rows
    with fh:                                   # the runs as their chunks arrive, then in order
        w = csv.writer(fh)
        w.writerow(CSV_HEADER)
        fh.flush()

        def arrived(piece) -> None:
            w.writerows(piece_rows(piece))
            fh.flush()

        try:
            with chunk_progress(out, "search study") as progress:
                result = run_search_study(setting, p, progress, options=options, on_piece=arrived)
        except Interrupted:
            print(f"interrupted: the runs of the chunks that were in are in {out_csv}", file=sys.stderr)
            return 130
    missing = report_outcome(result.outcome, out)
    print_search_table(result, out)
    partial = out_csv.with_name(out_csv.name + ".part")
    with partial.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_HEADER)
        w.writerows(result.csv_rows())
    partial.replace(out_csv)
    out.print(f"wrote {out_csv}")
    return 1 if missing else 0


def run_sitl(args, out: Console) -> int:
    """``saos sitl``: serve the simulated autopilot in the foreground until Ctrl-C/SIGTERM/--duration."""
    import signal

    from .autopilot.config import load_sitl_config
    from .autopilot.server import SitlPortError, SitlServer
    overrides: dict[str, Any] = {}
    for key, value in (("flavour", args.flavour), ("plant_model", args.plant_model), ("yaw_mode", args.yaw_mode),
                       ("link.companion_port", args.port), ("link.gcs_port", args.gcs_port),
                       ("link.companion_local_port", args.local_port), ("link.gcs_local_port", args.gcs_local_port),
                       ("link.companion_transport", "pty" if args.serial else None),
                       ("link.bind_host", args.bind), ("faults.loss_pct", args.loss), ("faults.latency_ms", args.latency),
                       ("faults.jitter_ms", args.jitter), ("faults.nan_pct", args.nan)):
        if value is not None:
            overrides[key] = value
    for key, text in (("faults.pose_dropout_s", args.pose_dropout), ("faults.aoa_dropout_s", args.aoa_dropout)):
        if text:
            try:
                t0, dur = (float(v) for v in text.split(":"))
            except ValueError:
                raise ConfigError([f"--{key.split('.')[1].replace('_s', '').replace('_', '-')} {text}: expected "
                                   "START:DURATION in seconds"]) from None
            overrides[key] = [t0, dur]
    cfg = load_sitl_config(args.config, overrides)
    log = (lambda text: None) if args.quiet else (lambda text: out.print(text))
    truth = None
    if args.log:
        from saos_companion.flightlog.writer import FlightLog
        truth = FlightLog(args.log, metadata={"sitl": {"flavour": cfg.flavour, "aircraft": cfg.aircraft,
                                                       "wind": cfg.wind, "start_ned_m": str(list(cfg.start_ned_m))}},
                          device=f"sitl-{cfg.aircraft}")
    live = None
    if args.live is not None:
        try:
            live = start_live(args, cfg, log)
        except ConfigError:
            if truth is not None:
                truth.close()
            raise
        from saos_companion.live.server import LiveTruth
        truth_sink = LiveTruth(live, truth)
    else:
        truth_sink = truth
    try:
        server = SitlServer(cfg, log=log, truth_log=truth_sink)
    except OSError as exc:
        if truth is not None:
            truth.close()
        if live is not None:
            live.close()
        raise ConfigError([f"saos sitl: {exc}" if isinstance(exc, SitlPortError)
                           else f"saos sitl: {exc.strerror or exc}"]) from None
    signal.signal(signal.SIGTERM, lambda *a: server.stop_event.set())
    if server.serial_path is not None:
        print(f"serial {server.serial_path}", flush=True)     # plain, first line: scripts read it
    if not args.quiet:
        def udp(name: str, remote: int) -> str:
            host, local = server.local_address(name)
            return f"udp {host}:{local} -> {cfg.link.remote_host}:{remote}"
        link = (f"serial {server.serial_path} (connect e.g. {server.serial_path},921600)"
                if server.serial_path else f"{udp('companion', cfg.link.companion_port)} (saos run --connection "
                                           f"udpin:{cfg.link.remote_host}:{cfg.link.companion_port})")
        out.print(f"simulated {cfg.flavour} autopilot, system {cfg.link.system_id}: companion {link}"
                  + (f", ground station {udp('gcs', cfg.link.gcs_port)}" if cfg.link.gcs_port else "")
                  + f"; {cfg.aircraft} at {list(cfg.start_ned_m)} m in {cfg.wind}, mode {server.vehicle.mode}")
        if cfg.plant_model == "sixdof":
            out.print(f"6-DOF plant; the emulated autopilot's yaw: {server.vehicle.plant_cfg.attitude_loop.yaw_mode}")
    try:
        server.serve(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
        if live is not None:
            live.close()
        if truth is not None:
            truth.close()
    return 0


SITL_LIVE_PORT = 8766        # beside the companion's 8765, so both serve on one machine


def start_live(args, cfg, say):
    """``saos sitl --live``: the simulator's truth (``/truth/pose``, ``/truth/state``, 50 Hz) and the field's scene
    (computed here, from the simulated field) to Foxglove."""
    from saos_companion.live.scene import start_items
    from saos_companion.live.server import DEFAULT_HOST, LiveServer, parse_port, require_foxglove

    from .scene import scene_for
    require_foxglove()
    port = parse_port(args.live, SITL_LIVE_PORT)
    geometry = scene_for(cfg.plant or cfg.aircraft, cfg.wind, plant_model=cfg.plant_model)
    live = LiveServer(args.live_host or DEFAULT_HOST, port, name="saos-sitl",
                      start=lambda t: start_items(geometry, None, t))
    say(f"live view: {live.url} (the simulator's truth and the field's scene; Foxglove: Open connection -> "
        "Foxglove WebSocket)")
    return live



def _writable_out_dir(args: argparse.Namespace, prefix: str) -> Path:
    """``--out`` or ``<prefix>-<date>-<time>``, created and checked before a long run, not after it."""
    out_dir = Path(args.out) if args.out else Path(datetime.datetime.now().strftime(f"{prefix}-%Y%m%d-%H%M%S"))
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ConfigError([f"--out {out_dir}: cannot write there: {exc.strerror or exc}"]) from None
    return out_dir


def _study_values(args: argparse.Namespace, default_presets: str) -> tuple[Any, dict[str, Any]]:
    args.set = []
    args.refs = args.refs if args.refs is not None else 100
    args.presets = args.presets or default_presets
    for name, v in (("--refs", args.refs), ("--duration", args.duration)):
        if v is not None and (not math.isfinite(v) or v <= 0):
            raise ConfigError([f"{name}: expected a positive number, got {v}"])
    return scenario_values(args)


def run_study_command(args: argparse.Namespace, out: Console) -> int:
    if args.study_command == "circling":
        return run_circling_study(args, out)
    if args.study_command == "robustness":
        return run_robustness_study(args, out)
    return run_gain_study(args, out)


def _pick(text: str | None, allowed: tuple[str, ...], name: str) -> tuple[str, ...]:
    if not text:
        return allowed
    picked = tuple(v.strip() for v in text.split(",") if v.strip())
    bad = [v for v in picked if v not in allowed]
    if bad or not picked:
        raise ConfigError([f"{name} {text}: expected some of {', '.join(allowed)}"])
    return picked


def print_robustness(rows, candidate: str, out: Console) -> None:
    from . import robustness_study as rs
    lines = (["converged / circling / diverged [%] (stalls), per setting:"] + rs.table(rows) + ["",
             "largest mean |offset| from the reference (non-diverged runs):"] + rs.offsets_table(rows))
    for name in rs.labels_of(rows, candidate) or [candidate]:
        lines += [""] + rs.targets(rows, name)
    out.print("\n".join(lines), soft_wrap=True)


def run_robustness_study(args: argparse.Namespace, out: Console) -> int:
    from . import robustness_study as rs
    if args.list:
        for title, conds in (("table", rs.CONDITIONS), ("held out (--held-out)", rs.HELD_OUT)):
            out.print(f"[bold]{title}[/bold]")
            for i, c in enumerate(conds):
                changes = ", ".join(f"{k}={v}" for k, v in {**c.changes, **c.sweep}.items()) or \
                    (f"scenario {c.scenario}" if c.scenario else "-")
                out.print(f"{i:2d}  {c.name}: {changes}")
        return 0
    if args.tables:
        print_robustness(rs.read_rows(Path(args.tables)), args.candidate, out)
        return 0
    if not args.presets:
        args.presets = "BASE,SAOS," + args.candidate
    if args.axes is None:
        args.axes = "both"
    scenario, values = _study_values(args, args.presets)
    conditions = rs.HELD_OUT if args.held_out else rs.CONDITIONS
    if args.conditions:
        try:
            idx = [int(v) for v in args.conditions.split(",") if v.strip()]
        except ValueError:
            raise ConfigError([f"--conditions {args.conditions}: expected indices like 0,3"]) from None
        bad = [i for i in idx if not 0 <= i < len(conditions)]
        if bad:
            raise ConfigError([f"--conditions: {bad} outside 0..{len(conditions) - 1}"])
        conditions = [conditions[i] for i in idx]
    plan = rs.plan(conditions, _pick(args.airframes, rs.AIRFRAMES, "--airframes"),
                   _pick(args.plants, rs.PLANTS, "--plants"))
    if scenario.fixed:
        plan = [rs.Setting(rs.Case(s.condition.name, {**scenario.fixed, **s.condition.changes}, s.condition.source,
                                   s.condition.sweep, s.condition.scenario), s.airframe, s.plant) for s in plan]
    from .runner import Interrupted
    options = run_options(args)
    out_dir = _writable_out_dir(args, "robustness")
    written = [0]

    def rows_in(rows: list[dict[str, Any]]) -> None:     # after every setting: an interrupted study keeps its rows
        rs.write_rows(rows, out_dir / "rows.csv")
        written[0] = len(rows)

    try:
        with chunk_progress(out, f"{len(plan)} settings") as progress:
            rows, outcome = rs.run_plan(plan, values, options, progress, on_rows=rows_in)
    except Interrupted:
        print(f"interrupted: {written[0]} row(s) were in" + (f"; they are in {out_dir / 'rows.csv'}" if written[0] else ""),
              file=sys.stderr)
        return 130
    missing = report_outcome(outcome, out)
    if not rows:
        print("no setting finished: nothing to tabulate", file=sys.stderr)
        return 1
    print_robustness(rows, args.candidate, out)
    out.print(f"wrote {out_dir / 'rows.csv'}")
    return 1 if missing else 0


def run_circling_study(args: argparse.Namespace, out: Console) -> int:
    from . import circling_study as cs
    if args.list:
        for i, case in enumerate(cs.CASES):
            changes = ", ".join(f"{k}={v}" for k, v in {**case.changes, **case.sweep}.items()) or "-"
            out.print(f"{i:2d}  {case.name}: {changes}\n      source: {case.source}")
        return 0
    if args.tables:
        rows = cs.read_rows(Path(args.tables))
        out.print("\n".join(cs.factor_table(rows) + [""] + cs.side_table(rows)), soft_wrap=True)
        return 0
    from .runner import Interrupted
    options = run_options(args)
    scenario, values = _study_values(args, "BASE")
    picked = cs.parse_cases(args.cases)
    out_dir = _writable_out_dir(args, "circling-study")
    cases = [cs.Case(c.name, {**scenario.fixed, **c.changes}, c.source, c.sweep, c.scenario)
             for c in (cs.CASES[i] for i in picked)]
    done: dict[int, list[dict[str, Any]]] = {}

    def case_in(i: int, rows: list[dict[str, Any]]) -> None:
        done[i] = rows          # rows.csv after every case, in case order: an interrupted study keeps its rows
        cs.write_rows([r for k in sorted(done) for r in done[k]], out_dir / "rows.csv")

    try:
        with chunk_progress(out, f"{len(cases)} case(s)") as progress:
            per_case, outcome = cs.run_cases(cases, values, options, progress, on_case=case_in)
    except Interrupted:
        print(f"interrupted: {len(done)} of {len(cases)} case(s) were in"
              + (f"; their rows are in {out_dir / 'rows.csv'}" if done else ""), file=sys.stderr)
        return 130
    missing = report_outcome(outcome, out)
    rows = [r for case_rows in per_case if case_rows for r in case_rows]
    if not rows:
        print("no case finished: nothing to tabulate", file=sys.stderr)
        return 1
    out.print("\n".join(cs.factor_table(rows) + ["", "converged/circling/diverged [%] (references) by the "
                                                  "side of the zero-throttle contour:"] + cs.side_table(rows)),
              soft_wrap=True)
    out.print(f"wrote {out_dir / 'rows.csv'}")
    return 1 if missing else 0


def run_gain_study(args: argparse.Namespace, out: Console) -> int:
    from . import gain_study as gs
    from .report import RunsStream, write_runs_csv
    from .runner import Interrupted
    from .sweep import SweepResult, load_sweep_params, resolve_settings
    options = run_options(args)
    x_gains = gs.parse_gains(args.x_gains, "--x-gains")
    z_gains = gs.parse_gains(args.z_gains, "--z-gains")
    scenario, values = _study_values(args, "BASE,SAOS")
    setting = resolve_settings(load_sweep_params(values), [], values, fixed=scenario.fixed)[0]
    out_dir = _writable_out_dir(args, "gains")
    configs = len(gs.plan(setting.sweep.preset_list(), setting.sweep.variants(setting.aircraft), (0,), (0,), 1, 0))
    out.print(f"scenario {scenario.name}: {len(x_gains)} x {len(z_gains)} gains x {configs} configuration(s) x "
              f"{setting.sweep.references} references x {setting.sweep.duration_s:g} s, one batch of "
              f"{len(x_gains) * len(z_gains) * configs * setting.sweep.references} runs")
    stream = RunsStream(out_dir / "runs.csv")          # every run as its chunk arrives
    try:
        with chunk_progress(out, "gain map") as progress:
            gm = gs.run_gain_map(setting, x_gains, z_gains, options, progress,
                                 on_piece=lambda b, lo, hi, sr: stream.add(sr))
    except Interrupted as exc:
        return interrupted_runs(exc, stream)
    finally:
        stream.close()
    missing = report_outcome(gm.outcome, out)
    if gm.result is None:
        print("no run finished: nothing to map", file=sys.stderr)
        return 1
    gs.write_cells(gm, out_dir / "cells.csv")
    write_runs_csv(SweepResult([gm.result]), stream.path)     # now in cell and reference order
    written = [out_dir / "cells.csv", stream.path]
    for preset, variant in gs.configurations(gm):
        table = Table(title=f"{preset if variant == '-' else f'{preset} ({variant})'}: converged / circling / "
                            "diverged [%] per cell (rows: vertical gain, columns: longitudinal gain)")
        table.add_column("z \\ x", justify="right")
        for kx in gm.x_gains:
            table.add_column(f"{kx:g}", justify="right")
        for i, kz in enumerate(gm.z_gains):
            cells = [gs.grid(gm, preset, variant, k)[i] for k in ("converged_pct", "circling_pct", "diverged_pct")]
            table.add_row(f"{kz:g}", *(f"{cells[0][j]:.0f}/{cells[1][j]:.0f}/{cells[2][j]:.0f}"
                                       for j in range(len(gm.x_gains))))
        out.print(table)
    try:
        written += gs.plot(gm, out_dir, f"scenario {scenario.name}")
    except ImportError:
        out.print("matplotlib is not installed (pip install 'saos-companion[plots]'): no PNG written")
    out.print("wrote " + ", ".join(str(p) for p in written))
    return 1 if missing else 0
