"""The bundled configuration files: ``configs/<kind>/<name>.yaml`` in the source tree, installed as the
package ``saos_companion.configs`` and found with ``importlib.resources``, so a checkout, an editable
install and a wheel all find them. Generic over kinds: a kind is a folder of the bundle."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from .params import ConfigError

PACKAGE = "saos_companion.configs"
SUFFIX = ".yaml"


def root() -> Path:
    """The folder of the bundle (installed packages are on disk: a wheel installs unzipped)."""
    return Path(str(resources.files(PACKAGE)))


def kinds() -> list[str]:
    return sorted(p.name for p in root().iterdir() if p.is_dir() and not p.name.startswith(("_", ".")))


def names(kind: str) -> list[str]:
    return sorted(p.stem for p in (root() / kind).glob(f"*{SUFFIX}"))


def path(kind: str, name: str) -> Path:
    """Where the bundled file ``name`` of ``kind`` is (whether or not it exists)."""
    return root() / kind / f"{name}{SUFFIX}"


def find(name: str) -> Path:
    """A bundled file by ``KIND/NAME``, or by ``NAME`` alone where one kind has it; one-line errors."""
    kind, _, bare = name.rpartition("/")
    if kind:
        if kind not in kinds():
            raise ConfigError([f"{name}: no bundled kind {kind!r} (kinds: {', '.join(kinds())})"])
        if bare not in names(kind):
            raise ConfigError([f"{name}: no bundled {kind} file {bare!r} ({kind}: {', '.join(names(kind))})"])
        return path(kind, bare)
    having = [k for k in kinds() if bare in names(k)]
    if not having:
        raise ConfigError([f"{name}: no bundled file of that name (`saos config show` lists them)"])
    if len(having) > 1:
        raise ConfigError([f"{name}: bundled as " + " and ".join(f"{k}/{bare}" for k in having) + "; say which"])
    return path(having[0], bare)
