"""Typed configuration of an aircraft and its SAOS controller, loaded from YAML and validated.

Every tunable is declared once below (meaning, SI unit, range); `saos config check` and
`saos config params` print from these declarations. Values and their sources for the bundled
aircraft are in ``configs/aircraft/*.yaml``.
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from . import bundled
from .params import DEGREE_SUFFIXES, ConfigError, load_section, param, section

DEG = math.pi / 180.0


@dataclass(frozen=True)
class AirframeParams:
    """Mass properties and the controller's thrust model."""

    name: str = param("aircraft", "aircraft name (appears in logs and file names)")
    mass_kg: float = param(0.716, "take-off mass", "kg", min=0.0, min_exclusive=True)
    wing_area_m2: float = param(0.18, "reference wing area S", "m^2", min=0.0, min_exclusive=True)
    air_density_kgpm3: float = param(1.225, "air density rho", "kg/m^3", min=0.5, max=1.5)
    thrust_max_specific_mps2: float = param(
        24.0, "thrust per unit mass at full throttle (thrust model T/m = throttle * this)", "m/s^2",
        min=0.0, min_exclusive=True)
    motor_bandwidth_radps: float = param(
        23.57, "first-order motor model bandwidth used to estimate the thrust state", "rad/s",
        min=0.0, min_exclusive=True)

    @property
    def dynamic_pressure_coefficient(self) -> float:
        """Q = 0.5 * rho * S, in kg/m: lift = Q * V^2 * CL."""
        return 0.5 * self.air_density_kgpm3 * self.wing_area_m2


@dataclass(frozen=True)
class AeroParams:
    """The controller's lift/drag model: a polar table, scaled and offset per aircraft."""

    polar: str = param("naca1410", "bundled polar name or path to a CSV polar table")
    polar_alpha_column: str = param("alpha_deg", "CSV column with the angle of attack in degrees")
    polar_cl_column: str = param("nf_CL_Re150k", "CSV column with the lift coefficient")
    polar_cd_column: str = param("nf_CD_Re150k", "CSV column with the drag coefficient")
    kink_low_rad: float = param(-2.0 * DEG, "lower edge of the laminar-bubble kink left out of the fit",
                                "rad", deg=True)
    kink_high_rad: float = param(1.0 * DEG, "upper edge of the laminar-bubble kink left out of the fit",
                                 "rad", deg=True)
    aoa_scale: float = param(0.9, "alpha scale s_a: model alpha = alpha / s_a - o_a", min=0.1, max=10.0)
    aoa_offset_rad: float = param(0.0, "alpha offset o_a", "rad", deg=True)
    cl_scale: float = param(0.6, "lift scale s_CL: CL = s_CL * CL_polar + o_CL", min=0.0, max=10.0)
    cl_offset: float = param(0.0, "lift offset o_CL", min=-2.0, max=2.0)
    cd_scale: float = param(0.6, "drag scale s_CD: CD = s_CD * CD_polar + o_CD", min=0.0, max=10.0)
    cd_offset: float = param(0.0, "drag offset o_CD (parasite drag of the airframe)", min=-1.0, max=1.0)
    induced_drag_factor: float = param(0.0, "induced drag k_i: CD += k_i CL^2 (1 / (pi e AR) for a finite wing; "
                                       "0: the polar is the whole aircraft's)", min=0.0, max=1.0)
    pitch_lift_slope_per_rad: float = param(
        5.0, "BASE model: lift slope dCL/dtheta with pitch standing in for AoA", "1/rad",
        min=0.0, max=20.0)

    def check(self) -> list[tuple[str, str]]:
        if self.kink_low_rad >= self.kink_high_rad:
            return [("kink_high_deg", "must be above kink_low_deg")]
        return []


@dataclass(frozen=True)
class WlsParams:
    """Weighted least-squares allocation: min |gamma Wv (G du - v)|^2 + |Wu (du - du_pref)|^2."""

    gamma: float = param(1000.0, "priority of meeting v over the preferences (objective weight gamma^2)",
                         min=0.0, min_exclusive=True)
    wv: tuple[float, float, float] = param((1.0, 1.0, 3.0), "axis weights Wv (x, y, z)", min=0.0)
    wu: tuple[float, float, float] = param((1.0, 1.0, 1.0), "control weights Wu (roll, pitch, thrust)",
                                           min=0.0, min_exclusive=True)
    reduced_wv: tuple[float, float] = param((1.0, 1.0), "axis weights of the reduced 2-axis problem",
                                            min=0.0)
    reduced_wu: tuple[float, float] = param((1.0, 1.0), "control weights (roll, pitch) of the reduced problem",
                                            min=0.0, min_exclusive=True)


