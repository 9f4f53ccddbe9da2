"""A corpus of malformed configuration files: `saos` rejects each with one line naming the file and the key.

``tests/data/bad_configs/<kind>/*.yaml`` holds one problem per file, for every kind of configuration
file (aircraft, companion, sitl, plant, wind, sweep scenarios) and every way a user gets one wrong: not YAML, not text,
not a mapping, unknown keys, wrong types, NaN and infinities, huge numbers, out of range, not among the
choices, keys given twice, sections given as values, constraints across fields, missing referenced
files. ``expected.yaml`` says per file which key the line must name and what it must say. Each file
goes through the real CLI entry point, in-process, with the command that reads its kind; the command
must exit 2 with exactly one line on stderr. The bundled files under ``configs/`` are the positive
control.
"""

from __future__ import annotations

import errno
import os
import pathlib
import shutil
import socket
from pathlib import Path

import pytest

from saos_companion.cli import main
from saos_companion import bundled
from saos_companion.config import CONFIG_DIR, load_aircraft_config, read_yaml
from saos_companion.runtime.config import load_companion_config
from sitl.autopilot.config import load_sitl_config
from sitl.plant.config import load_plant_config
from sitl.scenario import load_scenario
from sitl.wind import load_wind_config

CORPUS = Path(__file__).resolve().parent / "data" / "bad_configs"
KINDS = ("aircraft", "companion", "sitl", "plant", "wind", "scenarios")
MANIFEST = read_yaml(CORPUS / "expected.yaml")      # the project's own reader: a key given twice fails here
LOADERS = {"aircraft": load_aircraft_config, "companion": load_companion_config, "sitl": load_sitl_config,
           "plant": load_plant_config, "wind": load_wind_config, "scenarios": load_scenario}


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _command(kind: str, path: str, tmp_path: Path, key: str | None = None) -> list[str]:
    """The command that reads a file of this kind, made to stop right after loading if it is accepted."""
    if kind == "aircraft":
        return ["config", "check", path]
    if kind == "companion":     # no flight: 0 s; a link to the discard port; no log
        return ["run", "--config", path, "--duration", "0", "--no-view", "--no-log",
                "--connection", "udpout:127.0.0.1:9"]
    if kind == "sitl":          # no flight: 0 s; free ports, unless the file's link section is the case
        ports = [] if (key or "").startswith("link.") else ["--gcs-port", "0", "--port", str(_free_udp_port()),
                                                                     "--local-port", "0"]
        return ["sitl", "--config", path, "--duration", "0", "--quiet", *ports]
    if kind == "scenarios":     # a sweep of one short run, if a file were wrongly accepted
        return ["sweep", "--scenario", path, "--refs", "1", "--duration", "1", "--no-plots", "--out",
                str(tmp_path / "sweep")]
    out = ["--out", str(tmp_path / "map.png"), "--resolution", "0.5"]
    if kind == "plant":
        return ["sitl", "map", "--aircraft", path, "--wind", "ojf_ramp", *out]
    return ["sitl", "map", "--aircraft", "eclipson_c", "--wind", path, *out]


def _stderr_lines(argv: list[str], capsys) -> tuple[int, list[str]]:
    code = main(argv)
    return code, capsys.readouterr().err.splitlines()


def _cases():
    for kind in KINDS:
        for name, expected in MANIFEST[kind].items():
            marks = [pytest.mark.xfail(strict=True, reason=expected["xfail"])] if "xfail" in expected else []
            yield pytest.param(kind, name, expected.get("key"), str(expected["says"]), id=f"{kind}/{name}",
                               marks=marks)


@pytest.mark.parametrize("kind, name, key, says", list(_cases()))
def test_a_malformed_file_is_rejected_in_one_line_naming_file_and_key(kind, name, key, says, tmp_path, capsys,
                                                                       monkeypatch):
    monkeypatch.chdir(tmp_path)     # whatever a wrongly accepted file writes lands here
    path = str(CORPUS / kind / name)
    code, lines = _stderr_lines(_command(kind, path, tmp_path, key), capsys)
    assert (code, len(lines)) == (2, 1), lines
    line = lines[0]
    assert "Traceback" not in line and "internal error" not in line
    prefix = f"{path}: {key}: " if key else f"{path}: "
    assert line.startswith(prefix), line
    assert says in line[len(prefix):], line


def test_the_manifest_lists_exactly_the_corpus():
    assert set(MANIFEST) == set(KINDS)
    assert {p.name for p in CORPUS.iterdir() if p.is_dir()} == set(KINDS)
    for kind in KINDS:
        assert {p.name for p in (CORPUS / kind).iterdir()} == set(MANIFEST[kind]), kind
        for name, expected in MANIFEST[kind].items():
            assert set(expected) <= {"key", "says", "xfail"} and "says" in expected, (kind, name)


@pytest.mark.parametrize("kind", KINDS)
def test_a_missing_file_is_one_line(kind, tmp_path, capsys):
    path = str(CORPUS / kind / "does_not_exist.yaml")
    code, lines = _stderr_lines(_command(kind, path, tmp_path), capsys)
    assert (code, lines) == (2, [f"{path}: no such file"])


@pytest.mark.parametrize("kind", KINDS)
def test_an_unreadable_file_is_one_line(kind, tmp_path, capsys, monkeypatch):
    path = tmp_path / "unreadable.yaml"
    shutil.copy(sorted((CONFIG_DIR / kind).glob("*.yaml"))[0], path)
    path.chmod(0)
    if os.access(path, os.R_OK):    # root reads anything: make the read fail as it would for a user
        read_bytes = pathlib.Path.read_bytes

        def refuse(self: Path) -> bytes:
            if self == path:
                raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(self))
            return read_bytes(self)
        monkeypatch.setattr(pathlib.Path, "read_bytes", refuse)
    try:
        code, lines = _stderr_lines(_command(kind, str(path), tmp_path), capsys)
    finally:
        path.chmod(0o644)
    assert (code, lines) == (2, [f"{path}: cannot read: Permission denied"])


def test_an_empty_file_means_all_defaults(tmp_path, capsys):
    """Decided earlier (tests/test_config.py): an empty file is not an error but every default."""
    path = tmp_path / "empty.yaml"
    path.write_text("# nothing set\n")
    code, lines = _stderr_lines(["config", "check", str(path)], capsys)
    assert (code, lines) == (0, [])


def test_every_folder_of_bundled_configs_has_a_loader():
    assert set(bundled.kinds()) == set(LOADERS)


@pytest.mark.parametrize("path", sorted(CONFIG_DIR.glob("*/*.yaml")), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_bundled_config_loads_cleanly(path, capsys):
    kind = path.parent.name
    cfg = LOADERS[kind](path)
    if kind == "aircraft":
        code, lines = _stderr_lines(["config", "check", str(path)], capsys)
        assert (code, lines) == (0, [])
    if kind == "companion":         # the files it names load too
        load_aircraft_config(cfg.aircraft)
    if kind == "sitl":
        load_aircraft_config(cfg.aircraft)
        load_plant_config(cfg.plant or cfg.aircraft)
        load_wind_config(cfg.wind)
