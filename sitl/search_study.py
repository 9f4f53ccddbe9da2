"""The soaring position search in the batch SITL: from references outside the zero-throttle region,
does the search find a place where the aircraft hovers without throttle and without moving, and how
fast?

Starts (seeded): ``per_case`` references in each bad place of the map of the base field — too low
(more updraft than zero throttle can use), too high, too far downstream and too far upstream (too
little) — the aircraft in hover trim there, the search started at once. A place is only used if it
is ``margin_m`` inside the flyable field and inside the search box. Success: a trailing 10 s window
with mean throttle < 3 % and 3-D position STD < 0.04 m (the paper's convergence test), before the
run ends and without leaving the field or stalling. Every configuration flies the same starts twice:
with the search and without it (the reference stays put), so the table shows what the search adds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from saos_companion.control.indi import Reference
from saos_companion.control.search import PositionSearch
from saos_companion.params import ConfigError

from .batch import BatchFlight, Tick, initial_state
from .feasibility import compute_map, slice_for
from .plant.trim import excess_updraft, hover_trim
from .sweep import Setting, _inside_with_margin
from .wind import steady_wind

CASES = ("too low", "too high", "too far downstream", "too far upstream")
WINDOW_S = 10.0            # the success test's trailing window
THROTTLE_MAX = 0.03        # ... mean throttle below this
STD_MAX_M = 0.04           # ... and 3-D position STD below this
SAMPLE_HZ = 10.0           # how often positions and throttle are sampled for that test
CONFIGURATIONS = (("BASE", "yz"), ("SAOS", "yz"), ("SAOS", "xy"))


@dataclass(frozen=True)
class StudyParams:
    per_case: int = 20                 # starts per bad place
    duration_s: float = 240.0          # per run
    seed: int = 1
    too_much_mps: tuple[float, float] = (0.15, 0.6)   # excess updraft of "too low" starts
    too_little_throttle: float = 0.04  # the others: hovering there in trim takes at least this throttle, so the
                                       # success test cannot hold where they start
    clearance_m: float = 0.2           # that far beyond the feasible region's edge (height or along)
    margin_m: float = 0.3              # inside the flyable field by at least this
    across_m: float = 0.2              # lateral offset drawn in +-this


@dataclass
class StudyRow:
    preset: str
    axes: str
    search: bool
    case: str
    starts: int
    successes: int
    median_time_s: float
    left: int
    stalled: int

    @property
    def label(self) -> str:
        name = self.preset if self.preset == "BASE" else f"{self.preset} ({self.axes})"
        return f"{name} + search" if self.search else f"{name}, fixed reference"


@dataclass
class StudyResult:
    rows: list[StudyRow]
    starts: np.ndarray          # (3, M)
    labels: list[str]
    success_t: np.ndarray       # (groups * M,) first success time, NaN = none
    final_ref: np.ndarray       # (3, groups * M)
    groups: list[tuple[str, str, bool]]
    wall_s: float
    outcome: Any = None         # the runner's Outcome (failures, missing runs)
    start_ids: np.ndarray | None = None     # the study's index of each start (None: 0..M-1)

    def csv_rows(self):
        ids = np.arange(self.starts.shape[1]) if self.start_ids is None else self.start_ids
        m = ids.size
        for gi in range(len(self.groups)):      # a start may be missing: rows one start at a time
            for j in range(m):
                i = gi * m + j
                yield from csv_rows([self.groups[gi]], self.starts[:, j:j + 1], [self.labels[j]],
                                    self.success_t[i:i + 1], self.final_ref[:, i:i + 1], int(ids[j]))


def _outline(setting: Setting, field_) -> tuple[dict, dict, float]:
    """The feasible region's outline on the axis slice: (slice, map summary, station spacing)."""
    cut = slice_for(setting.wind_cfg, field_)
    fmap = compute_map(setting.plant, setting.aero, field_, **cut)
    s = fmap.summary()
    if "stations" not in s:
        raise ConfigError([f"search study: no zero-throttle feasible point in wind {setting.sweep.wind!r} for plant "
                           f"{setting.plant.name!r} (see `saos sitl map`)"])
    return cut, s, abs(fmap.along_m[1] - fmap.along_m[0])


