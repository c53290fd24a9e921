"""From a config to a certified result: one solve of a freshly built :class:`~sephyr.planner.Planner`."""

from __future__ import annotations

from collections.abc import Callable, Mapping

from .config import Config
from .manager import PluginManager
from .pipeline import Pipeline, build
from .planner import Planner
from .result import Result


def solve(
    config: Config | Mapping | str,
    *,
    plugins: PluginManager | None = None,
    progress: Callable[[dict], None] | None = None,
) -> Result:
    """Solve one planning problem; invalid input raises ConfigError, solver trouble is a result.

    ``progress``: called after each solver iteration (:meth:`~sephyr.planner.Planner.solve`), e.g.
    :class:`sephyr.progress.SolveProgress`. To solve many problems of one structure, build a
    :class:`~sephyr.planner.Planner` once instead.
    """
    return Planner(config, plugins=plugins).solve(progress=progress)


__all__ = ["Pipeline", "build", "solve"]
