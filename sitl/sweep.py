"""``saos sweep``: the paper's ablation (§IV) — presets x random references x T seconds, batched.

1. References: ``references`` seeded random points — by default (``region: excess``) where the
   base configuration's zero-throttle excess updraft is within +-``region_excess_mps``: on both sides
   of the feasible set, some needing throttle, some with too much updraft, as a random draw over
   "the wind field" gives, without spending most draws where nothing can hover; or a NED box. All
   lie within +-``across_m`` of the jet axis and at least ``reference_margin_m`` inside the flyable
   field. Every preset flies the same references, and every value of a varied parameter too.
2. Starts, zero ground speed in hover trim (``plant.trim``): ``trim`` at the reference, ``displaced``
   from it by a seeded uniform offset within ``offset_m`` (along, across, up; the paper's
   "randomised initial positions", the default), or one ``common`` start point.
3. All runs of one parameter setting fly together in one batch (``batch.BatchFlight``) with the
   real controller; ``metrics.Metrics`` applies the paper's protocol online.
4. ``summarise`` makes the Table-I rows; ``outputs`` writes CSV/JSON and PNGs.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from saos_companion.config import AircraftConfig, load_aircraft_config
from saos_companion.control.presets import PAPER_PRESETS, PRESETS, preset_flags
from saos_companion.params import ConfigError, load_section, param, section

from .batch import BatchFlight, SimParams, Tick, initial_state
from .feasibility import DEFAULT_BAND_MPS, compute_map, slice_for
from .metrics import Metrics, ProtocolParams
from .plant.aero import PlantAero, plant_aero
from .plant.config import PlantConfig, load_plant_config
from .plant.trim import excess_updraft, hover_trim
from .wind import WindConfig, build_wind, load_wind_config, steady_wind

VARIANTS = ("yz", "xy")
TRAJECTORY_RATE_HZ = 10.0
SCOPES = ("sweep", "wind", "plant", "aircraft")


@dataclass(frozen=True)
class SweepParams:
    aircraft: str = param("eclipson_c", "controller's aircraft file (bundled name or path)")
    plant: str = param("", "simulated aircraft file (default: the plant of the same name)")
    wind: str = param("ojf_ramp", "wind file (bundled name or path)")
    presets: str = param("all", "comma-separated presets, or 'all' for the paper's six")
    axes: str = param("config", "reduced variant of the switching presets: yz, xy, both, or the aircraft "
                      "file's setting", choices=("config", "yz", "xy", "both"))
    references: int = param(300, "number of random reference positions", min=1, max=100000)
    duration_s: float = param(100.0, "flight time per run", "s", min=1.0, max=3600.0)
    seed: int = param(1, "seed of references, starts, noise and turbulence", min=0)
    initial: str = param("displaced", "start: in trim at the reference, displaced from it, or one common point",
                         choices=("displaced", "trim", "common"))
    offset_m: tuple[float, float, float] = param((0.5, 0.2, 0.3), "largest start offset along, across, up",
                                                 "m", min=0.0)
    common_start_ned_m: tuple[float, float, float] = param((1.0, 0.0, -2.8), "the common start point", "m")
    region: str = param("excess", "where references are drawn: where |excess updraft| <= region_excess_mps, or "
                        "a box", choices=("excess", "box"))
    region_excess_mps: float = param(0.5, "references where the zero-throttle excess updraft is within +- this",
                                     "m/s", min=0.0)
    region_padding_m: float = param(0.3, "padding of the search box around the feasible set", "m", min=0.0)
    across_m: float = param(0.3, "references lie within +- this across the jet axis", "m", min=0.0)
    box_ned_m: tuple[float, float, float, float, float, float] = param(
        (0.0, 2.0, -0.3, 0.3, -3.2, -1.5), "region box: x_min, x_max, y_min, y_max, z_min, z_max (NED)", "m")
    reference_margin_m: float = param(0.3, "references at least this far inside the flyable field", "m",
                                      min=0.0)
    feasible_band_mps: float = param(DEFAULT_BAND_MPS, "|excess updraft| counted as zero-throttle feasible",
                                     "m/s", min=0.0)
    log_references: str = param("", "comma-separated reference indices whose runs (every preset) are also "
                                "written as MCAP logs of the truth into the output folder")
    protocol: ProtocolParams = section(ProtocolParams)
    sim: SimParams = section(SimParams)

    def logged_references(self) -> list[int]:
        try:
            out = [int(v) for v in self.log_references.split(",") if v.strip()]
        except ValueError:
            raise ConfigError([f"sweep: log_references: expected indices like 0,3, got {self.log_references!r}"]) from None
        bad = [j for j in out if not 0 <= j < self.references]
        if bad:
            raise ConfigError([f"sweep: log_references: {bad} outside 0..{self.references - 1}"])
        return out

    def preset_list(self) -> list[str]:
        if self.presets.strip().lower() == "all":
            return list(PAPER_PRESETS)
        names = [p.strip().upper() for p in self.presets.split(",") if p.strip()]
        for name in names:
            if name not in PRESETS:
                raise ConfigError([f"sweep: presets: unknown preset {name!r}; expected one of "
                                   f"{', '.join(PRESETS)}"])
        return names

    def variants(self, aircraft: AircraftConfig) -> list[str]:
        if self.axes == "config":
            return [aircraft.controller.switching.reduced_axes]
        return list(VARIANTS) if self.axes == "both" else [self.axes]


def load_sweep_params(values: dict[str, Any] | None = None) -> SweepParams:
    """Sweep settings from dotted keys (``references``, ``protocol.drop_s``), validated."""
    data: dict[str, Any] = {}
    for dotted, value in (values or {}).items():
        node = data
        *parents, leaf = dotted.split(".")
        for key in parents:
            node = node.setdefault(key, {})
        node[leaf] = value
    errors: list[str] = []
    params = load_section(SweepParams, data, "sweep", errors)
    if errors:
        raise ConfigError(errors)
    return params


@dataclass
class Setting:
    """One point of the varied-parameter grid, resolved into loaded configurations."""

    label: str
    values: dict[str, Any]
    sweep: SweepParams
    aircraft: AircraftConfig
    plant: PlantConfig
    aero: PlantAero
    wind_cfg: WindConfig


def parse_vary(items: list[str]) -> list[tuple[str, list[Any]]]:
    """``scope.key=v1,v2`` -> [(scope.key, [v1, v2])]; values are YAML scalars."""
    import yaml
    out = []
    for item in items:
        if "=" not in item:
            raise ConfigError([f"--vary {item}: expected KEY=VALUE1,VALUE2,... (e.g. wind.ojf_ramp.speed_mps=9,10.5)"])
        key, raw = item.split("=", 1)
        scope = key.split(".", 1)[0]
        if scope not in SCOPES or "." not in key:
            raise ConfigError([f"--vary {item}: the key must start with one of {', '.join(s + '.' for s in SCOPES)}"])
        values = []
        for text in raw.split(","):
            try:
                values.append(yaml.safe_load(text))
            except yaml.YAMLError:
                raise ConfigError([f"--vary {item}: {text!r} is not a value"]) from None
        if not values or any(v is None for v in values):
            raise ConfigError([f"--vary {item}: empty value"])
        out.append((key, values))
    return out


def resolve_settings(base: SweepParams, vary: list[tuple[str, list[Any]]],
                     sweep_values: dict[str, Any] | None = None,
                     fixed: dict[str, Any] | None = None) -> list[Setting]:
    """The cartesian product of the varied values, each loaded and validated (all errors at once).

    ``fixed`` holds scoped keys (``wind.ojf_ramp.speed_mps``) set in every setting beneath the varied
    ones — a scenario's changes from the bundled files; they do not appear in the labels."""
    combos = list(itertools.product(*[[(k, v) for v in values] for k, values in vary])) or [()]
    settings, errors = [], []
    for key in fixed or {}:
        if key.split(".", 1)[0] not in SCOPES or "." not in key:
            errors.append(f"{key}: the key must start with one of {', '.join(s + '.' for s in SCOPES)}")
    if errors:
        raise ConfigError(errors)
    for combo in combos:
        values = dict(combo)
        scoped: dict[str, dict[str, Any]] = {s: {} for s in SCOPES}
        for key, value in {**(fixed or {}), **values}.items():
            scope, rest = key.split(".", 1)
            scoped[scope][rest] = value
        try:
            sweep = load_sweep_params({**(sweep_values or {}), **scoped["sweep"]}) if scoped["sweep"] else base
            aircraft = load_aircraft_config(sweep.aircraft, scoped["aircraft"])
            plant_name = sweep.plant or sweep.aircraft
            plant = load_plant_config(plant_name, scoped["plant"])
            aero = plant_aero(plant, plant_name)
            wind_cfg = load_wind_config(sweep.wind, scoped["wind"])
            sweep.preset_list()
            sweep.logged_references()
        except ConfigError as exc:
            errors.extend(exc.messages)
            continue
        label = ", ".join(f"{k}={v}" for k, v in values.items()) or "default"
        settings.append(Setting(label, values, sweep, aircraft, plant, aero, wind_cfg))
    if errors:
        raise ConfigError(list(dict.fromkeys(errors)))
    return settings