def _classify(setting: Setting, field_, outline, pts: np.ndarray, p: StudyParams) -> np.ndarray:
    """Case index per point (-1: none of them) from the excess updraft and the feasible region's outline."""
    cut, s, step = outline
    heading = cut["axis_heading_rad"]
    floor = cut["line_point_ned"][2]
    along = pts[0] * math.cos(heading) + pts[1] * math.sin(heading)
    height = floor - pts[2]
    stations = np.array(sorted(s["stations"]))
    top = np.array([s["stations"][a][1] for a in stations])
    j = np.clip(np.searchsorted(stations, along), 0, len(stations) - 1)
    near = np.abs(stations[j] - along) <= step          # a station of the region at this along-wind place
    wind = field_.components(0.0, *pts)
    ex = excess_updraft(setting.plant, setting.aero, wind)
    trim = hover_trim(setting.plant, setting.aero, wind)
    short = np.nan_to_num(trim.thrust_n / setting.plant.propulsion.thrust_max_n) >= p.too_little_throttle
    case = np.full(pts.shape[1], -1)
    lo_ex, hi_ex = p.too_much_mps
    case[(ex > lo_ex) & (ex < hi_ex)] = 0
    case[short & near & (height > top[j] + p.clearance_m)] = 1
    case[short & (along < s["along_min_m"] - p.clearance_m)] = 2
    case[short & (along > s["along_max_m"] + p.clearance_m)] = 3
    return case


def bad_starts(setting: Setting, p: StudyParams, rng: np.random.Generator) -> tuple[np.ndarray, list[str]]:
    """(3, M) seeded starts, ``per_case`` per bad place that exists in this field, and their case names."""
    field_ = steady_wind(setting.wind_cfg)
    b = setting.aircraft.controller.search.box_ned_m
    top = min(b[5], -setting.aircraft.controller.search.min_height_m)
    outline = _outline(setting, field_)
    got: dict[int, list[np.ndarray]] = {k: [] for k in range(len(CASES))}
    for _ in range(200):
        k = 512
        cand = np.stack([rng.uniform(b[0], b[1], k), rng.uniform(-p.across_m, p.across_m, k), rng.uniform(b[4], top, k)])
        cand = cand[:, _inside_with_margin(field_, *cand, p.margin_m)]
        for c, pt in zip(_classify(setting, field_, outline, cand, p), cand.T):
            if c >= 0 and len(got[c]) < p.per_case:
                got[c].append(pt)
        if all(len(v) >= p.per_case for v in got.values()):
            break
    pts = [pt for c in range(len(CASES)) for pt in got[c]]
    if not pts:
        raise ConfigError(["search study: no start outside the feasible region fits inside the search box and the "
                           "flyable field"])
    return np.array(pts).T, [CASES[c] for c in range(len(CASES)) for _ in got[c]]


@dataclass
class SearchJob:
    """The study as one runner block (``sitl.runner``): every configuration from every start."""

    setting: Setting
    p: StudyParams
    starts: np.ndarray                  # (3, M)
    labels: list[str]
    groups: list[tuple[str, str, bool]]
    files: dict[str, bytes] = field(default_factory=dict)    # shipped contents (``sitl.jobs``)

    @property
    def references(self) -> int:
        return self.starts.shape[1]


@dataclass
class SearchPiece:
    """What a chunk of starts gives, rows group by group as in its batch."""

    success_t: np.ndarray               # (groups * k,)
    final_ref: np.ndarray               # (3, groups * k)
    reason: np.ndarray                  # (groups * k,) "", "stall" or "left"
    wall_s: float
    first: int = 0                      # the global index of its first start
    starts: np.ndarray | None = None    # (3, k)
    labels: list[str] = field(default_factory=list)
    groups: list[tuple[str, str, bool]] = field(default_factory=list)


CSV_HEADER = ("preset", "axes", "search", "case", "start", "start_x_m", "start_y_m", "start_z_m", "success_time_s",
              "final_ref_x_m", "final_ref_y_m", "final_ref_z_m")


