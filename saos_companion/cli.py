"""The `saos` command line. Library code raises; only this module prints and exits."""

from __future__ import annotations

import argparse
import math
import os
import sys
from typing import Sequence

from rich.console import Console
from rich.table import Table

from . import __version__
from .config import AircraftConfig, load_aircraft_config
from .params import ConfigError, declarations, degree_name, rows

out = Console(soft_wrap=True, width=None if sys.stdout.isatty() else 200)  # no wrapping into pipes


def cmd_config_check(args: argparse.Namespace) -> int:
    cfg = load_aircraft_config(args.file)
    out.print("ok")
    table = Table("key", "value", "unit", "meaning", box=None, pad_edge=False)
    for row in rows(cfg):
        value = list(row.value) if isinstance(row.value, tuple) else row.value
        table.add_row(row.key, str(value), row.unit, row.doc)
    out.print(table)
    return 0


def cmd_config_show(args: argparse.Namespace) -> int:
    from . import bundled
    if not args.name:
        for kind in bundled.kinds():
            out.print(f"{kind}: " + ", ".join(bundled.names(kind)))
        return 0
    path = bundled.find(args.name)
    sys.stdout.write(path.read_text(encoding="utf-8"))      # as it is, byte for byte: to copy and edit
    return 0


def cmd_config_params(args: argparse.Namespace) -> int:
    out.print(_params_table("Aircraft file tunables", AircraftConfig))
    return 0


def cmd_example(args: argparse.Namespace) -> int:
    from .example import run_example
    return run_example(args.aircraft, out)


def _params_table(title: str, cls: type) -> Table:
    table = Table("key", "default", "unit", "range", "meaning", title=title)
    for key, spec, default in declarations(cls):
        shown_key, shown_default, unit = key, default, spec.unit
        if spec.deg:
            shown_key = degree_name(key) or key
            conv = math.degrees
            shown_default = (tuple(round(conv(v), 4) for v in default) if isinstance(default, tuple)
                             else round(conv(default), 4))
            lo = "" if spec.min is None else f"{conv(spec.min):g}"
            hi = "" if spec.max is None else f"{conv(spec.max):g}"
            unit = "deg/s" if spec.unit == "rad/s" else "deg"
        else:
            lo = "" if spec.min is None else f"{spec.min:g}"
            hi = "" if spec.max is None else f"{spec.max:g}"
        rng = ", ".join(spec.choices) if spec.choices else (f"[{lo}, {hi}]" if lo or hi else "")
        table.add_row(shown_key, str(list(shown_default) if isinstance(shown_default, tuple) else shown_default),
                      unit, rng, spec.doc)
    return table


def cmd_sitl_params(args: argparse.Namespace) -> int:
    from sitl.plant.config import PlantConfig
    from sitl.sweep import SweepParams
    from sitl.wind import WindConfig
    out.print(_params_table("Plant file tunables (configs/plant/*.yaml)", PlantConfig))
    out.print(_params_table("Wind file tunables (configs/wind/*.yaml)", WindConfig))
    out.print(_params_table("Sweep settings (saos sweep --set KEY=VALUE)", SweepParams))
    return 0


def cmd_sitl_map(args: argparse.Namespace) -> int:
    from pathlib import Path
    from sitl.commands import run_map
    return run_map(args.aircraft, args.wind, Path(args.out), args.band, args.resolution, out,
                   getattr(args, "plant_model", None) or "point_mass")


def cmd_sitl_scene(args: argparse.Namespace) -> int:
    from sitl.commands import run_scene
    return run_scene(args, out)


def cmd_sweep(args: argparse.Namespace) -> int:
    from sitl.commands import run_sweep_command
    return run_sweep_command(args, out)


def cmd_study(args: argparse.Namespace) -> int:
    from sitl.commands import run_study_command
    return run_study_command(args, out)


def cmd_sitl_search(args: argparse.Namespace) -> int:
    from sitl.commands import run_search_command
    return run_search_command(args, out)


def cmd_sitl_serve(args: argparse.Namespace) -> int:
    from sitl.commands import run_sitl
    return run_sitl(args, out)


def cmd_run(args: argparse.Namespace) -> int:
    if args.params:
        from .runtime.config import CompanionConfig
        out.print(_params_table("Companion file tunables (configs/companion/*.yaml)", CompanionConfig))
        return 0
    from .runtime.commands import run_companion
    return run_companion(args, out)


def cmd_demo(args: argparse.Namespace) -> int:
    from .runtime.commands import run_demo
    return run_demo(args, out)


def cmd_preflight(args: argparse.Namespace) -> int:
    from .runtime.commands import run_preflight
    return run_preflight(args, out)


