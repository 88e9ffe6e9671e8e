"""Loading and validating TOML configuration files.

Every field is checked against a small declarative spec so that a typo or an out-of-range
value fails on load with a message naming the file and the field, not later in a run.

A configuration is declared once: a frozen dataclass whose fields are made by :func:`setting`
carries each field's check, :func:`spec_of` reads the checks back in field order and
:func:`read_section` checks a table and builds the dataclass from it::

    @dataclass(frozen=True)
    class Pad:
        current_a: float = setting(float, minimum=0.0, exclusive_minimum=True, unit="A")
        powered: bool = setting(bool, default=False)

    read_section(Pad, {"current_a": 2.0}, "pads.toml [pad]")  # Pad(current_a=2.0, powered=False)
"""

from __future__ import annotations

import json
import math
import re
import stat
import tomllib
import unicodedata
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from epds.core.errors import ConfigError
from epds.core.limits import MAX_NESTING_DEPTH, MAX_TEXT_FILE_BYTES
from epds.core.paths import path_kind


@dataclass(frozen=True)
class Field:
    """Spec of one configuration field."""

    kind: type | tuple[type, ...]
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[Any, ...] | None = None
    required: bool = True
    default: Any = None
    exclusive_minimum: bool = False
    exclusive_maximum: bool = False
    unit: str = ""


_CHECK = "config_check"
_KEY = "config_key"
_REQUIRED = object()


def setting(kind: type | tuple[type, ...], *, default: Any = _REQUIRED, key: str | None = None,
            **limits: Any) -> Any:
    """A dataclass field that carries its configuration check (a :class:`Field`): the field is
    required in the file unless it has a ``default``, which the dataclass then shares. ``key`` is
    the file's name for it where that differs from the field's (``[drones] count`` read into
    ``drones``)."""
    required = default is _REQUIRED
    metadata = {_CHECK: Field(kind, required=required, default=None if required else default, **limits)}
    if key is not None:
        metadata[_KEY] = key
    if required:
        return dataclasses.field(metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def _read_fields(cls: type) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(cls) if _CHECK in f.metadata]


def spec_of(cls: type) -> dict[str, Field]:
    """The checks of a dataclass's :func:`setting` fields by the file's names, in field order;
    fields made otherwise (derived values, what the caller supplies) are not read from the file."""
    return {f.metadata.get(_KEY, f.name): f.metadata[_CHECK] for f in _read_fields(cls)}


def field_values(cls: type, data: dict, where: str, spec: dict[str, Field] | None = None) -> dict:
    """``data`` checked against ``cls``'s settings (or ``spec``, the same names with checks a
    caller fills in from other files), keyed by the dataclass's field names."""
    values = check_section(data, spec_of(cls) if spec is None else spec, where)
    return {f.name: values[f.metadata.get(_KEY, f.name)] for f in _read_fields(cls)}


def read_section(cls: type, data: dict, where: str, **given: Any):
    """``data`` checked against ``cls``'s settings, built into ``cls`` with ``given`` (the fields
    that do not come from the file)."""
    return cls(**field_values(cls, data, where), **given)


def read_toml(path: str | Path) -> dict:
    """Read a TOML file; any problem reading it (missing, a folder or device, unreadable, too big,
    nested too deep, not UTF-8 text, not TOML) is a ConfigError naming the file."""
    path = Path(path)
    text = read_text_file(path, "configuration file", "TOML")
    check_nesting(text, str(path), comments=True)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({_one_line(exc)}); fix the syntax") from exc


def read_text_file(path: Path, what: str, syntax: str, limit: int = MAX_TEXT_FILE_BYTES) -> str:
    """The UTF-8 text of a regular file of at most ``limit`` bytes, read in one bounded read so
    that a device or a huge file never fills memory and a pipe is never waited on; ``what`` names
    the file when it is missing, ``syntax`` the kind of file to name instead."""
    try:
        info = path.stat()
        kind = path_kind(info.st_mode)
        if kind is not None:
            raise ConfigError(f"{path} is {kind}, not a regular file; name a {syntax} file")
        with open(path, "rb") as handle:
            data = handle.read(limit + 1)
    except FileNotFoundError as exc:
        raise ConfigError(f"{what} {path} does not exist; check the path") from exc
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read it ({exc.strerror}); name a readable {syntax} file") from exc
    if len(data) > limit:
        raise ConfigError(f"{path}: more than {limit} bytes, the most a {syntax} file read here may hold; "
                          "name the right file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text ({_one_line(exc)}); save the {syntax} file as UTF-8") from exc


_JSON_TOKENS = re.compile(r'"(?:[^"\\\n]|\\.)*"|[\[\]{}]')
_TOML_TOKENS = re.compile(r'"""(?:[^\\]|\\.)*?"""|\'\'\'.*?\'\'\'|"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*|[\[\]{}]',
                          re.DOTALL)
_OPENING = frozenset("[{")
_CLOSING = frozenset("]}")


def check_nesting(text: str, where: str, comments: bool = False) -> None:
    """Refuse text whose brackets and braces nest deeper than ``MAX_NESTING_DEPTH``, before any
    parser recurses into it: one pass over its tokens, brackets inside strings (and, for TOML,
    comments) skipped."""
    if sum(text.count(c) for c in _OPENING) <= MAX_NESTING_DEPTH:
        return
    depth = 0
    for token in (_TOML_TOKENS if comments else _JSON_TOKENS).finditer(text):
        mark = token.group()
        if mark in _OPENING:
            depth += 1
            if depth > MAX_NESTING_DEPTH:
                line = text.count("\n", 0, token.start()) + 1
                raise ConfigError(f"{where}: nests brackets and braces deeper than {MAX_NESTING_DEPTH} levels "
                                  f"(line {line}); no file read here needs that, so name the right file")
        elif mark in _CLOSING:
            depth = max(depth - 1, 0)