def csv_rows(groups, starts: np.ndarray, labels: list[str], success_t: np.ndarray, final_ref: np.ndarray,
             first: int = 0):
    """One ``CSV_HEADER`` row per run, group by group (start indices from ``first``)."""
    m = starts.shape[1]
    for gi, (preset, axes, with_search) in enumerate(groups):
        for j in range(m):
            i = gi * m + j
            yield [preset, axes, int(with_search), labels[j], first + j, *np.round(starts[:, j], 4),
                   "" if not np.isfinite(success_t[i]) else round(float(success_t[i]), 2),
                   *np.round(final_ref[:, i], 4)]


def piece_rows(piece: SearchPiece):
    return csv_rows(piece.groups, piece.starts, piece.labels, piece.success_t, piece.final_ref, piece.first)


def fly_search(job: SearchJob, lo: int, hi: int, progress: Callable[[float], None] | None = None) -> SearchPiece:
    """Starts lo..hi-1 of the study as one batch; the noise and the search's random directions are
    keyed on the global start index (a start meets the same draws in every configuration)."""
    import time

    from .jobs import localise
    t0 = time.perf_counter()
    setting = localise(job.setting, job.files)
    p = job.p
    starts = job.starts[:, lo:hi]
    m = starts.shape[1]
    groups = job.groups
    n = m * len(groups)
    S = np.tile(starts, (1, len(groups)))
    searching = np.repeat([g[2] for g in groups], m)
    field_ = steady_wind(setting.wind_cfg)
    trim = hover_trim(setting.plant, setting.aero, field_.components(0.0, *S))
    heading = slice_for(setting.wind_cfg, field_)["axis_heading_rad"]
    params = replace(setting.aircraft.controller.search, seed=p.seed)
    search = PositionSearch(params, S, np.full(n, heading), n, row_keys=np.tile(np.arange(lo, hi), len(groups)))
    search.start(searching)
    flight = BatchFlight(setting.aircraft, setting.plant, setting.aero, field_, S.copy(), np.full(n, heading),
                         initial_state(trim, S), [g[0] for g in groups for _ in range(m)],
                         [g[1] for g in groups for _ in range(m)], setting.sweep.sim, seed=p.seed, noise_streams=m,
                         noise_first=lo)
    period = setting.aircraft.controller.period_s
    search_every = search.ticks_per_update(setting.aircraft.controller.rate_hz)
    sample_every = max(int(round(1.0 / (SAMPLE_HZ * period))), 1)
    window = int(round(WINDOW_S * SAMPLE_HZ))
    # ring buffers of the trailing window: no need to keep the whole flight
    pos_win = np.full((window, 3, n), np.nan)
    thr_win = np.full((window, n), np.nan)
    success_t = np.full(n, np.nan)
    counters = {"tick": 0, "sample": 0}

    def observe(tick: Tick) -> None:
        s = tick.state
        if counters["tick"] % search_every == 0:
            moved = search.update(np.stack([s.x, s.y, s.z]), np.stack([s.vx, s.vy, s.vz]), tick.throttle, s.pitch_rate)
            if moved.any():
                flight.ref = Reference(tuple(search.ref[i] for i in range(3)), flight.headings)
        if counters["tick"] % sample_every == 0:
            k = counters["sample"] % window
            pos_win[k] = np.stack([s.x, s.y, s.z])
            thr_win[k] = np.where(tick.active, tick.throttle, np.nan)
            counters["sample"] += 1
            if counters["sample"] >= window:
                std = np.sqrt(pos_win.var(axis=0).sum(axis=0))
                mean_thr = thr_win.mean(axis=0)            # NaN if it stopped flying inside the window
                ok = (mean_thr < THROTTLE_MAX) & (std < STD_MAX_M) & np.isnan(success_t)
                success_t[ok] = tick.t
        counters["tick"] += 1

    flight.run(p.duration_s, [observe], (lambda t: progress(t / p.duration_s)) if progress else None)
    return SearchPiece(success_t, search.ref.copy(), flight.reason.astype(str), time.perf_counter() - t0, lo,
                       starts, job.labels[lo:hi], groups)


