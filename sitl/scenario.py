"""Sweep scenarios (``configs/scenarios/*.yaml``): a named set of changes from the bundled files,
each with the physical source of its value, flown by ``saos sweep --scenario NAME``.

A scenario file::

    description: one paragraph: what the scenario is for
    changes:                        # sweep.* settings (beneath --set) and wind.* / plant.* / aircraft.*
      - key: wind.ojf_ramp.speed_mps   # keys (beneath --vary), each with the source of its value
        value: 9.2
        source: paper §VI-A, the Eclipson's flight figure (measured tunnel speed)

Every change must name its source: a simulator setting needs a physical reason, never "it makes
the effect appear". ``default`` is the bundled files as they are.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from saos_companion import bundled
from saos_companion.config import read_yaml, resolve_config_path
from saos_companion.params import ConfigError

KIND = "scenarios"
SCOPES = ("sweep", "wind", "plant", "aircraft")
TOP_KEYS = ("description", "changes")
CHANGE_KEYS = ("key", "value", "source")


@dataclass(frozen=True)
class Change:
    key: str
    value: Any
    source: str


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    changes: tuple[Change, ...] = ()

    @property
    def sweep(self) -> dict[str, Any]:
        """The sweep settings it changes (``region_excess_mps``), as ``load_sweep_params`` takes them."""
        return {c.key.split(".", 1)[1]: c.value for c in self.changes if c.key.startswith("sweep.")}

    @property
    def fixed(self) -> dict[str, Any]:
        """The wind, plant and aircraft changes as the dotted overrides ``sweep.resolve_settings`` takes."""
        return {c.key: c.value for c in self.changes if not c.key.startswith("sweep.")}


def scenario_names() -> list[str]:
    """The bundled scenarios, ``default`` first."""
    names = bundled.names(KIND)
    return sorted(names, key=lambda n: (n != "default", n))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A bundled scenario by name, or a scenario file; one ConfigError line per problem."""
    path = resolve_config_path(name_or_path, KIND)
    if not path.exists() and not Path(str(name_or_path)).suffix:
        raise ConfigError([f"--scenario {name_or_path}: no such scenario; bundled: {', '.join(scenario_names())}"])
    data = read_yaml(path)
    where = str(path)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError([f"{where}: <top>: expected a mapping, got {type(data).__name__}"])
    errors = [f"{where}: {k}: unknown key; expected one of {', '.join(TOP_KEYS)}" for k in data if k not in TOP_KEYS]
    description = data.get("description", "")
    if not isinstance(description, str):
        errors.append(f"{where}: description: expected text, got {type(description).__name__}")
    raw_changes = data.get("changes") or []
    if not isinstance(raw_changes, list):
        errors.append(f"{where}: changes: expected a list of key/value/source entries, got "
                      f"{type(raw_changes).__name__}")
        raw_changes = []
    changes = []
    for i, item in enumerate(raw_changes):
        at = f"{where}: changes.{i}"
        if not isinstance(item, dict):
            errors.append(f"{at}: expected a mapping with key, value and source, got {type(item).__name__}")
            continue
        unknown = [k for k in item if k not in CHANGE_KEYS]
        missing = [k for k in CHANGE_KEYS if k not in item]
        if unknown:
            errors.append(f"{at}.{unknown[0]}: unknown key; expected key, value and source")
        elif missing:
            errors.append(f"{at}.{missing[0]}: missing (every change names its key, value and source)")
        elif not isinstance(item["key"], str) or item["key"].split(".", 1)[0] not in SCOPES or "." not in item["key"]:
            errors.append(f"{at}.key: expected a key starting with {', '.join(s + '.' for s in SCOPES)}, got "
                          f"{item['key']!r}")
        elif not isinstance(item["source"], str) or not item["source"].strip():
            errors.append(f"{at}.source: expected the physical source of the value, as text")
        elif item["value"] is None:
            errors.append(f"{at}.value: empty value")
        else:
            changes.append(Change(item["key"], item["value"], item["source"].strip()))
    keys = [c.key for c in changes]
    errors += [f"{where}: changes: {k}: given twice" for k in sorted(set(keys)) if keys.count(k) > 1]
    if errors:
        raise ConfigError(errors)
    scenario = Scenario(path.stem, " ".join(description.split()), tuple(changes))
    _validate(scenario, where)
    return scenario


def _validate(scenario: Scenario, where: str) -> None:
    """Load what the scenario would fly, so a bad key or value is reported against the scenario file as
    ``changes.<i>``, with the key as the sweep settings or its own file names it."""
    from .sweep import load_sweep_params, resolve_settings
    errors = []
    for i, change in enumerate(scenario.changes):
        try:
            if change.key.startswith("sweep."):
                load_sweep_params({change.key.split(".", 1)[1]: change.value})
                continue
            resolve_settings(load_sweep_params({}), [], {}, fixed={change.key: change.value})
        except ConfigError as exc:
            scope = change.key.split(".", 1)[0]
            for message in exc.messages:
                inner = message.split(": ", 1)[1] if (".yaml: " in message or message.startswith("sweep: ")) \
                    else message
                errors.append(f"{where}: changes.{i}: {scope}.{inner}")
    if errors:
        raise ConfigError(errors)
