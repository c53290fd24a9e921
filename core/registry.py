"""Typed registries: what a ``sephyr_register_<kind>`` hook receives."""

from __future__ import annotations

import importlib.util
import re

from .errors import PluginError, PluginNotFound
from .interfaces import Plugin

_NAME = re.compile(r"^[a-z][a-z0-9_.\-]*$")


class Registry:
    """Plugin classes of one kind, keyed by their stable ``name``."""

    def __init__(self, kind: str, base: type[Plugin]):
        self.kind = kind
        self.base = base
        self._classes: dict[str, type[Plugin]] = {}
        self._providers: dict[str, str] = {}
        self.current_provider = "(registered at run time)"  # set by the manager per plugin

    def add(self, cls: type[Plugin]) -> type[Plugin]:
        """Register ``cls`` under ``cls.name``; returns ``cls`` so it works as a decorator."""
        if not (isinstance(cls, type) and issubclass(cls, self.base)):
            raise PluginError(
                f"{self.kind} registry: {cls!r} is not a subclass of {self.base.__module__}.{self.base.__qualname__}"
            )
        name = getattr(cls, "name", None)
        if not isinstance(name, str) or not _NAME.match(name):
            raise PluginError(
                f"{self.kind} registry: {cls.__qualname__}.name must be a lower-case identifier, got {name!r}"
            )
        provider = self.current_provider
        if name in self._classes and self._classes[name] is not cls:
            raise PluginError(
                f"{self.kind} {name!r} is registered twice: by {self._providers[name]} "
                f"({self._classes[name].__module__}) and by {provider} ({cls.__module__}); "
                "block one with SEPHYR_DISABLE_PLUGINS"
            )
        self._classes[name] = cls
        self._providers[name] = provider
        return cls

    def names(self) -> list[str]:
        return sorted(self._classes)

    def provider(self, name: str) -> str:
        return self._providers[name]

    def __contains__(self, name: str) -> bool:
        return name in self._classes

    def __iter__(self):
        return iter(sorted(self._classes.items()))

    def __len__(self) -> int:
        return len(self._classes)

    def get(self, name: str, *, key: str | None = None) -> type[Plugin]:
        """The class registered as ``name``; PluginNotFound lists the alternatives."""
        if not isinstance(name, str) or name not in self._classes:
            raise PluginNotFound(self.kind, str(name), self.names(), key=key)
        cls = self._classes[name]
        missing = [m for m in cls.requires if importlib.util.find_spec(m) is None]
        if missing:
            hint = cls.install_hint or f"pip install {' '.join(missing)}"
            raise PluginNotFound(
                self.kind,
                name,
                [n for n in self.names() if n != name],
                key=key,
                hint=f"{name!r} needs {', '.join(missing)}: {hint}",
            )
        return cls