def join_search(job: SearchJob, pieces, wall_s: float) -> StudyResult | None:
    """The chunks (in start order) as the study's result over the starts that flew (None: none did)."""
    if not pieces:
        return None
    g = len(job.groups)
    ids = np.concatenate([np.arange(lo, hi) for lo, hi, _ in pieces])

    def cat(key: str) -> np.ndarray:
        parts = [getattr(piece, key) for _, _, piece in pieces]
        if parts[0].ndim == 2:
            return np.concatenate([a.reshape(3, g, -1) for a in parts], axis=2).reshape(3, -1)
        return np.concatenate([a.reshape(g, -1) for a in parts], axis=1).reshape(-1)

    success_t, final_ref, reason = cat("success_t"), cat("final_ref"), cat("reason")
    labels = [job.labels[i] for i in ids]
    m = ids.size
    rows = []
    for gi, (preset, axes, with_search) in enumerate(job.groups):
        for case in CASES:
            idx = np.array([gi * m + j for j in range(m) if labels[j] == case], dtype=int)
            if idx.size == 0:
                continue
            st = success_t[idx]
            ok = np.isfinite(st)
            rows.append(StudyRow(preset, axes, with_search, case, int(idx.size), int(ok.sum()),
                                 float(np.median(st[ok])) if ok.any() else float("nan"),
                                 int((reason[idx] == "left").sum()), int((reason[idx] == "stall").sum())))
    return StudyResult(rows, job.starts[:, ids], labels, success_t, final_ref, job.groups, wall_s, start_ids=ids)


def search_job(setting: Setting, p: StudyParams = StudyParams(), starts: tuple[np.ndarray, list[str]] | None = None,
               configurations=CONFIGURATIONS, fixed_reference: bool = True) -> SearchJob:
    """The study's job: seeded bad starts (or ``starts``: (3, M) positions and their case names)."""
    from .jobs import shipped_files
    rng = np.random.default_rng(p.seed)
    positions, labels = bad_starts(setting, p, rng) if starts is None else starts
    groups = [(preset, axes, search) for search in ((True, False) if fixed_reference else (True,))
              for preset, axes in configurations]
    return SearchJob(setting, p, positions, list(labels), groups, shipped_files(setting))


def run_search_study(setting: Setting, p: StudyParams = StudyParams(), progress=None,
                     starts: tuple[np.ndarray, list[str]] | None = None,
                     configurations=CONFIGURATIONS, fixed_reference: bool = True, options=None,
                     on_piece: Callable[[SearchPiece], None] | None = None) -> StudyResult:
    """Fly every configuration from every start with the search (and, if asked, without it), through
    the runner (``options``: a ``sitl.runner.RunOptions``, default in this process; ``progress`` the
    runner's). Raises ConfigError if no start flew (the failures are in the message)."""
    from .runner import Block, RunOptions, run
    job = search_job(setting, p, starts, configurations, fixed_reference)
    block = Block(fly_search, job, job.references, "search study", runs_per_reference=len(job.groups))
    outcome = run([block], options or RunOptions(workers=1), progress=progress,
                  on_piece=(lambda b, lo, hi, piece: on_piece(piece)) if on_piece else None)
    result = join_search(job, outcome.pieces[0], outcome.wall_s)
    if result is None:
        raise ConfigError(["search study: no start flew: " + "; ".join(f.line() for f in outcome.failures[:3])])
    result.outcome = outcome
    return result


def totals(result: StudyResult) -> list[StudyRow]:
    """One row per configuration over every start."""
    out = []
    for preset, axes, with_search in result.groups:
        mine = [r for r in result.rows if (r.preset, r.axes, r.search) == (preset, axes, with_search)]
        gi = result.groups.index((preset, axes, with_search))
        m = result.starts.shape[1]
        st = result.success_t[gi * m:(gi + 1) * m]
        ok = np.isfinite(st)
        out.append(StudyRow(preset, axes, with_search, "all", sum(r.starts for r in mine), int(ok.sum()),
                            float(np.median(st[ok])) if ok.any() else float("nan"),
                            sum(r.left for r in mine), sum(r.stalled for r in mine)))
    return out
