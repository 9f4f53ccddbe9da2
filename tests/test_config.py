"""Configuration: bundled files, validation messages, and `saos config check` from the shell."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from saos_companion.config import CONFIG_DIR, load_aircraft_config
from saos_companion.params import ConfigError

ECLIPSON = CONFIG_DIR / "aircraft" / "eclipson_c.yaml"


def test_bundled_aircraft_carry_the_wind_tunnel_gains_and_the_fitted_polar():
    # Gains and limits are the original airframe files'; the lift/drag model and the critical AoA
    # are fitted to the simulated wing (tests/test_polar_fit.py checks the fit itself).
    e = load_aircraft_config("eclipson_c")
    assert e.controller.speed_gain_per_s == (1.2, 1.5, 1.2)
    assert e.controller.wls.wv == (1.0, 1.0, 3.0)
    assert e.controller.pitch_max_rad == pytest.approx(math.radians(15))
    assert e.airframe.dynamic_pressure_coefficient == pytest.approx(0.1103, abs=1e-4)
    assert e.aero.cl_offset == 0.0 and e.aero.cd_offset == 0.03
    assert e.controller.critical_aoa_rad == pytest.approx(math.radians(12.0))
    s = load_aircraft_config("seal_g1500")
    assert s.airframe.dynamic_pressure_coefficient == pytest.approx(0.1573, abs=1e-4)
    assert s.controller.wls.wv == (1.0, 10.0, 3.0) and s.aero.cl_offset == 0.0
    assert s.controller.critical_aoa_rad == pytest.approx(math.radians(11.0))
    assert s.controller.pitch_max_rad == pytest.approx(math.radians(10))


def write(tmp_path: Path, mutate) -> Path:
    data = yaml.safe_load(ECLIPSON.read_text())
    mutate(data)
    path = tmp_path / "aircraft.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


BAD = {
    "negative mass": (lambda d: d["airframe"].__setitem__("mass_kg", -1.0), "airframe.mass_kg"),
    "string gain": (lambda d: d["controller"].__setitem__("position_gain_per_s", [1, "x", 1]),
                    "controller.position_gain_per_s"),
    "short vector": (lambda d: d["controller"]["wls"].__setitem__("wv", [1, 1]), "controller.wls.wv"),
    "unknown key": (lambda d: d["controller"].__setitem__("max_bank", 30), "controller.max_bank"),
    "bad choice": (lambda d: d["controller"]["switching"].__setitem__("reduced_axes", "xz"),
                   "controller.switching.reduced_axes"),
    "bool as number": (lambda d: d["controller"].__setitem__("rate_hz", True), "controller.rate_hz"),
    "angle out of range": (lambda d: d["controller"].__setitem__("max_bank_deg", 120),
                           "controller.max_bank_deg"),
    "given twice": (lambda d: d["controller"].__setitem__("max_bank_rad", 0.5), "controller.max_bank"),
    "section not a mapping": (lambda d: d.__setitem__("aero", [1, 2]), "aero"),
    "nan": (lambda d: d["airframe"].__setitem__("wing_area_m2", float("nan")), "airframe.wing_area_m2"),
    "cutoff above nyquist": (lambda d: d["controller"].__setitem__("filter_cutoff_hz", 80.0),
                             "controller.filter_cutoff_hz"),
    "missing polar": (lambda d: d["aero"].__setitem__("polar", "nowhere.csv"), "nowhere.csv"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_each_bad_value_gets_one_line_naming_file_and_key(tmp_path, case):
    mutate, key = BAD[case]
    path = write(tmp_path, mutate)
    with pytest.raises(ConfigError) as info:
        load_aircraft_config(path)
    assert len(info.value.messages) == 1, info.value.messages
    line = info.value.messages[0]
    assert str(path) in line and key in line and "\n" not in line


def test_all_errors_of_a_file_are_reported_together(tmp_path):
    def mutate(d):
        d["airframe"]["mass_kg"] = 0
        d["controller"]["rate_hz"] = "fast"
        d["controller"]["wls"]["gamma"] = -3
    with pytest.raises(ConfigError) as info:
        load_aircraft_config(write(tmp_path, mutate))
    assert len(info.value.messages) == 3


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "saos_companion.cli", *args], capture_output=True,
                          text=True, timeout=60)


def test_config_check_prints_ok_and_resolved_values():
    res = run_cli("config", "check", str(ECLIPSON))
    assert res.returncode == 0
    assert res.stdout.splitlines()[0] == "ok"
    assert "controller.max_bank_deg" in res.stdout and "30.0" in res.stdout


@pytest.mark.parametrize("content", ["controller: [1, 2\n", "airframe: {mass_kg: -2}\n", "\x00\x01binary",
                                     "- just\n- a list\n", ""])
def test_config_check_never_prints_a_traceback(tmp_path, content):
    path = tmp_path / "bad.yaml"
    path.write_text(content)
    res = run_cli("config", "check", str(path))
    if content == "":
        assert res.returncode == 0     # an empty file means all defaults
        return
    assert res.returncode == 2
    assert "Traceback" not in res.stderr + res.stdout
    for line in res.stderr.strip().splitlines():
        assert line.startswith(str(path))


def test_config_check_on_a_missing_file(tmp_path):
    res = run_cli("config", "check", str(tmp_path / "nope.yaml"))
    assert res.returncode == 2 and "no such file" in res.stderr and "Traceback" not in res.stderr
