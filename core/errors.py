"""The sephyr error hierarchy.

Every error a user can trigger with bad input is a :class:`ConfigError` (or a
subclass) whose message names the config key, the bad value and what is
accepted.  Solver failures are *results*, not exceptions; :class:`SolverError`
is reserved for a solver that cannot even be set up.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

from .shapes import errors as shape_errors


def closest(name: str, candidates: Iterable[str]) -> str | None:
    """The candidate a mistyped ``name`` most likely meant, if one is close."""
    matches = difflib.get_close_matches(str(name), [str(c) for c in candidates], n=1, cutoff=0.6)
    return matches[0] if matches else None


def reject_unknown(given: Iterable[str], accepted: Iterable[str], within: str = "", problem: str = "unknown key"):
    """A ConfigError for the first of ``given`` that is not ``accepted`` (keyed ``within`` + it, with a suggestion)."""
    accepted = list(accepted)
    unknown = sorted(set(given) - set(accepted))
    if unknown:
        raise ConfigError(
            f"{within}{unknown[0]}",
            problem,
            accepted=", ".join(accepted) or "none",
            suggestion=closest(unknown[0], accepted),
        )


class SephyrError(Exception):
    """Base class of every error raised on purpose by sephyr."""


class ConfigError(SephyrError, ValueError):
    """Invalid configuration: names the key path, the value and what is accepted."""

    def __init__(
        self,
        key: str,
        problem: str,
        *,
        accepted: str | None = None,
        line: int | None = None,
        suggestion: str | None = None,
    ):
        self.key = key
        self.problem = problem
        self.accepted = accepted
        self.line = line
        self.suggestion = suggestion  # the close name the user probably meant
        # not super(): GeometryError mixes in the geometry layer's error, whose __init__ takes (key, problem)
        Exception.__init__(self, self._format())

    def _format(self) -> str:
        where = f"{self.key}" if self.line is None else f"{self.key} (line {self.line})"
        message = f"{where}: {self.problem}"
        if getattr(self, "suggestion", None):
            message += f"; did you mean {self.suggestion!r}?"
        if self.accepted:
            message += f"; accepted: {self.accepted}"
        return message

    def _replace(self, **changes) -> ConfigError:
        new = type(self).__new__(type(self))
        new.__dict__.update(self.__dict__, **changes)
        Exception.__init__(new, new._format())
        return new

    def with_line(self, line: int | None) -> ConfigError:
        """The same error (same class) pointing at a line of the config file."""
        return self._replace(line=line)

    def with_key(self, key: str) -> ConfigError:
        return self._replace(key=key)


class GeometryError(ConfigError, shape_errors.GeometryError):
    """A shape error met while reading a config or a scene: a ConfigError, so it reads and exits like one.

    The geometry layer raises its own :class:`sephyr.shapes.GeometryError`
    (which this class also is); :func:`as_config_error` turns it into this one
    where sephyr reads user input.
    """


INPUT_ERRORS = (ConfigError, shape_errors.GeometryError)
"""What bad input raises: sephyr's ConfigError and the geometry layer's own error."""


def as_config_error(exc: ConfigError | shape_errors.GeometryError) -> ConfigError:
    """``exc`` as a ConfigError (geometry errors become :class:`GeometryError`, key and message kept)."""
    if isinstance(exc, ConfigError):
        return exc
    return GeometryError(exc.key, exc.problem, accepted=exc.accepted)


class ResultError(ConfigError):
    """A result file (``Result.read``) that is not one sephyr wrote, or whose ``success`` its own certificate
    contradicts; names the file and the field."""


class PluginError(SephyrError):
    """A plugin is broken: bad hook implementation, duplicate name, wrong base class."""


class PluginNotFound(ConfigError):
    """A plugin name that no installed plugin registers."""

    def __init__(self, kind: str, name: str, available: list[str], *, key: str | None = None, hint: str | None = None):
        self.kind = kind
        self.name = name
        self.available = sorted(available)
        listed = ", ".join(repr(n) for n in self.available) or "none installed"
        problem = f"no {kind} plugin named {name!r}"
        accepted = listed
        if hint:
            accepted += f" ({hint})"
        else:
            accepted += (
                " (third-party plugins register through the 'sephyr' entry-point group; "
                "`sephyr plugins` lists what is installed)"
            )
        super().__init__(key or kind, problem, accepted=accepted, suggestion=closest(name, self.available))


class PluginFailure(SephyrError):
    """A plugin raised, or broke its contract, while solving: that solve is a failed result naming the plugin."""


class SolverError(SephyrError):
    """A solver could not be set up (missing library, unsupported option)."""
