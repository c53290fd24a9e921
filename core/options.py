"""Typed option schemas for plugins and config sections.

A plugin declares ``options = {"tau": Option(1000.0, "float", "...", positive)}``;
:func:`resolve_options` fills defaults, rejects unknown keys and checks types and
ranges, raising :class:`~sephyr.errors.ConfigError` with the key path.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from .errors import ConfigError, reject_unknown
from .shapes.shapes import MAX_COORDINATE

REQUIRED = object()
"""Marker default: the option has no default and must be given."""

_TYPE_NAMES = {
    "float": "a number",
    "int": "an integer",
    "bool": "true or false",
    "str": "a string",
    "vector": "a list of numbers",
    "table": "a table (dict)",
    "list": "a list",
    "any": "any value",
}


@dataclass(frozen=True)
class Option:
    """One documented option of a plugin or config section."""

    default: Any = REQUIRED
    type: str = "float"
    doc: str = ""
    check: Callable[[Any], str | None] | None = None
    choices: tuple | None = None
    length: int | None = None  # for vectors
    allow_inf: bool = False  # for floats where inf means "no bound"

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def describe_type(self) -> str:
        text = _TYPE_NAMES.get(self.type, self.type)
        if self.type == "vector" and self.length:
            text = f"a list of {self.length} numbers"
        if self.choices:
            text = "one of " + ", ".join(repr(c) for c in self.choices)
        accepted = getattr(self.check, "accepted", None)
        if accepted:
            text = accepted
        return text


# A check returns None when the value is fine, else the accepted range in words.
def _accepts(text: str):
    def mark(fn):
        fn.accepted = text
        return fn

    return mark


@_accepts("a number > 0")
def positive(value: float) -> str | None:
    return None if value > 0 else positive.accepted


@_accepts("a number >= 0")
def non_negative(value: float) -> str | None:
    return None if value >= 0 else non_negative.accepted


@_accepts(f"a length > 0 and <= {MAX_COORDINATE:g} m")
def positive_length(value: float) -> str | None:
    """Sizes in metres: beyond the geometry layer's largest coordinate the kernels' arithmetic degrades."""
    return None if 0 < value <= MAX_COORDINATE else positive_length.accepted


MAX_HORIZON_S = 3600.0
"""Longest fixed horizon, in seconds: an OCP of more than an hour is far more often a unit slip (milliseconds
written as seconds) than a plan."""


@_accepts(f"a duration > 0 and <= {MAX_HORIZON_S:g} s (an hour: longer is more likely milliseconds than seconds)")
def horizon_length(value: float) -> str | None:
    return None if 0 < value <= MAX_HORIZON_S else horizon_length.accepted


def at_least(bound: float) -> Callable[[Any], str | None]:
    @_accepts(f"a number >= {bound}")
    def check(value: float) -> str | None:
        return None if value >= bound else check.accepted

    return check


def positive_at_most(bound: float, why: str = "") -> Callable[[Any], str | None]:
    @_accepts(f"a number > 0 and <= {bound:g}{why}")
    def check(value: float) -> str | None:
        return None if 0 < value <= bound else check.accepted

    return check


def in_range(lo: float, hi: float) -> Callable[[Any], str | None]:
    @_accepts(f"a number in [{lo}, {hi}]")
    def check(value: float) -> str | None:
        return None if lo <= value <= hi else check.accepted

    return check


def _finite(value: float) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def coerce(option: Option, value: Any, key: str) -> Any:
    """Check ``value`` against ``option``; return the normalised value."""
    kind = option.type
    bad = ConfigError(key, f"got {value!r} ({type(value).__name__})", accepted=option.describe_type())
    if kind == "float":
        if option.allow_inf and (value == "inf" or (isinstance(value, float) and value == math.inf)):
            return math.inf  # "inf" is how results write it back (JSON has no infinity)
        if not _finite(value):
            if isinstance(value, float):
                raise ConfigError(key, f"got {value!r}, which is not finite", accepted="a finite number")
            raise bad
        value = float(value)
    elif kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                accepted = option.describe_type()
                needs = (
                    accepted
                    if accepted.startswith("an integer")
                    else f"an integer ({accepted.removeprefix('a number ')})"
                    if accepted.startswith("a number")
                    else f"an integer; {accepted}"
                )
                raise ConfigError(key, f"got {value!r} ({type(value).__name__}), not an integer", accepted=needs)
    elif kind == "bool":
        if not isinstance(value, bool):
            raise bad
    elif kind == "str":
        if not isinstance(value, str):
            raise bad
    elif kind == "vector":
        if not isinstance(value, (list, tuple)) or not all(_finite(v) for v in value):
            if isinstance(value, (list, tuple)) and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
            ):
                raise ConfigError(key, f"got {list(value)!r}, which has a non-finite entry", accepted="finite numbers")
            raise bad
        if option.length is not None and len(value) != option.length:
            raise ConfigError(key, f"got {len(value)} numbers", accepted=option.describe_type())
        value = [float(v) for v in value]
    elif kind == "table":
        if not isinstance(value, Mapping):
            raise bad
        value = dict(value)
    elif kind == "list":
        if not isinstance(value, (list, tuple)):
            raise bad
        value = list(value)
    if option.choices is not None and value not in option.choices:
        raise ConfigError(key, f"got {value!r}", accepted=option.describe_type())
    if option.check is not None:
        accepted = option.check(value)
        if accepted:
            raise ConfigError(key, f"got {value!r}, which is out of range", accepted=accepted)
    return value


def resolve_options(schema: Mapping[str, Option], given: Mapping[str, Any], path: str) -> dict[str, Any]:
    """Validate ``given`` against ``schema``; return a dict with every key filled.

    Errors name ``path.key`` (just ``key`` for an empty ``path``: a plugin's
    constructor, whose caller adds the section).
    """
    if not isinstance(given, Mapping):
        raise ConfigError(path, f"got {given!r}", accepted="a table")
    within = f"{path}." if path else ""
    reject_unknown(given, sorted(schema), within)
    resolved: dict[str, Any] = {}
    for name, option in schema.items():
        key = f"{within}{name}"
        if name in given:
            resolved[name] = coerce(option, given[name], key)
        elif option.required:
            raise ConfigError(key, "missing required key", accepted=option.describe_type())
        else:
            resolved[name] = _copy_default(option.default)
    return resolved


def _copy_default(value: Any) -> Any:
    if isinstance(value, list):
        return list(value)
    if isinstance(value, dict):
        return dict(value)
    return value
