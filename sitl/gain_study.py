"""The gain map (docs/circling.md): converged / circling / diverged shares over a grid of
longitudinal (NED x, along a jet from the north) x vertical position gains, per configuration.

The paper's §II says which circling pattern appears depends "solely on the controller
configuration": high longitudinal gains give the indoor pattern, high altitude gains the outdoor
one. Every cell flies the same seeded references and starts with the same noise (paired), and every
cell of every configuration flies in one batch (``run_setting`` with per-group gains): the lateral
position gain and all speed gains stay the aircraft file's.

    saos study gains --scenario circling --refs 100 --out gains     # 6 x 6 cells x BASE, SAOS (yz, xy)

writes ``cells.csv`` (one row per configuration x cell) and one heat-map PNG per configuration.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from saos_companion.control.presets import preset_flags
from saos_companion.params import ConfigError

DEFAULT_GAINS = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0)     # 1/s: spans the original's airframes (0.6 .. 2.5)
SHARES = ("converged", "circling", "steady_throttle", "unsettled", "diverged")
COLUMNS = ("preset", "variant", "x_gain_per_s", "z_gain_per_s", "runs", *(f"{c}_pct" for c in SHARES),
           "mean_throttle_pct", "circle_period_s", "circle_amplitude_along_cm", "circle_amplitude_up_cm",
           "circles_horizontal", "circles_vertical", "circles_ellipse", "circles_diagonal")


def parse_gains(text: str | None, name: str) -> tuple[float, ...]:
    if not text:
        return DEFAULT_GAINS
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ConfigError([f"{name} {text}: expected gains like 0.5,1,2"]) from None
    if not values or any(not math.isfinite(v) or v <= 0.0 or v > 20.0 for v in values):
        raise ConfigError([f"{name} {text}: every gain must be in (0, 20] 1/s"])
    return values


@dataclass
class GainMap:
    x_gains: tuple[float, ...]
    z_gains: tuple[float, ...]
    cells: list[dict[str, Any]]      # one per configuration x cell
    wall_s: float
    references: int
    result: Any = None               # the SettingResult (every run's metrics, groups in plan order)


def plan(presets: Sequence[str], variants: Sequence[str], x_gains, z_gains, m: int, y_gain: float):
    from .sweep import Group
    groups, start = [], 0
    for i, variant in enumerate(variants):
        for preset in presets:
            flags = preset_flags(preset)
            own = flags.reduced_axes if flags.switching else "-"
            if (not flags.switching or own) and i > 0:
                continue
            for kz in z_gains:
                for kx in x_gains:
                    groups.append(Group(preset, own or variant, slice(start, start + m),
                                        (float(kx), float(y_gain), float(kz))))
                    start += m
    return groups


def run_gain_map(setting, x_gains, z_gains, progress: Callable[[float], None] | None = None) -> GainMap:
    from .report import circling_row
    from .sweep import draw_references, draw_starts, run_setting
    from .wind import steady_wind
    sw = setting.sweep
    rng = np.random.default_rng(sw.seed)
    field_ = steady_wind(setting.wind_cfg)
    refs = draw_references(setting, field_, rng)
    starts = draw_starts(setting, field_, refs, rng)
    y_gain = setting.aircraft.controller.position_gain_per_s[1]
    groups = plan(sw.preset_list(), sw.variants(setting.aircraft), x_gains, z_gains, refs.shape[1], y_gain)
    sr = run_setting(setting, refs, starts, progress, groups=groups, record_trajectory=False)
    m = sr.metrics
    cells = []
    for g in groups:
        sl = g.rows
        cls = m["run_class"][sl]
        n = max(int(cls.size), 1)
        keep = ~m["diverged"][sl]
        circ = circling_row(m, sl)
        thr_runs = m["mean_throttle"][sl][keep]
        thr = float(np.nanmean(thr_runs)) if np.isfinite(thr_runs).any() else math.nan
        cells.append({"preset": g.preset, "variant": g.variant, "x_gain_per_s": g.position_gain_per_s[0],
                      "z_gain_per_s": g.position_gain_per_s[2], "runs": int(cls.size),
                      **{f"{c}_pct": 100.0 * float((cls == c).sum()) / n for c in SHARES},
                      "mean_throttle_pct": 100.0 * thr,
                      **{k: circ[k] for k in ("circle_period_s", "circle_amplitude_along_cm", "circle_amplitude_up_cm",
                                              "circles_horizontal", "circles_vertical", "circles_ellipse", "circles_diagonal")}})
    return GainMap(tuple(x_gains), tuple(z_gains), cells, sr.wall_s, refs.shape[1], sr)


def write_cells(gm: GainMap, path: Path) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        for c in gm.cells:
            w.writerow({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in c.items()})


def configurations(gm: GainMap) -> list[tuple[str, str]]:
    return list(dict.fromkeys((c["preset"], c["variant"]) for c in gm.cells))


def grid(gm: GainMap, preset: str, variant: str, key: str) -> np.ndarray:
    """(len(z_gains), len(x_gains)) values of one column for one configuration."""
    out = np.full((len(gm.z_gains), len(gm.x_gains)), np.nan)
    for c in gm.cells:
        if (c["preset"], c["variant"]) == (preset, variant):
            out[gm.z_gains.index(c["z_gain_per_s"]), gm.x_gains.index(c["x_gain_per_s"])] = c[key]
    return out


def plot(gm: GainMap, out_dir: Path, title: str) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    written = []
    panels = (("converged_pct", "converged", "Greens"), ("circling_pct", "circling", "Purples"),
              ("diverged_pct", "diverged", "Greys"))
    for preset, variant in configurations(gm):
        label = preset if variant == "-" else f"{preset} ({variant})"
        fig, axes = plt.subplots(1, 3, figsize=(13, 4.2), dpi=100)
        for ax, (key, name, cmap) in zip(axes, panels):
            values = grid(gm, preset, variant, key)
            ax.imshow(values, origin="lower", cmap=cmap, vmin=0, vmax=100, aspect="auto")
            ax.set_xticks(range(len(gm.x_gains)), [f"{k:g}" for k in gm.x_gains])
            ax.set_yticks(range(len(gm.z_gains)), [f"{k:g}" for k in gm.z_gains])
            for (i, j), v in np.ndenumerate(values):
                ax.text(j, i, "-" if not math.isfinite(v) else f"{v:.0f}", ha="center", va="center", fontsize=8,
                        color="white" if v > 60 else "black")
            ax.set_xlabel("longitudinal position gain [1/s]")
            ax.set_ylabel("vertical position gain [1/s]")
            ax.set_title(f"{name} [%]")
        fig.suptitle(f"{label}: {title}, {gm.references} references per cell", fontsize=10)
        fig.tight_layout()
        path = out_dir / f"gains_{preset.lower()}{'' if variant == '-' else '_' + variant}.png"
        fig.savefig(path)
        plt.close(fig)
        written.append(path)
    return written
