"""The robustness study (`saos study robustness`): its plan, its targets, its command."""

from __future__ import annotations

import csv

from saos_companion.cli import main
from sitl import robustness_study as rs


def _row(condition, preset, variant, conv, div, up=5.0, airframe="eclipson_c", plant="point_mass"):
    return {"condition": condition, "airframe": airframe, "plant": plant, "preset": preset, "variant": variant,
            "runs": "10", "converged_pct": str(conv), "circling_pct": "0", "diverged_pct": str(div),
            "diverged_stall": "0", "offset_along_cm": "1", "offset_across_cm": "0.1", "offset_up_cm": str(up),
            "mean_throttle_pct": "0.5", "circled_pct": "0", "wall_s": "1"}


def test_the_plan_covers_every_condition_airframe_and_plant_and_the_scenario_only_for_its_airframe():
    plan = rs.plan(rs.CONDITIONS)
    scenario = [s for s in plan if s.condition.scenario]
    assert {(s.airframe, s.plant) for s in scenario} == {("eclipson_c", "point_mass"), ("eclipson_c", "sixdof")}
    others = [s for s in plan if not s.condition.scenario]
    assert len(others) == (len(rs.CONDITIONS) - 1) * 2 * 2
    assert not {c.name for c in rs.CONDITIONS} & {c.name for c in rs.HELD_OUT}


def test_targets_name_every_setting_where_the_candidate_falls_short():
    rows = [_row("a", "BASE", "-", 20, 50), _row("a", "NEW", "xy", 50, 10, up=12),
            _row("b", "BASE", "-", 30, 40), _row("b", "NEW", "xy", 25, 45, up=31)]
    assert rs.labels_of(rows, "NEW") == ["NEW (xy)"]
    lines = rs.targets(rows, "NEW (xy)")
    assert "no, b / eclipson_c / point_mass (25 < 30)" in lines[1]
    assert "no, b / eclipson_c / point_mass (45 > 40)" in lines[2]
    assert "yes (1.50x)" not in lines[3] and "(1.50x)" in lines[3]          # 75 / 50 converged
    assert "up 31 cm" in lines[4] and "a /" not in lines[4]
    good = [_row("a", "BASE", "-", 20, 50), _row("a", "NEW", "xy", 50, 10)]
    assert all(line.split(": ")[1].startswith("yes") for line in rs.targets(good, "NEW (xy)")[1:])


def test_the_command_lists_runs_a_setting_and_reprints_its_tables(tmp_path, capsys):
    assert main(["study", "robustness", "--list"]) == 0
    listed = capsys.readouterr().out
    assert all(c.name in listed for c in rs.CONDITIONS + rs.HELD_OUT)
    out = tmp_path / "rob"
    assert main(["study", "robustness", "--conditions", "1", "--airframes", "eclipson_c", "--plants", "point_mass",
                 "--presets", "BASE,SAOS-F", "--refs", "2", "--duration", "12", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    rows = list(csv.DictReader((out / "rows.csv").open()))
    assert [(r["condition"], r["preset"], r["variant"]) for r in rows] == [
        ("wind -20 %", "BASE", "-"), ("wind -20 %", "SAOS-F", "xy")]
    assert "SAOS-F (xy) against BASE over 1 settings" in printed
    assert main(["study", "robustness", "--tables", str(out / "rows.csv")]) == 0
    assert "wind -20 %" in capsys.readouterr().out
    assert main(["study", "robustness", "--airframes", "cessna"]) == 2
    assert "expected some of eclipson_c, seal_g1500" in capsys.readouterr().err