@dataclass(frozen=True)
class SwitchingParams:
    """When the full solution pins thrust at zero, solve a reduced 2-axis problem instead."""

    reduced_axes: str = param("yz", "axes kept by the reduced problem: yz (lateral + vertical) "
                                    "or xy (longitudinal + lateral)", choices=("yz", "xy"))
    release_margin_mps2: float = param(
        0.0, "hysteresis: stay reduced until the full solution's thrust exceeds zero by this", "m/s^2",
        min=0.0, max=10.0)
    min_hold_s: float = param(0.0, "hysteresis: stay reduced at least this long", "s", min=0.0, max=10.0)
    height_float_m: float = param(0.15, "presets with a bounded height float: in the reduced xy problem the "
                                  "height error is left alone within this band", "m", min=0.0, max=2.0)
    height_float_ramp_m: float = param(0.10, "... and its weight grows over this much more error ...", "m",
                                       min=0.01, max=2.0)
    height_float_weight: float = param(0.3, "... to this, relative to the along-wind row's: the height comes back "
                                       "as far as a compromise with the along-wind position allows", min=0.0,
                                       max=100.0)


@dataclass(frozen=True)
class SearchParams:
    """Soaring position search (AOSoar): move the reference to where throttle and motion are least."""

    enabled: bool = param(False, "run the search (it can also be started in flight)")
    rate_hz: float = param(10.0, "search update rate", "Hz", min=1.0, max=100.0)
    throttle_weight: float = param(1.0, "cost per unit of throttle (0..1)", min=0.0)
    speed_weight: float = param(0.05, "cost per m/s of along-wind plus vertical ground speed", "s/m", min=0.0)
    pitch_rate_weight: float = param(0.02, "cost per rad/s of pitch rate", "s/rad", min=0.0)
    arrival_radius_m: float = param(0.15, "within this of the reference counts as arrived", "m", min=0.01)
    dwell_s: float = param(5.0, "time to stay arrived before the cost is judged", "s", min=0.5)
    timeout_s: float = param(15.0, "judge the cost anyway after this long without arriving", "s", min=1.0)
    follow_radius_m: float = param(0.4, "an aircraft pushed farther than this from the reference takes the reference "
                                   "with it (it cannot hold there; 0: never)", "m", min=0.0)
    pushed_climb_m: float = param(0.3, "an aircraft pushed away at idle throttle has more updraft than it can use: the "
                                  "reference it takes along goes this much higher (0: at the aircraft)", "m", min=0.0)
    idle_throttle: float = param(0.01, "throttle at or below this counts as idle for pushed_climb_m", min=0.0, max=1.0)
    cost_threshold: float = param(0.03, "a mean cost at or below this is good enough: stay", min=0.0)
    step_fine_m: float = param(0.05, "step when the cost is below 1.5 x the threshold", "m", min=0.0)
    step_small_m: float = param(0.1, "step when the cost is 1.5..3 x the threshold", "m", min=0.0)
    step_mid_m: float = param(0.2, "step when the cost is 3..5 x the threshold", "m", min=0.0)
    step_big_m: float = param(0.3, "step when the cost is above 5 x the threshold", "m", min=0.0)
    max_steps: int = param(200, "after this many moves, go back to the best position found and stay", min=1)
    box_ned_m: tuple[float, float, float, float, float, float] = param(
        (-1.5, 2.5, -1.0, 1.0, -3.6, -0.8), "the reference stays inside x_min, x_max, y_min, y_max, z_min, z_max",
        "m")
    min_height_m: float = param(0.8, "and at least this high above the floor (NED z = 0)", "m", min=0.0)
    seed: int = param(0, "seed of the random first direction", min=0)


@dataclass(frozen=True)
class ResearchOptions:
    """Reproduction aids and study options; all off by default (see docs/controller.md)."""

    allocation_frame: str = param("ned", "frame in which the allocation is posed: ned (paper) or heading",
                                  choices=("ned", "heading"))
    anchor_thrust_bounds: bool = param(
        False, "original: thrust bounds in motor units (0..motor_full_scale) against an m/s^2 increment")
    anchor_motor_full_scale: float = param(9600.0, "original: motor command at full throttle", "PPRZ",
                                           min=1.0)
    anchor_active_set: bool = param(
        False, "original: active-set solver with feasibility tolerance 1.0 and at most 10 iterations")
    anchor_thrust_from_pitch: bool = param(False, "original: thrust in G_T guessed as g*sin(theta)")
    anchor_unit_mass: bool = param(False, "original: implicit 1 kg mass in L, dL/dalpha, dD/dalpha")