def cmd_log(args: argparse.Namespace) -> int:
    from .flightlog.commands import run_log_command
    return run_log_command(args, out)


def _add_flight_setup_args(p: argparse.ArgumentParser, plant_models: Sequence[str]) -> None:
    """Which aircraft flies in which wind: the batch simulations' common choice."""
    p.add_argument("--aircraft", help="controller's aircraft file (default eclipson_c)")
    p.add_argument("--plant", help="simulated aircraft file (default: same name as --aircraft)")
    p.add_argument("--wind", help="wind file (default ojf_ramp)")
    p.add_argument("--plant-model", choices=plant_models, default=argparse.SUPPRESS,
                   help="simulated aircraft: point_mass (default) or sixdof (rigid body + emulated autopilot)")


def _add_runner_args(p: argparse.ArgumentParser) -> None:
    """Where a batch job's chunks fly (sitl.runner): this machine's cores, or a Dask cluster."""
    p.add_argument("--workers", type=int, help="worker processes of the embedded Dask cluster (default: one per "
                                               "core; 1: in this process, without Dask)")
    p.add_argument("--scheduler", metavar="tcp://HOST:8786", help="fly on an existing Dask cluster (see docs/sitl.md)")
    p.add_argument("--chunk", type=int, metavar="N", help="references per chunk, each one batch (default: one chunk "
                                                          "per worker)")


def _add_live_args(p: argparse.ArgumentParser, default_port: str) -> None:
    """``--live [PORT]`` and ``--live-host``: the Foxglove live view (docs/live.md)."""
    p.add_argument("--live", nargs="?", const="", metavar="PORT",
                   help=f"serve the live view to Foxglove over WebSocket (port {default_port}; needs the live extra: "
                        "pip install 'saos-companion[live]')")
    p.add_argument("--live-host", metavar="HOST", help="address the live view listens on (default 127.0.0.1, this "
                                                      "computer only; 0.0.0.0: every network)")


SIMULATOR_COMMANDS = ("sitl", "sweep", "study", "demo")


