"""The position search in the batch SITL (the companion's controller and search on the point-mass
plant): from a start with more updraft than zero throttle can use, the search finds a place where
the aircraft hovers without throttle and without moving; with the reference left where it was, the
same aircraft from the same start does not."""

from __future__ import annotations

import numpy as np

from sitl.plant.trim import excess_updraft, hover_trim
from sitl.search_study import StudyParams, bad_starts, run_search_study
from sitl.sweep import load_sweep_params, resolve_settings
from sitl.wind import steady_wind


def _setting():
    return resolve_settings(load_sweep_params({}), [])[0]


def test_bad_starts_are_outside_the_zero_throttle_region():
    setting = _setting()
    p = StudyParams(per_case=4)
    starts, labels = bad_starts(setting, p, np.random.default_rng(3))
    assert len(labels) == starts.shape[1] >= 8
    field_ = steady_wind(setting.wind_cfg)
    ex = excess_updraft(setting.plant, setting.aero, field_.components(0.0, *starts))
    low = np.array([c == "too low" for c in labels])
    assert low.any() and np.all(ex[low] > p.too_much_mps[0])
    assert (~low).any() and np.all(ex[~low] < 0.0)          # the rest lack updraft
    box = setting.aircraft.controller.search.box_ned_m
    assert np.all((starts[0] >= box[0]) & (starts[0] <= box[1]) & (starts[2] >= box[4]) & (starts[2] <= box[5]))


def test_the_search_finds_a_zero_throttle_hover_from_a_start_under_the_arc():
    setting = _setting()
    start = np.array([[1.2653], [0.1081], [-2.3901]])       # 0.3 m/s more updraft than zero throttle can use
    field_ = steady_wind(setting.wind_cfg)
    assert excess_updraft(setting.plant, setting.aero, field_.components(0.0, *start))[0] > 0.15
    res = run_search_study(setting, StudyParams(duration_s=40.0), starts=(start, ["too low"]),
                           configurations=(("SAOS", "yz"),))
    searched, fixed = res.success_t                          # groups: with the search, then without
    assert np.isfinite(searched) and searched < 40.0
    assert not np.isfinite(fixed)
    end = res.final_ref[:, :1]
    assert np.linalg.norm(end - start) > 0.3                 # it had to move to get there
    # independently of the flight: the trim solve says hovering there takes less than 3 % throttle
    trim = hover_trim(setting.plant, setting.aero, field_.components(0.0, *end))
    assert trim.feasible[0] and trim.thrust_n[0] / setting.plant.propulsion.thrust_max_n < 0.03


def test_saos_sitl_search_writes_a_row_per_run_and_rejects_bad_input(tmp_path, capsys):
    import csv

    from saos_companion.cli import main
    out = tmp_path / "study.csv"
    assert main(["sitl", "search", "--starts", "1", "--duration", "11", "--workers", "1", "--out", str(out)]) == 0
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 6 * 2                                # 3 configurations x with/without search x 2 places
    assert {r["case"] for r in rows} == {"too low", "too far downstream"}
    assert "median time" in capsys.readouterr().out
    assert main(["sitl", "search", "--starts", "0", "--out", str(out)]) == 2
    assert main(["sitl", "search", "--set", "aircraft.controller.search.dwell_s=abc", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["--starts: expected a positive number, got 0",
                   err[1]] and "controller.search.dwell_s" in err[1] and len(err) == 2