@dataclass(frozen=True)
class ControllerParams:
    """The INDI outer loop: gains, bounds, filter, allocation and switching."""

    rate_hz: float = param(100.0, "control loop rate", "Hz", min=10.0, max=1000.0)
    gravity_mps2: float = param(9.81, "gravitational acceleration", "m/s^2", min=9.7, max=9.9)
    preset: str = param("SAOS", "controller configuration", choices=(
        "BASE", "AOS-A", "AOS-D", "AOS-E", "AOS-SW", "AOS-E-SW", "SAOS"))
    position_gain_per_s: tuple[float, float, float] = param(
        (1.0, 1.0, 1.0), "position error -> speed setpoint gains (N, E, D)", "1/s", min=0.0, max=20.0)
    speed_gain_per_s: tuple[float, float, float] = param(
        (1.2, 1.5, 1.2), "speed error -> acceleration setpoint gains (N, E, D)", "1/s", min=0.0, max=20.0)
    climb_speed_max_mps: float = param(4.0, "largest commanded climb speed", "m/s", min=0.0, min_exclusive=True)
    descent_speed_max_mps: float = param(4.0, "largest commanded descent speed", "m/s", min=0.0,
                                         min_exclusive=True)
    accel_up_max_mps2: float = param(4.5, "largest upward acceleration setpoint", "m/s^2", min=0.0)
    accel_down_max_mps2: float = param(4.0, "largest downward acceleration setpoint", "m/s^2", min=0.0)
    accel_horizontal_base_mps2: float = param(
        3.0, "horizontal acceleration setpoint bound at zero airspeed", "m/s^2", min=0.0)
    accel_horizontal_per_airspeed_mps2: float = param(
        5.0, "added to that bound at the cruise airspeed (linear in airspeed)", "m/s^2", min=0.0)
    cruise_airspeed_mps: float = param(12.0, "cruise airspeed scaling the horizontal bound", "m/s",
                                       min=1.0)
    accel_error_horizontal_max_mps2: float = param(6.0, "bound on each horizontal component of v", "m/s^2",
                                                   min=0.0, min_exclusive=True)
    accel_error_vertical_max_mps2: float = param(9.0, "bound on the vertical component of v", "m/s^2",
                                                 min=0.0, min_exclusive=True)
    filter_cutoff_hz: float = param(5.0, "2nd-order Butterworth cutoff for acceleration, attitude, thrust, "
                                         "AoA and airspeed", "Hz", min=0.1)
    max_bank_rad: float = param(30.0 * DEG, "bank limit", "rad", deg=True, min=1.0 * DEG, max=80.0 * DEG)
    pitch_min_rad: float = param(-30.0 * DEG, "lowest pitch", "rad", deg=True, min=-80.0 * DEG, max=0.0)
    pitch_max_rad: float = param(15.0 * DEG, "highest pitch", "rad", deg=True, min=0.0, max=80.0 * DEG)
    critical_aoa_rad: float = param(0.25, "AoA pitch limit alpha_max: theta_max = alpha_max - alpha + theta",
                                    "rad", deg=True, min=0.0, max=40.0 * DEG)
    aoa_model_min_rad: float = param(-0.51, "AoA clamp before the lift/drag model (low)", "rad", deg=True)
    aoa_model_max_rad: float = param(0.34, "AoA clamp before the lift/drag model (high)", "rad", deg=True)
    vane_min_airspeed_mps: float = param(
        6.3, "below it the vane is not trusted: pitch stands in for AoA and the model airspeed is floored "
             "here", "m/s", min=0.0)
    aoa_limit_min_airspeed_mps: float = param(7.0, "AoA pitch limit active only above this airspeed", "m/s",
                                              min=0.0)
    wls: WlsParams = section(WlsParams)
    switching: SwitchingParams = section(SwitchingParams)
    research: ResearchOptions = section(ResearchOptions)
    search: SearchParams = section(SearchParams)

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    def check(self) -> list[tuple[str, str]]:
        problems = []
        if self.filter_cutoff_hz >= 0.5 * self.rate_hz:
            problems.append(("filter_cutoff_hz", f"must be below half the loop rate ({0.5 * self.rate_hz:g} Hz)"))
        if self.aoa_model_min_rad >= self.aoa_model_max_rad:
            problems.append(("aoa_model_max_deg", "must be above aoa_model_min_deg"))
        return problems


@dataclass(frozen=True)
class AircraftConfig:
    """One aircraft file: the airframe, its aerodynamic model and its controller."""

    airframe: AirframeParams = section(AirframeParams)
    aero: AeroParams = section(AeroParams)
    controller: ControllerParams = section(ControllerParams)


CONFIG_DIR = bundled.root()


def resolve_config_path(name_or_path: str | Path, kind: str = "aircraft") -> Path:
    """A path as given (relative to the working directory), or the name of a bundled file of that kind
    (``eclipson_c``, ``ojf_ramp``)."""
    path = Path(name_or_path)
    if path.exists() or path.suffix or len(path.parts) > 1:
        return path
    return bundled.path(kind, str(name_or_path))


def resolve_aircraft_path(name_or_path: str | Path) -> Path:
    """A path as given, or the name of a bundled aircraft file (``eclipson_c``)."""
    return resolve_config_path(name_or_path, "aircraft")


