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
from .params import ConfigError, declarations, rows

out = Console()


def cmd_config_check(args: argparse.Namespace) -> int:
    cfg = load_aircraft_config(args.file)
    out.print("ok")
    table = Table("key", "value", "unit", "meaning", box=None, pad_edge=False)
    for row in rows(cfg):
        value = list(row.value) if isinstance(row.value, tuple) else row.value
        table.add_row(row.key, str(value), row.unit, row.doc)
    out.print(table)
    return 0


def cmd_config_params(args: argparse.Namespace) -> int:
    table = Table("key", "default", "unit", "range", "meaning", title="Aircraft file tunables")
    for key, spec, default in declarations(AircraftConfig):
        shown_key, shown_default, unit = key, default, spec.unit
        if spec.deg:
            shown_key = key[:-4] + "_deg"
            conv = math.degrees
            shown_default = round(conv(default), 4)
            lo = "" if spec.min is None else f"{conv(spec.min):g}"
            hi = "" if spec.max is None else f"{conv(spec.max):g}"
            unit = "deg"
        else:
            lo = "" if spec.min is None else f"{spec.min:g}"
            hi = "" if spec.max is None else f"{spec.max:g}"
        rng = ", ".join(spec.choices) if spec.choices else (f"[{lo}, {hi}]" if lo or hi else "")
        table.add_row(shown_key, str(list(shown_default) if isinstance(shown_default, tuple) else shown_default),
                      unit, rng, spec.doc)
    out.print(table)
    return 0


def cmd_example(args: argparse.Namespace) -> int:
    from .example import run_example
    return run_example(args.aircraft, out)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="saos", description="SAOS companion: switched INDI soaring control")
    parser.add_argument("--version", action="version", version=f"saos {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    config = sub.add_parser("config", help="check and document aircraft configuration files")
    config_sub = config.add_subparsers(dest="config_command", required=True)
    check = config_sub.add_parser("check", help="validate a file and print the resolved values")
    check.add_argument("file", help="aircraft YAML file, or a bundled name such as eclipson_c")
    check.set_defaults(func=cmd_config_check)
    params = config_sub.add_parser("params", help="list every tunable with unit, range and meaning")
    params.set_defaults(func=cmd_config_params)

    example = sub.add_parser("example", help="the controller's decisions in a strong and a weak updraft, "
                                             "closed loop against a minimal point mass")
    example.add_argument("--aircraft", default="eclipson_c", help="aircraft file or bundled name")
    example.set_defaults(func=cmd_example)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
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
