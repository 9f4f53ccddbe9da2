"""`saos sweep` and `saos sitl map` end to end: closed-loop flights, outputs read back, bad input."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from saos_companion.cli import main
from sitl.circling import CLASSES
from sitl.feasibility import compute_map, slice_for
from sitl.plant.trim import hover_trim
from sitl.report import summarise
from sitl.sweep import (draw_references, draw_starts, load_sweep_params, parse_vary, resolve_settings, run_setting,
                        run_sweep)
from sitl.wind import load_wind_config, steady_wind
from sitl.wind.gridded import tabulate, write_npz

PNG = b"\x89PNG\r\n\x1a\n"
SMALL = {"references": 5, "duration_s": 10.0}


def test_reduced_sweep_writes_every_run_and_the_plots(tmp_path, capsys):
    out = tmp_path / "sw"
    code = main(["sweep", "--refs", "5", "--duration", "20", "--axes", "both", "--presets", "BASE,SAOS",
                 "--workers", "1", "--out", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "conv. rate" in printed and "SAOS (xy)" in printed and "SAOS (yz)" in printed
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert [(r["preset"], r["variant"]) for r in rows[::5]] == [("BASE", "-"), ("SAOS", "yz"), ("SAOS", "xy")]
    by_ref = {}
    for r in rows:   # every configuration flew the same references from the same starts
        by_ref.setdefault(r["reference"], set()).add(tuple(r[k] for k in ("ref_x_m", "ref_y_m", "ref_z_m",
                                                                           "start_x_m", "start_y_m", "start_z_m")))
    assert len(by_ref) == 5 and all(len(v) == 1 for v in by_ref.values())
    summary = json.loads((out / "summary.json").read_text())
    table = summary["settings"][0]["rows"]
    assert [r["preset"] for r in table] == ["BASE", "SAOS", "SAOS"]
    for r, group in zip(table, (rows[0:5], rows[5:10], rows[10:15])):
        assert r["converged_pct"] == pytest.approx(100.0 * sum(g["converged"] == "1" for g in group) / 5)
        assert r["circling_pct"] == pytest.approx(100.0 * sum(g["run_class"] == "circling" for g in group) / 5)
        assert (r["converged_pct"] + r["diverged_pct"] + r["circling_pct"] + r["steady_throttle_pct"]
                + r["unsettled_pct"]) == pytest.approx(100.0)
    assert {r["run_class"] for r in rows} <= set(CLASSES)
    moves = summary["settings"][0]["base_circling_became"]      # paired: BASE's circling runs under the others
    assert [t["to"] for t in moves] == ["SAOS (yz)", "SAOS (xy)"]
    base_circling = sum(r["run_class"] == "circling" for r in rows[0:5])
    for t, group in zip(moves, (rows[5:10], rows[10:15])):
        assert t["circling_runs"] == base_circling and sum(t[c] for c in CLASSES) == base_circling
        assert t["converged"] == sum(b["run_class"] == "circling" and o["run_class"] == "converged"
                                     for b, o in zip(rows[0:5], group))
    assert all((r["run_class"] == "diverged") == (r["diverged"] == "1") for r in rows)
    assert "circling" in printed and "steady thr." in printed
    for name in ("std_over_time.png", "throttle_over_time.png", "trajectories.png", "circling.png"):
        assert (out / name).read_bytes()[:8] == PNG


def test_same_seed_same_result_other_seed_other_references():
    params = load_sweep_params({**SMALL, "presets": "BASE"})
    a = run_sweep(resolve_settings(params, []))
    b = run_sweep(resolve_settings(params, []))
    assert np.array_equal(a.settings[0].refs, b.settings[0].refs)
    assert np.array_equal(a.settings[0].metrics["window_std_m"], b.settings[0].metrics["window_std_m"],
                          equal_nan=True)
    c = run_sweep(resolve_settings(load_sweep_params({**SMALL, "presets": "BASE", "seed": 9}), []))
    assert not np.array_equal(a.settings[0].refs, c.settings[0].refs)


def test_varied_parameter_flies_the_same_references_per_value():
    params = load_sweep_params({**SMALL, "presets": "BASE", "duration_s": 12.0})
    settings = resolve_settings(params, parse_vary(["wind.ojf_ramp.speed_mps=10,11.5", "plant.sensors.aoa_noise_deg=0"]))
    assert [s.label for s in settings] == ["wind.ojf_ramp.speed_mps=10, plant.sensors.aoa_noise_deg=0",
                                           "wind.ojf_ramp.speed_mps=11.5, plant.sensors.aoa_noise_deg=0"]
    assert settings[1].wind_cfg.ojf_ramp.speed_mps == 11.5 and settings[0].plant.sensors.aoa_noise_rad == 0.0
    result = run_sweep(settings)
    assert np.array_equal(result.settings[0].refs, result.settings[1].refs)
    assert not np.array_equal(result.settings[0].trajectory, result.settings[1].trajectory)


def _feasible_reference(name, aoa_below_critical=True):
    """A point of the white band on the dome's upwind flank (its downstream side is a saddle: moving
    upwind there meets more updraft), well inside the jet, hovering 2 deg below the critical AoA."""
    s = resolve_settings(load_sweep_params({"aircraft": name}), [])[0]
    field = steady_wind(s.wind_cfg)
    fmap = compute_map(s.plant, s.aero, field, **slice_for(s.wind_cfg, field))
    x, y, z = fmap.x_ned.ravel(), fmap.y_ned.ravel(), fmap.z_ned.ravel()
    trim = hover_trim(s.plant, s.aero, field.components(0.0, x, y, z))
    along = np.broadcast_to(fmap.along_m[None, :], fmap.feasible.shape).ravel()
    ok = (fmap.feasible.ravel() & (np.abs(fmap.excess_mps.ravel()) < 0.03) & (along > 0.7) & (along < 1.7)
          & ((trim.aoa_rad < s.aircraft.controller.critical_aoa_rad - math.radians(2.0)) | (not aoa_below_critical)))
    for d in (0.3, -0.3):
        ok &= field.inside(x + d, y, z) & field.inside(x, y, z + d)
    pick = np.nonzero(ok)[0]
    i = pick[len(pick) // 2]
    return s, np.array([[x[i]], [y[i]], [z[i]]])


@pytest.mark.parametrize("name, presets, plant_model", [
    ("eclipson_c", "BASE,SAOS", "point_mass"),
    ("eclipson_c", "BASE,SAOS", "sixdof"),
    ("seal_g1500", "BASE,SAOS", "point_mass"),
    ("seal_g1500", "BASE,SAOS", "sixdof"),
])
def test_closed_loop_hover_at_a_feasible_reference(name, presets, plant_model):
    """Starting in trim where zero-throttle hovering is possible, the controller holds it with almost
    no throttle: the plant, sensors, controller and protocol agree with the map."""
    setting, ref = _feasible_reference(name, aoa_below_critical=True)
    setting.sweep = load_sweep_params({"aircraft": name, "presets": presets, "initial": "trim",
                                       "duration_s": 30.0, "sim.plant_model": plant_model})
    res = run_setting(setting, ref, ref.copy())
    rows = summarise(res)
    assert [r["converged_pct"] for r in rows] == [100.0, 100.0], (ref.ravel(), res.metrics["reason"])
    assert all(r["mean_throttle_pct"] < 3.0 and r["mean_std_m"] < 0.04 for r in rows)
    assert all(abs(r["offset_up_cm"]) < 5.0 for r in rows)


def test_feasible_map_cli_and_both_bundled_aircraft_can_hover(tmp_path, capsys):
    for name in ("eclipson_c", "seal_g1500"):
        png = tmp_path / f"{name}.png"
        assert main(["sitl", "map", "--aircraft", name, "--out", str(png)]) == 0
        assert png.read_bytes()[:8] == PNG
        text = capsys.readouterr().out
        assert "feasible region: along the axis" in text
        area = float(text.split("zero-throttle feasible ")[1].split(" ")[0])
        assert area > 0.3


def test_white_points_need_almost_no_throttle_and_red_points_cannot_balance():
    s = resolve_settings(load_sweep_params({}), [])[0]
    field = steady_wind(s.wind_cfg)
    fmap = compute_map(s.plant, s.aero, field, resolution_m=0.1, **slice_for(s.wind_cfg, field))
    wind = field.components(0.0, fmap.x_ned.ravel(), fmap.y_ned.ravel(), fmap.z_ned.ravel())
    trim = hover_trim(s.plant, s.aero, wind)
    white = fmap.feasible.ravel()
    red = np.nan_to_num(fmap.excess_mps, nan=-1).ravel() > 2 * fmap.band_mps
    assert white.sum() > 20 and red.sum() > 20
    assert np.all(trim.thrust_n[white] / s.plant.propulsion.thrust_max_n < 0.01)
    assert not trim.balanced[red].any()


def test_map_of_a_cfd_grid_export_matches_the_analytic_field(tmp_path, capsys):
    """Export the analytic field onto a grid (as a CFD tool would) and map it through the grid loader."""
    field = steady_wind(load_wind_config("ojf_ramp"))
    xs, ys, zs = np.arange(-2.5, 2.51, 0.05), np.array([-0.5, 0.0, 0.5]), np.arange(-4.5, 0.01, 0.05)
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    u, v, w = (c.reshape(X.shape) for c in field.components(0.0, X.ravel(), Y.ravel(), Z.ravel()))
    inside = field.inside(X.ravel(), Y.ravel(), Z.ravel()).reshape(X.shape)
    u, v, w = (np.where(inside, c, np.nan) for c in (u, v, w))
    np.savez(tmp_path / "ojf.npz", x=xs, y=ys, z=zs, u=u, v=v, w=w)
    (tmp_path / "grid.yaml").write_text("type: grid\ngrid:\n  path: ojf.npz\n")
    assert main(["sitl", "map", "--wind", str(tmp_path / "grid.yaml"), "--out", str(tmp_path / "g.png")]) == 0
    grid_area = float(capsys.readouterr().out.split("zero-throttle feasible ")[1].split(" ")[0])
    assert main(["sitl", "map", "--out", str(tmp_path / "a.png")]) == 0
    analytic_area = float(capsys.readouterr().out.split("zero-throttle feasible ")[1].split(" ")[0])
    assert grid_area == pytest.approx(analytic_area, rel=0.25)


@pytest.mark.parametrize("argv, message", [
    (["sweep", "--vary", "wind.ojf_ramp.sped_mps=3"], "did you mean speed_mps"),
    (["sweep", "--vary", "speed=3"], "--vary speed=3: the key must start with"),
    (["sweep", "--vary", "wind.ojf_ramp.speed_mps"], "expected KEY=VALUE1,VALUE2"),
    (["sweep", "--set", "references=-1"], "references: -1 is out of range"),
    (["sweep", "--set", "protocol.drop=3"], "did you mean drop_s"),
    (["sweep", "--presets", "BASE,NOPE"], "unknown preset 'NOPE'"),
    (["sweep", "--wind", "/nonexistent/w.yaml"], "no such file"),
    (["sweep", "--initial", "sideways"], "expected one of displaced, trim, common"),
    (["sitl", "map", "--resolution", "0"], "--resolution"),
    (["sweep", "--refs", "2", "--out", "/proc/nope"], "cannot write there"),
])
def test_bad_sweep_input_is_one_line_and_exit_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_sitl_params_lists_plant_wind_and_sweep_tunables(capsys):
    assert main(["sitl", "params"]) == 0
    text = capsys.readouterr().out
    for key in ("propulsion.propeller_drag_coefficient", "ojf_ramp.speed_mps", "protocol.converge_std_m",
                "inner_loop.max_bank_deg"):
        assert key in text


def test_a_run_does_not_depend_on_the_other_presets_in_its_batch():
    """Noise is drawn per reference and shared by the presets (paired comparison), so BASE flies the
    same with or without SAOS beside it — with sensor noise, turbulence and heading errors on."""
    knobs = parse_vary(["wind.turbulence.intensity=0.01", "plant.inner_loop.heading_disturbance_deg=2"])
    alone = run_sweep(resolve_settings(load_sweep_params({**SMALL, "presets": "BASE"}), knobs))
    mixed = run_sweep(resolve_settings(load_sweep_params({**SMALL, "presets": "SAOS,BASE"}), knobs))
    a, b = alone.settings[0], mixed.settings[0]
    rows = b.groups[1].rows
    assert b.groups[1].preset == "BASE"
    assert np.array_equal(a.trajectory[:, :, :5], b.trajectory[:, :, rows])


def test_a_gridded_copy_of_the_tunnel_flies_like_the_analytic_one(tmp_path):
    """The analytic tunnel sampled onto a 5 cm grid, NaN in the solid and the wake (as a CFD export of the
    same flow): the sweep draws the same references in it, and flying them (paired: the same references
    and starts in both fields) reaches the same verdict run by run, but for the odd marginal run."""
    analytic = steady_wind(load_wind_config("ojf_ramp"))
    h = 0.05
    axes = tuple(np.round(np.arange(lo, hi + h / 2, h), 9) for lo, hi in ((-1.0, 3.0), (-0.8, 0.8), (-4.5, 0.0)))
    write_npz(tabulate(analytic, axes), tmp_path / "ojf.npz")
    (tmp_path / "grid.yaml").write_text("type: grid\ngrid:\n  path: ojf.npz\n")
    values = {"references": 24, "duration_s": 12.0, "presets": "BASE,SAOS", "protocol.drop_s": 4.0,
              "protocol.window_s": 8.0}
    settings = {}
    for name, wind in (("analytic", "ojf_ramp"), ("grid", str(tmp_path / "grid.yaml"))):
        s = resolve_settings(load_sweep_params({**values, "wind": wind}), [], {**values, "wind": wind})[0]
        rng = np.random.default_rng(s.sweep.seed)
        refs = draw_references(s, steady_wind(s.wind_cfg), rng)
        settings[name] = (s, refs, draw_starts(s, steady_wind(s.wind_cfg), refs, rng))
    (sa, refs, starts), (sg, grid_refs, _) = settings["analytic"], settings["grid"]
    shared = sum(np.isclose(refs, grid_refs[:, [j]]).all(axis=0).any() for j in range(grid_refs.shape[1]))
    assert shared >= 0.9 * refs.shape[1]
    a, g = run_setting(sa, refs, starts), run_setting(sg, refs, starts)

    def verdict(r):
        return np.where(r.metrics["converged"], "converged", np.where(r.metrics["diverged"], "diverged", "neither"))
    va, vg = verdict(a), verdict(g)
    assert (va == vg).mean() >= 0.9, list(zip(va, vg))
    for group in a.groups:                  # and the table's rates: at most one run apart per preset
        for what in ("converged", "diverged"):
            assert abs(int(a.metrics[what][group.rows].sum()) - int(g.metrics[what][group.rows].sum())) <= 1
    assert {"converged", "diverged"} <= set(va)     # a verdict that means something: both kinds occur
