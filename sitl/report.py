"""What a sweep says: the Table-I rows, one CSV line per run, a JSON summary and the PNGs."""

from __future__ import annotations

import csv
import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from .sweep import SettingResult, SweepResult

RUN_COLUMNS = ("converged", "diverged", "reason", "diverged_at_s", "mean_std_m", "mean_throttle", "last_std_m",
               "last_throttle", "rms_roll_rad", "rms_lateral_m", "reduced_share", "offset_along_m",
               "offset_across_m", "offset_up_m", "run_class", "circled_before", "circle_period_s",
               "circle_amplitude_along_m", "circle_amplitude_up_m", "circle_tilt_deg", "circle_orientation", "circle_shape",
               "circle_counterclockwise", "circle_area_m2", "throttle_spikes_per_min", "throttle_integral_s")


def _nanmean(values: np.ndarray) -> float:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(np.nanmean(values)) if values.size else float("nan")


def _nanmedian(values: np.ndarray) -> float:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(np.nanmedian(values)) if values.size else float("nan")


def circling_row(m: dict[str, Any], sl: slice) -> dict[str, Any]:
    """The circling split of one group's runs: class shares, and what the circling runs look like
    (medians of period and amplitudes, how many ellipses lie horizontal / vertical, throttle)."""
    cls = m["run_class"][sl]
    n = max(int(cls.size), 1)
    circ = cls == "circling"
    keep = ~m["diverged"][sl]
    orient = m["circle_orientation"][sl][circ]
    shape = m["circle_shape"][sl][circ]
    return {
        "circling_pct": 100.0 * circ.sum() / n,
        "steady_throttle_pct": 100.0 * (cls == "steady_throttle").sum() / n,
        "unsettled_pct": 100.0 * (cls == "unsettled").sum() / n,
        "circled_before_diverging": int(m["circled_before"][sl].sum()),
        "circled_pct": 100.0 * (circ.sum() + m["circled_before"][sl].sum()) / n,
        "circle_period_s": _nanmedian(m["circle_period_s"][sl][circ]),
        "circle_amplitude_along_cm": 100.0 * _nanmedian(m["circle_amplitude_along_m"][sl][circ]),
        "circle_amplitude_up_cm": 100.0 * _nanmedian(m["circle_amplitude_up_m"][sl][circ]),
        "circles_horizontal": int((orient == "horizontal").sum()),
        "circles_vertical": int((orient == "vertical").sum()),
        "circles_ellipse": int((shape == "ellipse").sum()),
        "circles_diagonal": int((shape == "diagonal").sum()),
        "circles_counterclockwise": int(m["circle_counterclockwise"][sl][circ].sum()),
        "throttle_spikes_per_min": _nanmean(m["throttle_spikes_per_min"][sl][keep]),
        "throttle_integral_s": _nanmean(m["throttle_integral_s"][sl][keep]),
        "circling_throttle_pct": 100.0 * _nanmean(m["mean_throttle"][sl][circ]),
        "circling_spikes_per_min": _nanmean(m["throttle_spikes_per_min"][sl][circ]),
    }


def group_label(preset: str, variant: str) -> str:
    return preset if variant == "-" else f"{preset} ({variant})"


def summarise(result: SettingResult) -> list[dict[str, Any]]:
    """One row per preset/variant: the paper's rates, then statistics of the non-diverged runs."""
    m = result.metrics
    rows = []
    for g in result.groups:
        sl = g.rows
        div, conv = m["diverged"][sl], m["converged"][sl]
        keep = ~div
        reasons = m["reason"][sl]
        n = int(div.size)
        rows.append({
            "setting": result.setting.label, "preset": g.preset, "variant": g.variant,
            "runs": n, "converged_pct": 100.0 * conv.sum() / n, "diverged_pct": 100.0 * div.sum() / n,
            "diverged_std": int((reasons == "std").sum()), "diverged_stall": int((reasons == "stall").sum()),
            "diverged_left": int((reasons == "left").sum()),
            "mean_std_m": _nanmean(m["mean_std_m"][sl][keep]),
            "mean_throttle_pct": 100.0 * _nanmean(m["mean_throttle"][sl][keep]),
            "rms_roll_deg": math.degrees(_nanmean(m["rms_roll_rad"][sl][keep])),
            "rms_lateral_mm": 1000.0 * _nanmean(m["rms_lateral_m"][sl][keep]),
            "reduced_pct": 100.0 * _nanmean(m["reduced_share"][sl][keep]),
            "offset_along_cm": 100.0 * _nanmean(np.abs(m["offset_along_m"][sl][keep])),
            "offset_across_cm": 100.0 * _nanmean(np.abs(m["offset_across_m"][sl][keep])),
            "offset_up_cm": 100.0 * _nanmean(np.abs(m["offset_up_m"][sl][keep])),
            **circling_row(m, sl),
        })
    return rows


