"""The repository stands alone: nothing in it (code, comments, configs, docs, tests) cites notes that are not
in it or issue numbers a reader of a clone cannot follow, and README and docs speak impersonally or with
"we". A source is cited by its public name instead: a paper section, a file and parameter of the original
code (tudelft/paparazzi, branch never_landing_drone), PX4 or ArduPilot documentation, or a file of docs/."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
THIS = Path(__file__).resolve()

# notes that live outside the repository (the names are spelled in pieces so this file does not cite them)
OUTSIDE_NOTES = ("DESIGN", "anchor_" + "paparazzi", "prototype_" + "findings", "mav" + "link", "mc" + "ap")
CITATION = re.compile(
    r"\bshared/|\bshared (?:reference|research|note)|\breference/|\bresearch note"
    r"|\b(?:" + "|".join(OUTSIDE_NOTES) + r")\.md\b"
    r"|\bissues? #?\d+|\(#\d+\)",
    re.IGNORECASE)
BARE_SITL_NOTE = re.compile(r"(?<![\w/])sitl\.md")        # docs/sitl.md is in the repository; the note is not
FIRST_PERSON = re.compile(
    r"\bI(?:'m|'ve|'d|'ll)\b|\b[Mm]y\b|\b[Mm]e\b|\b[Mm]yself\b|\b[Mm]ine\b"
    r"|\bI (?:am|was|have|had|did|do|think|thought|found|find|give|gave|traced|used|ran|measured|chose|picked"
    r"|assume|assumed|guess|believe|could|would|will|can|see|saw|tried|got|checked|evaluated|wrote|made|kept"
    r"|added|fixed|built|suspect|expect|noticed|prefer|read|looked)\b")


def _files() -> list[Path]:
    try:
        names = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
        paths = [ROOT / n for n in names]
    except (OSError, subprocess.CalledProcessError):          # not a git checkout: the tree as it is
        skip = {".venv", ".git", "build", "__pycache__", ".pytest_cache"}
        paths = [p for p in ROOT.rglob("*") if p.is_file() and not skip & set(p.relative_to(ROOT).parts)]
    return [p for p in paths if p.resolve() != THIS and p.is_file()]


def _text_lines(path: Path):
    try:
        text = path.read_text(encoding="utf-8")
    except (UnicodeDecodeError, OSError):
        return                                                 # binary (images, data)
    yield from enumerate(text.splitlines(), start=1)


def test_nothing_cites_notes_outside_the_repository_or_issue_numbers():
    found = []
    for path in _files():
        rel = path.relative_to(ROOT).as_posix()
        in_docs = rel.startswith("docs/")
        for n, line in _text_lines(path):
            if CITATION.search(line) or (BARE_SITL_NOTE.search(line) and not in_docs):
                found.append(f"{rel}:{n}: {line.strip()[:120]}")
    assert not found, "cite the public source or docs/ instead:\n" + "\n".join(found)


def test_readme_and_docs_speak_impersonally_or_with_we():
    found = []
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")), ROOT / "systemd" / "README.md"]:
        for n, line in _text_lines(path):
            if FIRST_PERSON.search(line):
                found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()[:120]}")
    assert not found, "\n".join(found)


def test_the_patterns_catch_what_they_are_for():
    """The check has teeth: each kind of citation it exists for is caught, and the public ones are not."""
    shared, issue = "sha" + "red", "iss" + "ue"        # spelt apart, so this file does not cite them itself
    ref = "ref" + "erence"
    caught = ["see " + shared + "/" + ref + "/x.md", "(" + shared + " " + ref + " " + "sitl.md §2)",
              OUTSIDE_NOTES[1] + ".md §7", OUTSIDE_NOTES[0] + ".md §4", "Targets (" + issue + " 3):", "fixed in (#12)",
              "the " + "research note"]
    assert all(CITATION.search(s) for s in caught)
    assert BARE_SITL_NOTE.search("mass (" + "sitl.md §2)") and not BARE_SITL_NOTE.search("docs/sitl.md")
    public = ["paper §V-B", "conf/airframes/TUDELFT/eclipson_indoor_OJF_MAY24.xml", "docs/sitl.md, \"Wind fields\"",
              "PX4 COM_OF_LOSS_T", "shared by every preset"]
    assert not any(CITATION.search(s) for s in public)
    assert FIRST_PERSON.search("in the runs " + "I traced") and FIRST_PERSON.search("my" + " estimate")
    assert not FIRST_PERSON.search("P and I gains, I/O, Table I; we measured")
