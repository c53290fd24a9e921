"""The plugin manager: lazy entry-point loading, blocking, validation."""

from __future__ import annotations

import os
from collections.abc import Iterable
from functools import lru_cache
from importlib import metadata

import pluggy

from . import hookspecs
from .errors import PluginError
from .interfaces import KINDS, Plugin
from .registry import Registry

ENTRY_POINT_GROUP = "sephyr"
DISABLE_ENV = "SEPHYR_DISABLE_PLUGINS"


def blocked_from_env() -> list[str]:
    raw = os.environ.get(DISABLE_ENV, "")
    return [name.strip() for name in raw.split(",") if name.strip()]


class PluginManager:
    """Finds plugins through the ``sephyr`` entry-point group, on first use only.

    ``blocked`` names entry points (or runtime plugins) to skip; by default it
    comes from the ``SEPHYR_DISABLE_PLUGINS`` environment variable
    (comma-separated).
    """

    def __init__(self, *, blocked: Iterable[str] | None = None, entry_points: bool = True):
        self._blocked = list(blocked_from_env() if blocked is None else blocked)
        self._use_entry_points = entry_points
        self._pm: pluggy.PluginManager | None = None
        self._registries: dict[str, Registry] = {}
        self._dists: dict[str, str] = {}
        self._pending: list[tuple[object, str | None]] = []

    # -- loading ---------------------------------------------------------------
    @property
    def pluggy(self) -> pluggy.PluginManager:
        if self._pm is None:
            self._pm = self._load()
        return self._pm

    def _load(self) -> pluggy.PluginManager:
        pm = pluggy.PluginManager(hookspecs.PROJECT)
        pm.add_hookspecs(hookspecs)
        for name in self._blocked:
            pm.set_blocked(name)
        if self._use_entry_points:
            for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
                if pm.is_blocked(ep.name) or pm.has_plugin(ep.name):
                    continue
                dist = ep.dist.name if ep.dist is not None else "?"
                try:
                    plugin = ep.load()
                except Exception as exc:  # a broken third-party package must not hide which one it is
                    raise PluginError(
                        f"plugin {ep.name!r} ({ep.value}) from distribution {dist!r} failed to import: "
                        f"{type(exc).__name__}: {exc}; uninstall it or block it with {DISABLE_ENV}={ep.name}"
                    ) from exc
                self._register(pm, plugin, ep.name)
                self._dists[ep.name] = f"{dist} {ep.dist.version}" if ep.dist is not None else dist
        for plugin, name in self._pending:
            self._register(pm, plugin, name)
        try:
            pm.check_pending()
        except pluggy.PluginValidationError as exc:
            raise PluginError(f"invalid hook implementation: {exc}") from exc
        return pm

    @staticmethod
    def _register(pm: pluggy.PluginManager, plugin: object, name: str | None) -> None:
        if name is not None and pm.is_blocked(name):
            return
        try:
            pm.register(plugin, name=name)
        except (pluggy.PluginValidationError, ValueError) as exc:
            raise PluginError(f"cannot register plugin {name or plugin!r}: {exc}") from exc

    def register(self, plugin: object, name: str | None = None) -> None:
        """Add a plugin object (module or class with hookimpls) at run time."""
        if self._pm is None:
            self._pending.append((plugin, name))
        else:
            self._register(self._pm, plugin, name)
            try:
                self._pm.check_pending()
            except pluggy.PluginValidationError as exc:
                raise PluginError(f"invalid hook implementation: {exc}") from exc
        self._registries.clear()

    # -- registries ------------------------------------------------------------
    def registry(self, kind: str) -> Registry:
        if kind not in KINDS:
            raise PluginError(f"unknown plugin kind {kind!r}; kinds: {', '.join(KINDS)}")
        if kind not in self._registries:
            hook_name, base = KINDS[kind]
            registry = Registry(kind, base)
            pm = self.pluggy
            names = [name for name, plugin in pm.list_name_plugin() if plugin is not None]
            # one plugin at a time, so the registry knows who provides each class
            for impl in getattr(pm.hook, hook_name).get_hookimpls():
                others = [pm.get_plugin(n) for n in names if n != impl.plugin_name]
                registry.current_provider = self._dists.get(
                    impl.plugin_name, f"{impl.plugin_name} (registered at run time)"
                )
                pm.subset_hook_caller(hook_name, remove_plugins=others)(register=registry)
            self._registries[kind] = registry
        return self._registries[kind]

    def get(self, kind: str, name: str, *, key: str | None = None) -> type[Plugin]:
        return self.registry(kind).get(name, key=key)

    def plugins(self) -> list[tuple[str, str]]:
        """(plugin name, distribution) for every loaded plugin."""
        rows = []
        for name, plugin in self.pluggy.list_name_plugin():
            if plugin is None:
                continue
            rows.append((name, self._dists.get(name, "(registered at run time)")))
        return sorted(rows)

    @property
    def blocked(self) -> list[str]:
        return list(self._blocked)


@lru_cache(maxsize=1)
def default_manager() -> PluginManager:
    """The manager every call without one uses: one per process, so entry points are read once.

    ``SEPHYR_DISABLE_PLUGINS`` is read when it is first used; pass a
    ``PluginManager(blocked=...)`` for per-call control.
    """
    return PluginManager()