def transitions(result: SettingResult, base: str = "BASE") -> list[dict[str, Any]]:
    """Paired, reference by reference: what each other configuration made of the runs ``base``
    circled (did the switch break the circle into a hover, or trade it for a divergence?)."""
    from .circling import CLASSES
    m = result.metrics
    ref = next((g for g in result.groups if g.preset == base), None)
    if ref is None:
        return []
    circled = m["run_class"][ref.rows] == "circling"
    out = []
    for g in result.groups:
        if g is ref:
            continue
        cls = m["run_class"][g.rows][circled]
        out.append({"from": base, "to": group_label(g.preset, g.variant), "circling_runs": int(circled.sum()),
                    **{c: int((cls == c).sum()) for c in CLASSES}})
    return out


RUN_HEADER = ("setting", "preset", "variant", "reference", "ref_x_m", "ref_y_m", "ref_z_m", "start_x_m",
              "start_y_m", "start_z_m", *RUN_COLUMNS)


def run_rows(sr: SettingResult):
    """One ``RUN_HEADER`` row per run of a setting (or of a chunk of its references); a group with its
    own position gains (a gain map's cell) names them after the setting's label."""
    m = sr.metrics
    for g in sr.groups:
        label = sr.setting.label
        if g.position_gain_per_s is not None:
            label += "; position gains " + "/".join(f"{k:g}" for k in g.position_gain_per_s) + " 1/s"
        for j, row in enumerate(range(g.rows.start, g.rows.stop)):
            values = []
            for col in RUN_COLUMNS:
                v = m[col][row]
                values.append(v if isinstance(v, str) else (int(v) if isinstance(v, (bool, np.bool_))
                                                             else f"{float(v):.6g}"))
            yield [label, g.preset, g.variant, sr.reference_index(j), *(f"{v:.4f}" for v in sr.refs[:, j]),
                   *(f"{v:.4f}" for v in sr.starts[:, j]), *values]


def write_runs_csv(result: SweepResult, path: Path) -> None:
    """Every run in setting, group, reference order (written beside, then moved over ``path``: a
    ``runs.csv`` streamed while the sweep flew is replaced whole)."""
    partial = path.with_name(path.name + ".part")
    with partial.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(RUN_HEADER)
        for sr in result.settings:
            w.writerows(run_rows(sr))
    partial.replace(path)


class RunsStream:
    """``runs.csv`` written as the chunks arrive (in order of completion, each chunk's rows whole and
    flushed): an interrupted sweep leaves a readable file of the runs it flew."""

    def __init__(self, path: Path):
        self.path = path
        self.fh = path.open("w", newline="", encoding="utf-8")
        self.writer = csv.writer(self.fh)
        self.writer.writerow(RUN_HEADER)
        self.fh.flush()

    def add(self, sr: SettingResult) -> None:
        self.writer.writerows(run_rows(sr))
        self.fh.flush()

    def close(self) -> None:
        self.fh.close()


def write_summary_json(result: SweepResult, path: Path, extra: dict[str, Any] | None = None) -> None:
    doc = {"settings": [], **(extra or {})}
    for sr in result.settings:
        doc["settings"].append({
            "label": sr.setting.label, "values": sr.setting.values, "wall_s": sr.wall_s,
            "references": sr.refs.shape[1], "duration_s": sr.setting.sweep.duration_s,
            "plant_model": sr.setting.sweep.sim.plant_model,
            "rows": [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}
                     for row in summarise(sr)],
            "base_circling_became": transitions(sr),
            "window_std_mean_m": {group_label(g.preset, g.variant): _window_means(sr, g, "window_std_m")
                                  for g in sr.groups},
            "window_throttle_mean": {group_label(g.preset, g.variant): _window_means(sr, g, "window_throttle")
                                     for g in sr.groups},
        })
    path.write_text(json.dumps(doc, indent=1, default=_json_default), encoding="utf-8")


def _json_default(obj: Any) -> Any:
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    return str(obj)


def _window_means(sr: SettingResult, g, key: str) -> list[float | None]:
    values = sr.metrics[key][g.rows][~sr.metrics["diverged"][g.rows]]
    out = []
    for k in range(values.shape[1]):
        v = _nanmean(values[:, k])
        out.append(None if not math.isfinite(v) else v)
    return out


# --- plots ---------------------------------------------------------------------------------

