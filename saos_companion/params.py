"""Declare tunables once; derive loading, validation, `saos config check` output and docs from it.

A tunable is a dataclass field created with :func:`param`. Its metadata (:class:`Spec`) says what it
means, its SI unit, its range and, for angles, that users write it in degrees. The loader in this
module walks nested dataclasses, so a whole configuration file is one tree of typed sections — the
way PX4 declares module parameters in YAML next to the code that uses them.

Angles are stored in radians in fields whose name ends in ``_rad`` (angular rates: ``_radps``). If
the field is declared with ``deg=True`` a YAML file may give either ``<name>_rad`` or ``<name>_deg``
(rates: ``_radps`` or ``_dps``), converted on load.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import reprlib
import typing
from dataclasses import dataclass, field
from typing import Any, Iterator


@dataclass(frozen=True)
class Spec:
    """What a tunable means and which values it accepts (ranges in the stored SI unit)."""

    doc: str
    unit: str = "-"
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] | None = None
    deg: bool = False  # users may write it in degrees (field name ends in _rad)
    min_exclusive: bool = False


def param(default: Any, doc: str, unit: str = "-", *, min: float | None = None,
          max: float | None = None, choices: tuple[str, ...] | None = None,
          deg: bool = False, min_exclusive: bool = False) -> Any:
    """A declared tunable: the dataclass field plus its :class:`Spec`."""
    spec = Spec(doc=doc, unit=unit, min=min, max=max, choices=choices, deg=deg,
                min_exclusive=min_exclusive)
    return field(default=default, metadata={"spec": spec})


def section(cls: type) -> Any:
    """A nested section (another dataclass of tunables) with all-default values."""
    return field(default_factory=cls)


class ConfigError(Exception):
    """One or more configuration problems; each message is one line naming file and key."""

    def __init__(self, messages: list[str]):
        super().__init__("\n".join(messages))
        self.messages = messages


def _is_section(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


DEGREE_SUFFIXES = (("_radps", "_dps"), ("_rad", "_deg"))   # stored name ending -> the same in degrees


def degree_name(name: str) -> str | None:
    """``pitch_max_rad`` -> ``pitch_max_deg``, ``rate_radps`` -> ``rate_dps``; None for other names."""
    for rad, deg in DEGREE_SUFFIXES:
        if name.endswith(rad):
            return name[:-len(rad)] + deg
    return None


def _yaml_names(f: dataclasses.Field) -> list[str]:
    spec: Spec | None = f.metadata.get("spec")
    in_degrees = degree_name(f.name) if spec is not None and spec.deg else None
    return [f.name, in_degrees] if in_degrees else [f.name]


_SHOW = reprlib.Repr()
_SHOW.maxlevel, _SHOW.maxlist, _SHOW.maxdict, _SHOW.maxtuple = 3, 8, 4, 8
_SHOW.maxstring, _SHOW.maxother, _SHOW.maxlong = 60, 60, 40


def _show(value: Any) -> str:
    """``repr`` for a message: short values as they are, long or deeply nested ones cut to one short line."""
    return _SHOW.repr(value)


def _fmt_range(spec: Spec, to_user: float) -> str:
    lo = "-inf" if spec.min is None else f"{spec.min * to_user:g}"
    hi = "inf" if spec.max is None else f"{spec.max * to_user:g}"
    return f"{'(' if spec.min_exclusive else '['}{lo}, {hi}]"   # '(': the minimum itself is not allowed


def _check_number(value: Any, spec: Spec, scale: float, want_int: bool) -> tuple[float | None, str | None]:
    """Convert one YAML scalar to a stored number, or say why it is not acceptable."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None, f"expected a number, got {_show(value)}"
    if want_int and not isinstance(value, int):
        return None, f"expected an integer, got {_show(value)}"
    try:
        finite = math.isfinite(value)
    except OverflowError:   # an integer beyond any float (400 digits)
        finite = False
    if not finite:
        return None, f"expected a finite number, got {_show(value)}"
    stored = value * scale if not want_int else value
    to_user = 1.0 / scale
    if spec.min is not None and (stored < spec.min or (spec.min_exclusive and stored <= spec.min)):
        return None, f"{_show(value)} is out of range {_fmt_range(spec, to_user)}"
    if spec.max is not None and stored > spec.max:
        return None, f"{_show(value)} is out of range {_fmt_range(spec, to_user)}"
    return stored, None


