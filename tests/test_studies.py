"""Sweep scenarios (`saos sweep --scenario`), the circling factor study and the gain map."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from saos_companion.cli import main
from sitl import circling_study as cs
from sitl import gain_study as gs
from sitl.scenario import load_scenario, scenario_names
from sitl.sweep import load_sweep_params, resolve_settings, run_sweep

TINY = {"references": 3, "duration_s": 12.0, "presets": "BASE", "protocol.drop_s": 2.0, "protocol.window_s": 5.0}


def test_bundled_scenarios_load_and_every_change_names_its_source(capsys):
    names = scenario_names()
    assert names[0] == "default" and "circling" in names
    for name in names:
        sc = load_scenario(name)
        assert sc.description and all(c.source for c in sc.changes)
    assert load_scenario("default").fixed == {}
    assert main(["sweep", "--scenario"]) == 0
    printed = capsys.readouterr().out
    assert all(name in printed for name in names)


def test_a_scenarios_changes_sit_beneath_the_varied_values():
    fixed = {"wind.ojf_ramp.speed_mps": 9.2, "plant.propulsion.thrust_max_n": 7.9}
    base = load_sweep_params({})
    plain = resolve_settings(base, [], fixed=fixed)[0]
    assert plain.label == "default"
    assert plain.wind_cfg.ojf_ramp.speed_mps == 9.2 and plain.plant.propulsion.thrust_max_n == 7.9
    varied = resolve_settings(base, [("wind.ojf_ramp.speed_mps", [10.0, 11.0])], fixed=fixed)
    assert [s.wind_cfg.ojf_ramp.speed_mps for s in varied] == [10.0, 11.0]
    assert all(s.plant.propulsion.thrust_max_n == 7.9 for s in varied)


def test_the_circling_study_lists_runs_and_reprints_its_cases(tmp_path, capsys):
    assert main(["study", "circling", "--list"]) == 0
    listed = capsys.readouterr().out
    assert all(case.name in listed and case.source[:20] in listed for case in cs.CASES)
    out = tmp_path / "study"
    assert main(["study", "circling", "--cases", "1", "--refs", "2", "--duration", "12", "--workers", "1",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    rows = list(csv.DictReader((out / "rows.csv").open()))
    assert [r["case"] for r in rows] == [cs.CASES[1].name] and rows[0]["preset"] == "BASE"
    assert cs.CASES[1].name in printed
    assert main(["study", "circling", "--tables", str(out / "rows.csv")]) == 0
    assert cs.CASES[1].name in capsys.readouterr().out
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    assert main(["study", "circling", "--tables", str(bad)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert main(["study", "circling", "--cases", "99"]) == 2
    assert "outside" in capsys.readouterr().err


def test_a_gain_map_cell_flies_exactly_like_a_sweep_configured_with_those_gains():
    setting = resolve_settings(load_sweep_params(TINY), [])[0]
    gm = gs.run_gain_map(setting, (0.5, 2.0), (1.5,))
    for kx in (0.5, 2.0):
        alone = run_sweep(resolve_settings(load_sweep_params(TINY), [], fixed={
            "aircraft.controller.position_gain_per_s": [kx, 1.0, 1.5]})).settings[0]
        group = next(g for g in gm.result.groups if g.position_gain_per_s[0] == kx)
        for key in ("window_std_m", "throttle_integral_s", "offset_along_m"):
            assert np.array_equal(gm.result.metrics[key][group.rows], alone.metrics[key], equal_nan=True), key
    # and the two gains flew differently (the gains reached the controller)
    a, b = (gm.result.metrics["window_std_m"][g.rows] for g in gm.result.groups)
    assert not np.array_equal(a, b, equal_nan=True)


def test_the_gain_map_command_writes_cells_and_heat_maps(tmp_path, capsys):
    out = tmp_path / "gains"
    assert main(["study", "gains", "--x-gains", "1,2", "--z-gains", "1", "--refs", "2", "--duration", "12",
                 "--presets", "BASE", "--workers", "1", "--out", str(out)]) == 0
    rows = list(csv.DictReader((out / "cells.csv").open()))
    assert {(r["x_gain_per_s"], r["z_gain_per_s"]) for r in rows} == {("1", "1"), ("2", "1")}
    for r in rows:
        assert sum(float(r[f"{c}_pct"]) for c in gs.SHARES) == pytest.approx(100.0)
    assert (out / "gains_base.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["study", "gains", "--x-gains", "1,-2"]) == 2
    assert "(0, 20]" in capsys.readouterr().err