def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_over_time(sr: SettingResult, path: Path, key: str, ylabel: str, scale: float = 1.0) -> None:
    plt = _plt()
    p = sr.setting.sweep.protocol
    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    for g in sr.groups:
        means = _window_means(sr, g, key)
        t = [p.drop_s + (k + 0.5) * p.window_s for k in range(len(means))]
        ax.plot(t, [np.nan if v is None else v * scale for v in means], marker="o", ms=3,
                label=group_label(g.preset, g.variant))
    ax.set_xlabel("time [s] (window centres; first %g s dropped)" % p.drop_s)
    ax.set_ylabel(ylabel)
    ax.set_title(f"non-diverged runs, {sr.refs.shape[1]} references ({sr.setting.label})", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def pick_trajectory_pair(sr: SettingResult) -> tuple[int, Any, Any] | None:
    """A reference where BASE did worst and SAOS converged (the paper's Fig. 7 situation)."""
    groups = {(g.preset, g.variant): g for g in sr.groups}
    base = next((g for (p, _), g in groups.items() if p == "BASE"), None)
    saos = next((g for (p, _), g in groups.items() if p in ("AOS-E-SW", "SAOS")), None)
    if base is None or saos is None:
        return None
    m = sr.metrics
    base_bad = m["diverged"][base.rows].astype(float) * 10.0 + np.nan_to_num(m["mean_std_m"][base.rows], nan=1.0)
    saos_ok = m["converged"][saos.rows]
    score = np.where(saos_ok, base_bad, base_bad - 100.0)
    return int(np.argmax(score)), base, saos


def plot_trajectories(sr: SettingResult, fmap, path: Path) -> str:
    from .feasibility import draw_map
    pick = pick_trajectory_pair(sr)
    if pick is None:
        draw_map(fmap, path, title="excess updraft (no BASE/SAOS pair in this sweep)")
        return "no BASE/SAOS pair"
    j, base, saos = pick
    c, s = math.cos(sr.axis_heading_rad), math.sin(sr.axis_heading_rad)
    floor = float(fmap.z_ned.flat[0] + fmap.height_m[0])
    lines = []
    for g in (base, saos):
        row = g.rows.start + j
        xyz = sr.trajectory[:, :, row].astype(float)
        stop = sr.metrics["diverged_at_s"][row]
        if math.isfinite(stop):
            xyz = xyz[sr.trajectory_t <= stop]
        lines.append((group_label(g.preset, g.variant) + (" (diverged)" if math.isfinite(stop) else ""),
                      xyz[:, 0] * c + xyz[:, 1] * s, floor - xyz[:, 2]))
    ref = sr.refs[:, j]
    draw_map(fmap, path, title=f"reference {j}: BASE vs SAOS on the excess-updraft map",
             trajectories=lines, references=[("ref", ref[0] * c + ref[1] * s, floor - ref[2])])
    return f"reference {j}"


def plot_circling(sr: SettingResult, fmap, path: Path, most: int = 12, panels: int = 4) -> int:
    """The circling runs' paths over the last analysis span on the excess-updraft map (the paper's
    Fig. 7 view): one panel per configuration that circles differently (a configuration whose circles
    are another's, run for run within 1 cm, is named in that panel's title); returns how many paths
    were drawn."""
    from .feasibility import draw_excess
    plt = _plt()
    m = sr.metrics
    span = sr.setting.sweep.protocol.circling.analysis_s
    c, s = math.cos(sr.axis_heading_rad), math.sin(sr.axis_heading_rad)
    floor = float(fmap.z_ned.flat[0] + fmap.height_m[0])
    keep = sr.trajectory_t >= sr.setting.sweep.duration_s - span - 1e-9
    shown: list[tuple[list[str], Any, np.ndarray]] = []     # (labels, group, circling mask)
    for g in sr.groups:
        circ = m["run_class"][g.rows] == "circling"
        if not circ.any():
            continue
        path_g = sr.trajectory[:, :, g.rows] if sr.trajectory.size else None
        for labels, other, other_circ in shown:
            same = np.array_equal(circ, other_circ) and (path_g is None or np.allclose(
                path_g, sr.trajectory[:, :, other.rows], atol=0.01))     # the same circles within 1 cm
            if same:
                labels.append(group_label(g.preset, g.variant))
                break
        else:
            shown.append(([group_label(g.preset, g.variant)], g, circ))
    shown = shown[:panels]
    cols = max(len(shown), 1)
    fig, axes = plt.subplots(1, cols, figsize=(5.2 * cols, 4.4), dpi=100, squeeze=False)
    drawn = 0
    for ax, (labels, g, circ) in zip(axes[0], shown):
        draw_excess(ax, fmap)
        rows = np.nonzero(circ)[0][:most]
        xs: list[float] = []
        hs: list[float] = []
        for j in rows:
            xyz = sr.trajectory[keep, :, g.rows.start + j].astype(float) if sr.trajectory.size else None
            ref = sr.refs[:, j]
            if xyz is not None:
                along, height = xyz[:, 0] * c + xyz[:, 1] * s, floor - xyz[:, 2]
                ax.plot(along, height, lw=0.9)
                xs += [float(along.min()), float(along.max())]
                hs += [float(height.min()), float(height.max())]
            ax.plot([ref[0] * c + ref[1] * s], [floor - ref[2]], "k+", ms=7, mew=1.2)
            xs.append(float(ref[0] * c + ref[1] * s))
            hs.append(float(floor - ref[2]))
            drawn += 1
        ax.set_xlim(min(xs) - 0.6, max(xs) + 0.6)       # zoomed on the circles, with the arc around them
        ax.set_ylim(min(hs) - 0.6, max(hs) + 0.6)
        periods = m["circle_period_s"][g.rows][circ]
        ax.set_title(f"{' = '.join(labels)}: {int(circ.sum())} circling, period {np.nanmedian(periods):.0f} s",
                     fontsize=9)
        ax.set_xlabel("along the jet axis, upwind positive [m]", fontsize=8)
        ax.set_ylabel("height above the floor [m]", fontsize=8)
    if not shown:
        draw_excess(axes[0][0], fmap)
        axes[0][0].set_title("no circling run in this sweep", fontsize=9)
    fig.suptitle(f"circling runs: the last {span:g} s of each (up to {most} per panel) on the zero-throttle map; "
                 "+ = reference", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return drawn


def write_run_logs(result: SweepResult, out_dir: Path) -> list[Path]:
    """MCAP logs of the chosen runs' truth (simulated time as log time), the same format as flights."""
    from saos_companion.control.backend import SCALAR
    from saos_companion.control.frames import quat_from_zxy
    from saos_companion.flightlog.writer import FlightLog
    written = []
    for i, sr in enumerate(result.settings):
        suffix = "" if len(result.settings) == 1 else f"-setting{i + 1}"
        for (preset, variant, j), rows in sr.run_logs.items():
            name = f"run-{preset}{'' if variant == '-' else '-' + variant}-ref{j}{suffix}.mcap"
            m = sr.metrics
            row_index = next(g.rows.start + j for g in sr.groups if g.preset == preset and g.variant == variant)
            log = FlightLog(out_dir / name, device=f"sweep-{sr.setting.aircraft.airframe.name}", metadata={"run": {
                "preset": preset, "variant": variant, "reference": str(j),
                "reference_ned_m": str([round(float(v), 4) for v in sr.refs[:, j]]), "setting": sr.setting.label,
                "converged": str(bool(m["converged"][row_index])), "reason": str(m["reason"][row_index])}})
            for (t, x, y, z, vx, vy, vz, roll, pitch, yaw, thrust, aoa, throttle, reduced, active) in rows:
                if not active:
                    log.event(f"run diverged: {m['reason'][row_index]}", "warning", t_ns=int(t * 1e9))
                    break
                t_ns = int(t * 1e9)
                pos = [float(x), float(y), float(z)]
                log.log("/truth/state", {"position_ned_m": pos, "velocity_ned_mps": [float(vx), float(vy), float(vz)],
                                         "roll_rad": float(roll), "pitch_rad": float(pitch), "yaw_rad": float(yaw),
                                         "thrust_n": float(thrust), "aoa_rad": float(aoa), "airspeed_mps": None,
                                         "mode": "reduced" if reduced else "full", "throttle": float(throttle)}, t_ns)
                log.pose(pos, quat_from_zxy(float(roll), float(pitch), float(yaw), xp=SCALAR), t_ns, topic="/truth/pose")
            log.close()
            written.append(log.path)
    return written


def write_outputs(result: SweepResult, out_dir: Path, plots: bool = True, scenario: str = "default") -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    written = [out_dir / "runs.csv", out_dir / "summary.json"]
    write_runs_csv(result, written[0])
    write_summary_json(result, written[1], {"wall_s": result.wall_s, "scenario": scenario})
    written += write_run_logs(result, out_dir)
    if not plots:
        return written
    from .feasibility import compute_map, slice_for
    from .wind import steady_wind
    for i, sr in enumerate(result.settings):
        suffix = "" if len(result.settings) == 1 else f"_{i + 1}"
        std_png, thr_png, traj_png, circ_png = (out_dir / f"{name}{suffix}.png" for name in
                                                ("std_over_time", "throttle_over_time", "trajectories", "circling"))
        plot_over_time(sr, std_png, "window_std_m", "mean 3-D position STD [m]")
        plot_over_time(sr, thr_png, "window_throttle", "mean throttle [%]", scale=100.0)
        field_ = steady_wind(sr.setting.wind_cfg)
        fmap = compute_map(sr.setting.plant, sr.setting.aero, field_, band_mps=sr.setting.sweep.feasible_band_mps,
                           **slice_for(sr.setting.wind_cfg, field_))
        plot_trajectories(sr, fmap, traj_png)
        plot_circling(sr, fmap, circ_png)
        written += [std_png, thr_png, traj_png, circ_png]
    return written