def _convert(value: Any, tp: Any, spec: Spec, scale: float) -> tuple[Any, str | None]:
    origin = typing.get_origin(tp)
    if tp is bool:
        if not isinstance(value, bool):
            return None, f"expected true or false, got {_show(value)}"
        return value, None
    if tp is str:
        if not isinstance(value, str):
            return None, f"expected a string, got {_show(value)}"
        if spec.choices is not None and value not in spec.choices:
            return None, f"expected one of {', '.join(spec.choices)}, got {_show(value)}"
        return value, None
    if tp is float or tp is int:
        return _check_number(value, spec, scale, want_int=tp is int)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            what = "numbers" if all(a is float or a is int for a in args) else "values"
            return None, f"expected a list of {len(args)} {what}, got {_show(value)}"
        out = []
        for i, (item, item_tp) in enumerate(zip(value, args)):
            converted, err = _convert(item, item_tp, spec, scale)
            if err:
                return None, f"item {i}: {err}"
            out.append(converted)
        return tuple(out), None
    raise TypeError(f"unsupported parameter type {tp!r}")  # a declaration bug, not user input


def load_section(cls: type, data: Any, where: str, errors: list[str], prefix: str = "") -> Any:
    """Build ``cls`` from a YAML mapping; append one line per problem to ``errors``.

    ``where`` is the file name used in messages; ``prefix`` the dotted key of this section.
    Returns an instance built from what was valid (defaults elsewhere) so that all errors of a
    file are reported in one pass.
    """
    if data is None:
        data = {}
    if not isinstance(data, dict):
        errors.append(f"{where}: {prefix[:-1] or '<top>'}: expected a mapping, got {type(data).__name__}")
        return cls()
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    known: set[str] = set()
    for f in dataclasses.fields(cls):
        names = _yaml_names(f)
        known.update(names)
        key = f"{prefix}{f.name}"
        tp = hints[f.name]
        present = [n for n in names if n in data]
        if _is_section(tp):
            kwargs[f.name] = load_section(tp, data.get(f.name), where, errors, key + ".")
            continue
        if not present:
            continue
        if len(present) > 1:
            errors.append(f"{where}: {prefix}{present[0]}: given twice (also as {present[1]})")
            continue
        name = present[0]
        spec: Spec = f.metadata["spec"]
        scale = math.pi / 180.0 if name != f.name else 1.0
        value, err = _convert(data[name], tp, spec, scale)
        if err:
            errors.append(f"{where}: {prefix}{name}: {err}")
        else:
            kwargs[f.name] = value
    for unknown in sorted(set(data) - known, key=str):
        close = difflib.get_close_matches(str(unknown), sorted(known), n=1)
        hint = f" (did you mean {close[0]}?)" if close else ""
        errors.append(f"{where}: {prefix}{unknown}: unknown key{hint}")
    obj = cls(**kwargs)
    check = getattr(obj, "check", None)
    if check is not None:
        for key, message in check():
            errors.append(f"{where}: {prefix}{key}: {message}")
    return obj


@dataclass(frozen=True)
class Row:
    """One resolved tunable, for printing and documentation."""

    key: str
    value: Any
    unit: str
    doc: str


def _user_value(value: Any, spec: Spec) -> tuple[Any, str]:
    if spec.deg:
        conv = (lambda v: round(math.degrees(v), 6))
        shown = tuple(conv(v) for v in value) if isinstance(value, tuple) else conv(value)
        return shown, "deg/s" if spec.unit == "rad/s" else "deg"
    return value, spec.unit


def rows(obj: Any, prefix: str = "") -> Iterator[Row]:
    """Every tunable of a configuration tree with its value in the user's unit."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            yield from rows(value, f"{prefix}{f.name}.")
            continue
        spec: Spec = f.metadata["spec"]
        shown, unit = _user_value(value, spec)
        name = (degree_name(f.name) if spec.deg else None) or f.name
        yield Row(f"{prefix}{name}", shown, unit, spec.doc)


def declarations(cls: type, prefix: str = "") -> Iterator[tuple[str, Spec, Any]]:
    """Every declared tunable of a section class: dotted key, spec, default (for docs)."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if _is_section(hints[f.name]):
            yield from declarations(hints[f.name], f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", f.metadata["spec"], f.default