def apply_overrides(data: Any, overrides: dict[str, Any] | None, where: str) -> Any:
    """Set dotted keys (``ojf_ramp.speed_mps``) in parsed YAML before validation (sweeps vary them)."""
    if not overrides:
        return data
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise ConfigError([f"{where}: <top>: expected a mapping, got {type(data).__name__}"])
    data = copy.deepcopy(data)
    for dotted, value in overrides.items():
        node = data
        *parents, leaf = dotted.split(".")
        for key in parents:
            child = node.get(key)
            if child is None:
                child = node[key] = {}
            if not isinstance(child, dict):
                raise ConfigError([f"{where}: {dotted}: {key} is not a section"])
            node = child
        for rad, deg in DEGREE_SUFFIXES:      # a new value in one unit replaces the file's in the other
            if leaf.endswith(deg):
                node.pop(leaf[:-len(deg)] + rad, None)
                break
            if leaf.endswith(rad):
                node.pop(leaf[:-len(rad)] + deg, None)
                break
        node[leaf] = value
    return data


def load_config_file(cls: type, name_or_path: str | Path, kind: str,
                     overrides: dict[str, Any] | None = None) -> Any:
    """Read, override and validate one YAML file into ``cls``; raise ConfigError listing every problem."""
    path = resolve_config_path(name_or_path, kind)
    data = apply_overrides(read_yaml(path), overrides, str(path))
    errors: list[str] = []
    obj = load_section(cls, data, str(path), errors)
    if errors:
        raise ConfigError(errors)
    return obj


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, reading exponents without a dot or sign (``1e-3``, ``2e5``) as numbers."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def _duplicate_keys(root: yaml.Node) -> list[tuple[int, str, int]]:
    """(line, dotted key, first line) of every key given twice in one mapping (YAML keeps the last)."""
    found: list[tuple[int, str, int]] = []
    stack: list[tuple[yaml.Node, str]] = [(root, "")]
    visited: set[int] = set()       # aliases share nodes: visit each once
    while stack:
        node, prefix = stack.pop()
        if id(node) in visited:
            continue
        visited.add(id(node))
        if isinstance(node, yaml.MappingNode):
            first: dict[str, int] = {}
            for key, value in node.value:
                name = key.value if isinstance(key, yaml.ScalarNode) else "?"
                line = key.start_mark.line + 1
                if name in first and name != "<<":
                    found.append((line, f"{prefix}{name}", first[name]))
                first.setdefault(name, line)
                stack.append((value, f"{prefix}{name}."))
        elif isinstance(node, yaml.SequenceNode):
            stack.extend((item, f"{prefix}{i}.") for i, item in enumerate(node.value))
    return sorted(found)


def read_yaml(path: Path) -> Any:
    """Parse a YAML file, turning every way it can fail into one ConfigError line."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError([f"{path}: no such file"]) from None
    except IsADirectoryError:
        raise ConfigError([f"{path}: cannot read: is a directory, not a file"]) from None
    except OSError as exc:
        raise ConfigError([f"{path}: cannot read: {exc.strerror or exc}"]) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        bad = f"byte 0x{raw[exc.start]:02x} on line {line}"
        raise ConfigError([f"{path}: cannot read: not UTF-8 text ({bad})"]) from None
    try:
        data, duplicates = _parse(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        loc = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError([f"{path}: not valid YAML{loc}: {problem}"]) from None
    except RecursionError:
        raise ConfigError([f"{path}: not valid YAML: nested too deeply"]) from None
    if duplicates:
        raise ConfigError([f"{path}: {key}: given twice (lines {first} and {line}; YAML would keep the last)"
                           for line, key, first in duplicates])
    return data


def _parse(text: str) -> tuple[Any, list[tuple[int, str, int]]]:
    """The document of ``text`` and its duplicate keys (nothing is built if there are any)."""
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        duplicates = [] if node is None else _duplicate_keys(node)
        return (None if node is None or duplicates else loader.construct_document(node)), duplicates
    finally:
        loader.dispose()


def load_aircraft_config(name_or_path: str | Path,
                         overrides: dict[str, Any] | None = None) -> AircraftConfig:
    """Load and validate an aircraft file; raise ConfigError listing every problem."""
    path = resolve_aircraft_path(name_or_path)
    data = apply_overrides(read_yaml(path), overrides, str(path))
    errors: list[str] = []
    cfg = load_section(AircraftConfig, data, str(path), errors)
    if not errors:
        try:
            from .control.aero import load_polar
            load_polar(cfg.aero, base_dir=path.parent)
        except ConfigError as exc:
            errors.extend(f"{path}: aero.polar: {message}" for message in exc.messages)
    if errors:
        raise ConfigError(errors)
    return cfg
