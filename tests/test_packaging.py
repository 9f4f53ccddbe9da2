"""What an installed `saos` needs: the bundled configs shipped as package data (every kind, found with
importlib.resources), `saos config show`, and a flight path that runs without the simulator package.
The wheel itself is built and installed into a fresh venv by `.ci/run`."""

from __future__ import annotations

import fnmatch
import subprocess
import sys
from pathlib import Path

import pytest

from saos_companion import bundled
from saos_companion.cli import main
from saos_companion.config import load_aircraft_config, resolve_config_path

ROOT = Path(__file__).resolve().parent.parent
WITHOUT_SITL = [sys.executable, str(Path(__file__).with_name("without_sitl.py"))]
tomllib = pytest.importorskip("tomllib")
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_every_package_of_the_tree_is_in_the_distribution():
    found = {".".join(p.parent.relative_to(ROOT).parts) for top in ("saos_companion", "sitl")
             for p in (ROOT / top).rglob("__init__.py")}
    assert set(PYPROJECT["packages"]) == found | {bundled.PACKAGE}
    assert PYPROJECT["package-dir"] == {bundled.PACKAGE: "configs"}


def test_every_bundled_file_of_every_kind_is_package_data():
    """A new kind (a folder under configs/) ships without touching the packaging."""
    globs = PYPROJECT["package-data"][bundled.PACKAGE]
    files = [p.relative_to(ROOT / "configs").as_posix() for p in (ROOT / "configs").rglob("*")
             if p.is_file() and "__pycache__" not in p.parts and p.name != "__init__.py"]
    assert files and [f for f in files if not any(fnmatch.fnmatch(f, g) for g in globs)] == []
    assert bundled.root() == ROOT / "configs"          # this checkout's, through importlib.resources
    assert set(bundled.kinds()) == {p.name for p in (ROOT / "configs").iterdir() if p.is_dir()
                                    and p.name != "__pycache__"}


def test_config_show_prints_the_bundled_file_as_it_is(capsys):
    assert main(["config", "show", "companion/default"]) == 0
    assert capsys.readouterr().out == (ROOT / "configs" / "companion" / "default.yaml").read_text()
    assert main(["config", "show", "ojf_ramp"]) == 0                     # one kind has it: no kind needed
    assert capsys.readouterr().out.startswith("#")
    assert main(["config", "show"]) == 0
    listing = capsys.readouterr().out
    assert all(f"{kind}: " in listing for kind in bundled.kinds()) and "eclipson_c, seal_g1500" in listing


@pytest.mark.parametrize("name, says", [("eclipson_c", "bundled as aircraft/eclipson_c and plant/eclipson_c"),
                                        ("nothing", "no bundled file of that name"),
                                        ("aircraft/nothing", "no bundled aircraft file 'nothing'"),
                                        ("nokind/x", "no bundled kind 'nokind'")])
def test_config_show_of_a_wrong_name_is_one_line(name, says, capsys):
    assert main(["config", "show", name]) == 2
    err = capsys.readouterr().err
    assert says in err and len(err.strip().splitlines()) == 1


def test_a_file_given_by_path_still_wins(tmp_path, monkeypatch):
    """--config FILE and relative paths (from the working directory) keep working beside bundled names."""
    mine = tmp_path / "eclipson_c"                                       # a file named like a bundled one
    mine.write_text((ROOT / "configs" / "aircraft" / "eclipson_c.yaml").read_text()
                    .replace("mass_kg: 0.716", "mass_kg: 0.8"))
    monkeypatch.chdir(tmp_path)
    assert resolve_config_path("eclipson_c") == Path("eclipson_c")
    assert load_aircraft_config("eclipson_c").airframe.mass_kg == 0.8
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "plane.yaml").write_text(mine.read_text())
    assert load_aircraft_config("sub/plane.yaml").airframe.mass_kg == 0.8
    assert resolve_config_path("seal_g1500") == bundled.path("aircraft", "seal_g1500")
    assert main(["config", "check", "sub/plane.yaml"]) == 0


def test_the_flight_path_needs_no_simulator(tmp_path):
    """`saos run`/`preflight`/`log` fly with `sitl` unimportable (tests/test_runtime_cli.py and
    tests/test_preflight.py run them so); here: the check has teeth, and the CLI's own set-up needs none."""
    blocked = subprocess.run(WITHOUT_SITL + ["sweep", "--refs", "1", "--duration", "1", "--out", str(tmp_path)],
                             capture_output=True, text=True, timeout=60)
    assert blocked.returncode != 0 and "simulator package is not installed" in blocked.stderr
    for argv in (["--help"], ["run", "--params"], ["config", "check", "eclipson_c"], ["config", "show", "sitl/default"],
                 ["preflight", "--help"], ["log", "summary", "--help"]):
        done = subprocess.run(WITHOUT_SITL + argv, capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, (argv, done.stderr)