# --- references and starts -----------------------------------------------------------------

def _axis_heading(setting: Setting, field_) -> float:
    return slice_for(setting.wind_cfg, field_)["axis_heading_rad"]


def _inside_with_margin(field_, x, y, z, margin: float) -> np.ndarray:
    ok = field_.inside(x, y, z)
    if margin > 0.0:
        for dx, dy, dz in ((margin, 0, 0), (-margin, 0, 0), (0, margin, 0), (0, -margin, 0), (0, 0, margin),
                           (0, 0, -margin)):
            ok &= field_.inside(x + dx, y + dy, z + dz)
    return ok


def reference_box(setting: Setting, field_) -> tuple[float, ...]:
    """NED box references are drawn from (x_min, x_max, y_min, y_max, z_min, z_max)."""
    sw = setting.sweep
    if sw.region == "box":
        return sw.box_ned_m
    cut = slice_for(setting.wind_cfg, field_)
    heading = cut["axis_heading_rad"]
    fmap = compute_map(setting.plant, setting.aero, field_, band_mps=sw.feasible_band_mps, **cut)
    f = fmap.feasible
    if not f.any():
        raise ConfigError([f"sweep: no zero-throttle feasible point in wind {sw.wind!r} for plant "
                           f"{setting.plant.name!r} (see `saos sitl map`); give region: box"])
    xs, ys, zs = fmap.x_ned[f], fmap.y_ned[f], fmap.z_ned[f]
    pad = sw.region_padding_m
    pad_x = pad + sw.across_m * abs(math.sin(heading))
    pad_y = pad * abs(math.sin(heading)) + sw.across_m * abs(math.cos(heading))
    return (xs.min() - pad_x, xs.max() + pad_x, ys.min() - pad_y, ys.max() + pad_y, zs.min() - pad, zs.max() + pad)