def _command(argv: Sequence[str]) -> str | None:
    """The sub-command asked for (the top level has no options that take a value)."""
    return next((a for a in argv if not a.startswith("-")), None)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The whole command line; the simulator's tables are read only when ``command`` is one of its own,
    so the flight path (run, preflight, log) never imports the simulator package."""
    parser = argparse.ArgumentParser(prog="saos", description="SAOS companion: switched INDI soaring control")
    parser.add_argument("--version", action="version", version=f"saos {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    config = sub.add_parser("config", help="check, document and copy configuration files")
    config_sub = config.add_subparsers(dest="config_command", required=True)
    check = config_sub.add_parser("check", help="validate an aircraft file and print the resolved values")
    check.add_argument("file", help="aircraft YAML file, or a bundled name such as eclipson_c")
    check.set_defaults(func=cmd_config_check)
    show = config_sub.add_parser("show", help="print a bundled file to copy and edit (no name: list them)")
    show.add_argument("name", nargs="?", help="KIND/NAME such as companion/default, or NAME where only one kind "
                                              "has it")
    show.set_defaults(func=cmd_config_show)
    params = config_sub.add_parser("params", help="list every tunable with unit, range and meaning")
    params.set_defaults(func=cmd_config_params)

    example = sub.add_parser("example", help="the controller's decisions in a strong and a weak updraft, "
                                             "closed loop against a minimal point mass")
    example.add_argument("--aircraft", default="eclipson_c", help="aircraft file or bundled name")
    example.set_defaults(func=cmd_example)

    if command in SIMULATOR_COMMANDS:
        from sitl.plant import PLANT_MODELS as PLANT_MODEL_CHOICES, YAW_MODES    # the SITL's own (light import)
    else:                       # parsed by their own command only: no choices needed to build them
        PLANT_MODEL_CHOICES, YAW_MODES = None, ()
    sitl = sub.add_parser("sitl", help="the simulated autopilot over MAVLink (default), the feasible-soaring map, "
                                       "simulator tunables")
    sitl.add_argument("--config", default="default", help="SITL file or bundled name (configs/sitl)")
    sitl.add_argument("--flavour", choices=("px4", "ardupilot"), help="autopilot behaviour (default: the file's)")
    sitl.add_argument("--plant-model", choices=PLANT_MODEL_CHOICES,
                      help="simulated aircraft: point_mass or sixdof (default: the file's)")
    sitl.add_argument("--yaw-mode", choices=(*YAW_MODES, "plant"),
                      help="6-DOF: how the emulated autopilot flies yaw (default: the flavour's own; plant: the "
                           "plant file's attitude_loop.yaw_mode)")
    sitl.add_argument("--port", type=int, help="UDP port the vehicle sends its offboard stream to, where the "
                                               "companion listens (default 14540)")
    sitl.add_argument("--gcs-port", type=int, help="UDP port the vehicle sends its ground-station stream to "
                                                   "(default 14550; 0: none)")
    sitl.add_argument("--local-port", type=int, help="the vehicle's own UDP port of the offboard link (default "
                                                     "14580; 0: any free one)")
    sitl.add_argument("--gcs-local-port", type=int, help="the vehicle's own UDP port of the ground-station link "
                                                         "(default 18570; 0: any free one)")
    sitl.add_argument("--bind", help="address the vehicle's sockets bind (default 127.0.0.1)")
    sitl.add_argument("--serial", action="store_true", help="serve the companion link on a pseudo-terminal (a "
                                                             "serial port; its path is printed)")
    sitl.add_argument("--loss", type=float, help="fault: packet loss [%%] each direction")
    sitl.add_argument("--latency", type=float, help="fault: added one-way delay [ms]")
    sitl.add_argument("--jitter", type=float, help="fault: random extra delay 0..this [ms]")
    sitl.add_argument("--nan", type=float, help="fault: telemetry messages with a NaN field [%%]")
    sitl.add_argument("--pose-dropout", metavar="START:DURATION", help="fault: no pose from START for DURATION s")
    sitl.add_argument("--aoa-dropout", metavar="START:DURATION", help="fault: no AoA from START for DURATION s")
    sitl.add_argument("--duration", type=float, help="stop after this many simulated seconds")
    sitl.add_argument("--quiet", action="store_true", help="print nothing")
    sitl.add_argument("--log", metavar="FILE", help="log the simulator's truth (50 Hz) to this MCAP file")
    _add_live_args(sitl, "8766, beside saos run --live's 8765")
    sitl.set_defaults(func=cmd_sitl_serve)
    sitl_sub = sitl.add_subparsers(dest="sitl_command", required=False)
    smap = sitl_sub.add_parser("map", help="draw where zero-throttle hovering is possible (excess-updraft map)")
    smap.add_argument("--aircraft", default="eclipson_c", help="plant file or bundled name (configs/plant)")
    smap.add_argument("--wind", default="ojf_ramp", help="wind file or bundled name (configs/wind)")
    smap.add_argument("--out", default="feasible_map.png", help="PNG to write (default: %(default)s)")
    smap.add_argument("--band", type=float, default=None, help="|excess updraft| [m/s] drawn white (default 0.1)")
    smap.add_argument("--resolution", type=float, default=0.05, help="grid spacing [m] (default: %(default)s)")
    smap.add_argument("--plant-model", choices=PLANT_MODEL_CHOICES, default=argparse.SUPPRESS,
                      help="sixdof also requires the elevator to trim within its throw (default: point_mass)")
    smap.set_defaults(func=cmd_sitl_map)
    ssearch = sitl_sub.add_parser("search", help="the position search's study: from starts outside the zero-throttle "
                                                 "region, how often and how fast BASE and SAOS find it")
    _add_flight_setup_args(ssearch, PLANT_MODEL_CHOICES)
    ssearch.add_argument("--starts", type=int, help="starts per bad place (default 20)")
    ssearch.add_argument("--duration", type=float, help="seconds per run (default 240)")
    ssearch.add_argument("--seed", type=int, help="seed (default 1)")
    ssearch.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                         help="a sweep setting, or a wind.*, plant.* or aircraft.* key (one value), e.g. "
                              "aircraft.controller.search.dwell_s=3")
    ssearch.add_argument("--out", default="search_study.csv", help="per-start CSV (default: %(default)s)")
    _add_runner_args(ssearch)
    ssearch.set_defaults(func=cmd_sitl_search)
    sscene = sitl_sub.add_parser("scene", help="the live view's 3D scene of a field (ramp, jet, zero-throttle soaring "
                                               "region, wind) as a scene file for saos run --live --scene")
    sscene.add_argument("--aircraft", default="eclipson_c", help="plant file or bundled name (configs/plant)")
    sscene.add_argument("--wind", default="ojf_ramp", help="wind file or bundled name (configs/wind)")
    sscene.add_argument("--out", default="scene.json", help="scene file to write (default: %(default)s)")
    sscene.add_argument("--png", help="also draw the scene to this PNG (needs matplotlib)")
    sscene.add_argument("--band", type=float, default=None, help="|excess updraft| [m/s] counted as soaring "
                                                                 "(default 0.1)")
    sscene.add_argument("--resolution", type=float, default=0.05, help="grid spacing [m] (default: %(default)s)")
    sscene.add_argument("--plant-model", choices=PLANT_MODEL_CHOICES, default=argparse.SUPPRESS,
                        help="sixdof also requires the elevator to trim (default: point_mass)")
    sscene.set_defaults(func=cmd_sitl_scene)
    sparams = sitl_sub.add_parser("params", help="list every plant, wind and sweep tunable")
    sparams.set_defaults(func=cmd_sitl_params)

    run = sub.add_parser("run", help="fly: the companion against a real autopilot or `saos sitl`")
    run.add_argument("--config", default="default", help="companion file or bundled name (configs/companion)")
    run.add_argument("--connection", help="mavutil connection string (overrides the file's link.connection)")
    run.add_argument("--engage", choices=("auto", "request"), help="how to engage (overrides the file)")
    run.add_argument("--engage-now", action="store_true", help="with --engage request: ask for the mode at start")
    run.add_argument("--preset", help="preset at start")
    run.add_argument("--duration", type=float, help="stop after this many seconds")
    run.add_argument("--no-view", action="store_true", help="print events instead of the live view")
    run.add_argument("--params", action="store_true", help="list every companion tunable and exit")
    run.add_argument("--log-dir", help="where the MCAP flight log goes (default: the file's log.directory, logs/)")
    run.add_argument("--no-log", action="store_true", help="do not write a flight log")
    _add_live_args(run, "8765, or the file's live.port")
    run.add_argument("--scene", help="the live view's scene: a scene file (saos sitl scene) or a bundled scene name "
                                     "(default: the file's live.scene)")
    run.set_defaults(func=cmd_run)

    pre = sub.add_parser("preflight", help="before a flight: does everything the controller needs arrive from the "
                                           "autopilot, fast enough, with the right parameters?")
    pre.add_argument("--connect", help="mavutil connection string, e.g. /dev/ttyAMA0,921600 (default: the file's)")
    pre.add_argument("--config", default="default", help="companion file or bundled name")
    pre.add_argument("--seconds", type=float, default=4.0, help="how long to measure the inputs (default %(default)s)")
    pre.add_argument("--no-interactive", action="store_true", help="skip the move-the-aircraft frame check")
    pre.set_defaults(func=cmd_preflight)

    demo = sub.add_parser("demo", help="start the SITL and the companion, fly BASE then SAOS, print what happened")
    demo.add_argument("--flavour", choices=("px4", "ardupilot"), default="px4")
    demo.add_argument("--duration", type=float, default=60.0, help="seconds of flight (default %(default)s)")
    demo.add_argument("--plant-model", choices=PLANT_MODEL_CHOICES, default="point_mass",
                      help="the simulated aircraft (default %(default)s)")
    demo.add_argument("--presets", default="BASE,SAOS", metavar="FIRST,SECOND",
                      help="the preset flown first and the one switched to at half time (default %(default)s; "
                           "e.g. BASE,SAOS-F)")
    demo.add_argument("--no-log", action="store_true", help="do not write a flight log (default: logs/)")
    _add_live_args(demo, "8765")
    demo.set_defaults(func=cmd_demo)

    logp = sub.add_parser("log", help="inspect MCAP flight logs: summary, plot, export, recover")
    log_sub = logp.add_subparsers(dest="log_command", required=True)
    for name, text in (("summary", "what happened: channels, states, presets, hover error, failsafes, timing"),
                       ("plot", "the paper's figure (throttle, AoA, attitude, position; switching shaded) and the "
                                "trajectory, as PNG"),
                       ("export", "one CSV per channel"), ("recover", "rewrite a crashed log as a complete one"),
                       ("scene", "the 3D scene the log opens with, and the flight's trail, as PNG")):
        p = log_sub.add_parser(name, help=text)
        p.add_argument("file", help="an MCAP log written by saos run, saos sitl or saos sweep")
        if name in ("plot", "export", "recover", "scene"):
            p.add_argument("--out", help={"plot": "PNG to write (default FILE.png; the trajectory goes to "
                                                  "FILE_trajectory.png)",
                                          "export": "folder for the CSVs (default FILE_csv/)",
                                          "recover": "output file (default FILE_recovered.mcap)",
                                          "scene": "PNG to write (default FILE_scene.png)"}[name])
        p.set_defaults(func=cmd_log)

    sweep = sub.add_parser("sweep", help="the paper's ablation: presets x random references, batched, on every core "
                                         "or a Dask cluster")
    _add_flight_setup_args(sweep, PLANT_MODEL_CHOICES)
    sweep.add_argument("--scenario", nargs="?", const="", metavar="NAME",
                       help="a bundled scenario (configs/scenarios) or scenario file; alone: list them")
    sweep.add_argument("--presets", help="comma-separated presets or 'all' (default all six)")
    sweep.add_argument("--axes", help="reduced variant: yz, xy, both (default: the aircraft file's)")
    sweep.add_argument("--refs", type=int, help="number of reference positions (default 300)")
    sweep.add_argument("--duration", type=float, help="seconds per run (default 100)")
    sweep.add_argument("--seed", type=int, help="seed (default 1)")
    sweep.add_argument("--initial", help="displaced (default), trim or common")
    sweep.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="any sweep setting (see `saos sitl params`), e.g. protocol.drop_s=5")
    sweep.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2",
                       help="fly every value of a parameter: wind.*, plant.*, aircraft.* or sweep.* keys, e.g. "
                            "wind.ojf_ramp.speed_mps=9,10.5,12 (repeat for a grid)")
    sweep.add_argument("--out", help="output folder (default sweep-<date>-<time>)")
    sweep.add_argument("--log-refs", metavar="J,K", help="also write MCAP logs of every preset's run at these "
                                                        "reference indices")
    sweep.add_argument("--no-plots", action="store_true", help="write CSV and JSON only")
    _add_runner_args(sweep)
    sweep.set_defaults(func=cmd_sweep)

    study = sub.add_parser("study", help="the simulator's studies: what makes BASE circle (circling), the gain "
                                         "map (gains)")
    study_sub = study.add_subparsers(dest="study_command", required=True)
    circ = study_sub.add_parser("circling", help="the circling factor study: one sourced factor at a time")
    circ.add_argument("--cases", metavar="I,J", help="case indices (default: all; --list shows them)")
    circ.add_argument("--list", action="store_true", help="list the cases with their sources and exit")
    circ.add_argument("--tables", metavar="ROWS_CSV", help="print the table from a saved rows.csv and exit")
    gains = study_sub.add_parser("gains", help="the gain map: converged / circling / diverged over a grid of "
                                               "longitudinal x vertical position gains, as heat maps")
    gains.add_argument("--x-gains", metavar="K1,K2,...", help="longitudinal position gains [1/s] (default six "
                                                              "from 0.5 to 3)")
    gains.add_argument("--z-gains", metavar="K1,K2,...", help="vertical position gains [1/s] (default six from "
                                                              "0.5 to 3)")
    rob = study_sub.add_parser("robustness", help="the robustness table: BASE, SAOS (yz, xy) and SAOS-F over wind, "
                                                  "ramp, turbulence and tunnel-axis conditions, both airframes and "
                                                  "plants, and the targets against BASE")
    rob.add_argument("--conditions", metavar="I,J", help="condition indices (default: all; --list shows them)")
    rob.add_argument("--held-out", action="store_true", help="fly the conditions outside the table instead")
    rob.add_argument("--airframes", help="comma-separated (default eclipson_c,seal_g1500)")
    rob.add_argument("--plants", help="comma-separated (default point_mass,sixdof)")
    rob.add_argument("--candidate", default="SAOS-F", help="configuration judged against BASE (default %(default)s)")
    rob.add_argument("--list", action="store_true", help="list the conditions and exit")
    rob.add_argument("--tables", metavar="ROWS_CSV", help="print the tables and targets from a saved rows.csv")
    for p in (circ, gains, rob):
        p.add_argument("--scenario", help="sweep scenario the study starts from (default: default)")
        p.add_argument("--presets", help="comma-separated presets (circling: BASE; gains: BASE,SAOS; robustness: "
                                         "BASE,SAOS,SAOS-F)")
        p.add_argument("--axes", help="reduced variant of the switching presets: yz, xy, both")
        p.add_argument("--refs", type=int, help="references per case or cell (default 100)")
        p.add_argument("--duration", type=float, help="seconds per run (default 100)")
        p.add_argument("--seed", type=int, help="seed (default 1)")
        p.add_argument("--out", help="output folder (default <study>-<date>-<time>)")
        _add_runner_args(p)
        p.set_defaults(func=cmd_study)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(_command(argv)).parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as exc:
        for line in exc.messages:
            print(line, file=sys.stderr)  # plain: one line per error, never wrapped
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug, not user input: one line, the traceback on request
        if os.environ.get("SAOS_DEBUG"):
            raise
        print(f"saos: internal error: {type(exc).__name__}: {exc} (set SAOS_DEBUG=1 for the traceback)",
              file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