def _one_line(exc: Exception) -> str:
    return " ".join(str(exc).split())


def check_sections(raw: dict, sections, where: str) -> None:
    """The file has exactly the named top-level sections, each a table."""
    unknown = sorted(set(raw) - set(sections))
    if unknown:
        raise ConfigError(f"{where}: unknown section(s) {_unknown_names(unknown)}; valid sections are {list(sections)}")
    for name in sections:
        if name not in raw:
            raise ConfigError(f"{where}: missing section [{name}]")


def check_section(data: dict, spec: dict[str, Field], where: str) -> dict:
    """Validate ``data`` against ``spec``; return a dict with defaults filled in."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where} must be a table of fields")
    unknown = sorted(set(data) - set(spec))
    if unknown:
        raise ConfigError(f"{where}: unknown field(s) {_unknown_names(unknown)}; valid fields are {sorted(spec)}")
    out = {}
    for name, field in spec.items():
        if name not in data:
            if field.required:
                raise ConfigError(f"{where}: missing field '{name}'")
            out[name] = field.default
            continue
        out[name] = check_value(data[name], field, f"{where}: field '{name}'")
    return out


def _unknown_names(keys: list[str]) -> str:
    """Unknown keys as a list, each written in ASCII, and what makes one that looks like a valid
    name differ from it: its first character outside ASCII (a Cyrillic letter for a Latin one, a
    zero-width space), which no field or section name holds; named, since on screen the key and
    the name look the same."""
    named = "[" + ", ".join(ascii(k) for k in keys) + "]"
    for key in keys:
        odd = next((c for c in key if not c.isascii()), None)
        if odd is not None:
            return (f"{named} ({ascii(key)} holds U+{ord(odd):04X} {unicodedata.name(odd, 'an unnamed character')}, "
                    "which no field or section name holds: retype the key)")
    return named


def check_value(value: Any, field: Field, where: str) -> Any:
    kinds = field.kind if isinstance(field.kind, tuple) else (field.kind,)
    if float in kinds and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if isinstance(value, bool) and bool not in kinds:
        raise ConfigError(f"{where} must be {_kind_name(kinds)}, not a boolean")
    if not isinstance(value, kinds):
        raise ConfigError(f"{where} must be {_kind_name(kinds)}, got {value!r}")
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{where} must be finite, got {value!r}")
    if field.choices is not None and value not in field.choices:
        raise ConfigError(f"{where} is {value!r}; choose one of {list(field.choices)}")
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        unit = f" {field.unit}" if field.unit else ""
        if field.minimum is not None:
            if value < field.minimum or (field.exclusive_minimum and value == field.minimum):
                bound = ">" if field.exclusive_minimum else ">="
                raise ConfigError(f"{where} is {value}{unit}; it must be {bound} {field.minimum}{unit}")
        if field.maximum is not None:
            if value > field.maximum or (field.exclusive_maximum and value == field.maximum):
                bound = "<" if field.exclusive_maximum else "<="
                raise ConfigError(f"{where} is {value}{unit}; it must be {bound} {field.maximum}{unit}")
    return value


def _no_constant(name: str):
    raise ValueError(f"{name} is not a number JSON may hold")


def _finite_float(text: str) -> float:
    """A JSON number as a float; one too large for a float (``1e999``) would become infinity."""
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"{text} is not a finite number")
    return value


def _once_each(pairs: list[tuple[str, Any]], where: str) -> dict:
    """A JSON object whose keys are given once each: a key given twice would leave it to the
    parser which value is read (Python's keeps the last, silently), so it is refused by name."""
    values = dict(pairs)
    if len(values) < len(pairs):
        seen: set[str] = set()
        twice = next(key for key, _ in pairs if key in seen or seen.add(key))
        raise ConfigError(f"{where}: key {twice!r} is given more than once in one JSON object; give each key "
                          "once: drop or rename the others")
    return values


def _kind_name(kinds: tuple[type, ...]) -> str:
    return " or ".join(k.__name__ for k in kinds)


def read_json_object(path: str | Path, what: str) -> dict:
    """Read a JSON file that must hold one object; ``what`` names it in error messages. The file
    is bounded in size and nesting as :func:`read_toml`'s are."""
    path = Path(path)
    values = parse_json(read_text_file(path, what, "JSON"), str(path))
    if not isinstance(values, dict):
        raise ConfigError(f"{path}: must hold a JSON object of {what}; wrap the fields in {{...}}")
    return values


def parse_json(text: str, where: str) -> Any:
    """JSON text checked for nesting and parsed with NaN and infinities refused."""
    check_nesting(text, where)
    try:
        return json.loads(text, parse_constant=_no_constant, parse_float=_finite_float,
                          object_pairs_hook=lambda pairs: _once_each(pairs, where))
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{where}: not valid JSON at line {exc.lineno} ({exc.msg}); fix the syntax") from exc
    except ValueError as exc:
        raise ConfigError(f"{where}: not valid JSON ({_one_line(exc)}); write finite numbers") from exc