def draw_references(setting: Setting, field_, rng: np.random.Generator) -> np.ndarray:
    """(3, M) seeded references inside the box and the flyable field (with the margin)."""
    sw = setting.sweep
    x0, x1, y0, y1, z0, z1 = reference_box(setting, field_)
    chosen: list[np.ndarray] = []
    need = sw.references
    for _ in range(200):
        k = max(4 * need, 64)
        pts = np.stack([rng.uniform(x0, x1, k), rng.uniform(y0, y1, k), rng.uniform(z0, z1, k)])
        ok = _inside_with_margin(field_, *pts, sw.reference_margin_m)
        if sw.region == "excess":
            excess = excess_updraft(setting.plant, setting.aero, field_.components(0.0, *pts))
            ok &= np.abs(np.nan_to_num(excess, nan=np.inf)) <= sw.region_excess_mps
        chosen.extend(pts[:, ok].T)
        if len(chosen) >= need:
            return np.array(chosen[:need]).T
    raise ConfigError([f"sweep: could not place {need} references at least {sw.reference_margin_m} m inside the "
                       "flyable field and the region; lower reference_margin_m, widen region_excess_mps or give a box"])


def draw_starts(setting: Setting, field_, refs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    sw = setting.sweep
    m = refs.shape[1]
    if sw.initial == "trim":
        return refs.copy()
    if sw.initial == "common":
        return np.tile(np.array(sw.common_start_ned_m, dtype=float)[:, None], (1, m))
    heading = _axis_heading(setting, field_)
    along, across = (math.cos(heading), math.sin(heading)), (-math.sin(heading), math.cos(heading))
    starts = refs.copy()
    todo = np.ones(m, dtype=bool)
    for _ in range(50):
        k = int(todo.sum())
        if k == 0:
            break
        oa, oc, ou = (rng.uniform(-o, o, k) for o in sw.offset_m)
        cand = refs[:, todo] + np.stack([oa * along[0] + oc * across[0], oa * along[1] + oc * across[1], -ou])
        ok = _inside_with_margin(field_, *cand, 0.5 * sw.reference_margin_m)
        idx = np.nonzero(todo)[0]
        starts[:, idx[ok]] = cand[:, ok]
        todo[idx[ok]] = False
    return starts   # rows still todo start at their reference


# --- running -------------------------------------------------------------------------------

@dataclass
class Group:
    preset: str
    variant: str          # "yz"/"xy" for switching presets, "-" for the others
    rows: slice
    position_gain_per_s: tuple[float, float, float] | None = None   # None: the aircraft file's (a gain study sets it)


@dataclass
class SettingResult:
    setting: Setting
    refs: np.ndarray       # (3, M)
    starts: np.ndarray     # (3, M)
    groups: list[Group]
    metrics: dict[str, Any]
    trajectory_t: np.ndarray
    trajectory: np.ndarray  # (T, 3, N) float32
    axis_heading_rad: float
    wall_s: float
    run_logs: dict = field(default_factory=dict)   # (preset, variant, reference) -> recorded truth
    reference_ids: np.ndarray | None = None        # the sweep's index of each reference (None: 0..M-1)
    cpu_s: float = 0.0                             # CPU time of the flight's thread (wall_s less waiting)

    def reference_index(self, j: int) -> int:
        return j if self.reference_ids is None else int(self.reference_ids[j])


@dataclass
class SweepResult:
    settings: list[SettingResult] = field(default_factory=list)
    outcome: Any = None          # the runner's Outcome (failures, missing runs, chunks, wall time)

    @property
    def wall_s(self) -> float:
        return self.outcome.wall_s if self.outcome is not None else sum(s.wall_s for s in self.settings)


def plan_groups(presets: list[str], variants: list[str], m: int) -> list[Group]:
    groups, start = [], 0
    for i, variant in enumerate(variants):
        for preset in presets:
            flags = preset_flags(preset)
            own = flags.reduced_axes if flags.switching else "-"     # a preset with its own variant
            if (not flags.switching or own) and i > 0:
                continue          # the variant only matters with switching: fly the others once
            groups.append(Group(preset, own or variant, slice(start, start + m)))
            start += m
    return groups


def run_setting(setting: Setting, refs: np.ndarray, starts: np.ndarray,
                progress: Callable[[float], None] | None = None,
                timings: dict[str, list[int]] | None = None,
                probes: Sequence[Callable[[Tick, BatchFlight], None]] = (),
                groups: list[Group] | None = None, record_trajectory: bool = True,
                first_reference: int = 0) -> SettingResult:
    """Fly one setting; ``probes`` see every controller tick with the flight (for studies that need
    more than the metrics); ``groups`` replaces the setting's preset x variant plan (each group
    ``refs.shape[1]`` consecutive rows, optionally with its own position gains).

    ``refs`` may be a chunk of a sweep's references whose first is the sweep's reference
    ``first_reference``: the noise streams are keyed on that global index (``sitl.noise``), so the
    runs fly as in the whole sweep's batch (``sitl.runner`` splits sweeps this way)."""
    import time
    sw = setting.sweep
    m = refs.shape[1]
    groups = groups or plan_groups(sw.preset_list(), sw.variants(setting.aircraft), m)
    n = m * len(groups)
    field_ = build_wind(setting.wind_cfg, n=n, seed=sw.seed + 1, streams=m, first=first_reference)   # paired
    R = np.tile(refs, (1, len(groups)))
    S = np.tile(starts, (1, len(groups)))
    presets = [g.preset for g in groups for _ in range(m)]
    axes = [g.variant if g.variant != "-" else "yz" for g in groups for _ in range(m)]
    steady = steady_wind(setting.wind_cfg)
    trim = hover_trim(setting.plant, setting.aero, steady.components(0.0, *S))
    heading = _axis_heading(setting, steady)
    flight = BatchFlight(setting.aircraft, setting.plant, setting.aero, field_, R, np.full(n, heading),
                         initial_state(trim, S), presets, axes, sw.sim, seed=sw.seed + 2,
                         stall_time_s=sw.protocol.stall_time_s, noise_streams=m,
                         noise_first=first_reference)
    for g in groups:
        if g.position_gain_per_s is not None:
            flight.ctrl.set_gains(position_per_s=g.position_gain_per_s, rows=g.rows)
    metrics = Metrics(sw.protocol, R, heading, sw.duration_s)
    every = max(int(round(1.0 / (TRAJECTORY_RATE_HZ * setting.aircraft.controller.period_s))), 1)
    traj_t: list[float] = []
    traj: list[np.ndarray] = []
    ticks = [0]
    logged = {(g.preset, g.variant, j): g.rows.start + j - first_reference for g in groups
              for j in sw.logged_references() if first_reference <= j < first_reference + m}
    run_logs: dict = {key: [] for key in logged}

    def observe(tick: Tick) -> None:
        s = tick.state
        metrics.add(tick.t, s.x, s.y, s.z, tick.throttle, s.roll, tick.reduced)
        for reason in ("stall", "left"):
            metrics.diverge(tick.t, flight.frozen(reason), reason)
        flight.freeze(~metrics.active, "std")
        for key, row in logged.items():
            run_logs[key].append((tick.t, s.x[row], s.y[row], s.z[row], s.vx[row], s.vy[row], s.vz[row], s.roll[row],
                                  s.pitch[row], s.yaw[row], s.thrust_n[row], tick.aoa_rad[row], tick.throttle[row],
                                  bool(tick.reduced[row]), bool(tick.active[row])))
        if record_trajectory and ticks[0] % every == 0:
            traj_t.append(tick.t)
            traj.append(np.stack([s.x, s.y, s.z]).astype(np.float32))
        ticks[0] += 1

    t0, c0 = time.perf_counter(), time.thread_time()
    flight.run(sw.duration_s, [observe, *(lambda tick, probe=probe: probe(tick, flight) for probe in probes)],
               progress, timings)
    result = metrics.finish(sw.duration_s)
    trajectory = np.array(traj) if traj else np.zeros((0, 3, n), dtype=np.float32)
    return SettingResult(setting, refs, starts, groups, result, np.array(traj_t), trajectory, heading,
                         time.perf_counter() - t0, run_logs, cpu_s=time.thread_time() - c0)


def sweep_jobs(settings: list[Setting]) -> list[Any]:
    """One runner job per setting, all at the references and starts drawn in the first setting."""
    from .jobs import SettingJob
    base = settings[0]
    rng = np.random.default_rng(base.sweep.seed)
    field_ = steady_wind(base.wind_cfg)
    refs = draw_references(base, field_, rng)
    starts = draw_starts(base, field_, refs, rng)
    return [SettingJob(setting, refs, starts) for setting in settings]


def run_sweep(settings: list[Setting], options: Any = None, progress: Callable[[int, int, float], None] | None = None,
              on_piece: Callable[[int, int, int, SettingResult], None] | None = None) -> SweepResult:
    """Fly every setting through the runner (``sitl.runner``; ``options``: a ``RunOptions``,
    default in this process); settings whose every reference failed are left out."""
    from .jobs import join_setting
    from .runner import RunOptions, run
    jobs = sweep_jobs(settings)
    outcome = run([job.block() for job in jobs], options or RunOptions(workers=1), on_piece, progress)
    joined = [join_setting(job, pieces) for job, pieces in zip(jobs, outcome.pieces)]
    return SweepResult([sr for sr in joined if sr is not None], outcome)
