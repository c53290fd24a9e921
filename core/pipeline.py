"""The plugin pipeline: every plugin a config names, instantiated with its options.

:func:`build` makes the whole :class:`Pipeline` (what a planner needs);
:func:`build_robot` only the robot (what a figure of a result needs).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from .certify import certification_backend
from .config import Config, load_config
from .engine import Filters
from .errors import INPUT_ERRORS, as_config_error
from .interfaces import (
    BroadPhaseBackend,
    Formulation,
    HyperplaneBackend,
    InitialGuesser,
    NLPSolver,
    Plugin,
    Robot,
    Scenario,
    Transcription,
)
from .manager import PluginManager, default_manager


@dataclass
class Pipeline:
    """Every configured plugin, instantiated."""

    config: Config
    robot: Robot
    scenario: Scenario
    transcription: Transcription
    formulation: Formulation
    in_collision: HyperplaneBackend
    collision_free: HyperplaneBackend
    broad_phase: BroadPhaseBackend
    solver: NLPSolver
    initial_guess: InitialGuesser
    filters: Filters
    certifier: BroadPhaseBackend


def instantiate(plugins: PluginManager, kind: str, section: str, table: Mapping[str, Any], selector: str) -> Plugin:
    cls = plugins.get(kind, table[selector], key=f"{section}.{selector}")
    options = {k: v for k, v in table.items() if k != selector}
    try:
        return cls(**options)
    except INPUT_ERRORS as error:
        exc = as_config_error(error)
        if (
            exc.key == section
            or exc.key.startswith(section.split(".")[0] + ".")
            or exc.key.startswith(section.split(".")[0] + "[")
        ):
            raise exc from None
        # plugins name their own option; the full key path is added here
        raise exc.with_key(f"{section}.{exc.key}") from None


def build(config: Config | Mapping | str, plugins: PluginManager | None = None) -> Pipeline:
    plugins = plugins or default_manager()
    cfg = load_config(config, plugins=plugins)
    d = cfg.data
    make = lambda kind, section, selector="name": instantiate(plugins, kind, section, section_of(d, section), selector)  # noqa: E731
    return Pipeline(
        config=cfg,
        robot=make("robot", "robot"),
        scenario=make("scenario", "scenario"),
        transcription=make("transcription", "transcription"),
        formulation=make("formulation", "formulation"),
        in_collision=make("hyperplane", "hyperplanes.in_collision", "backend"),
        collision_free=make("hyperplane", "hyperplanes.collision_free", "backend"),
        broad_phase=make("broad_phase", "broad_phase", "backend"),
        solver=make("nlp_solver", "solver"),
        initial_guess=make("initial_guess", "initial_guess"),
        filters=Filters(**d["filters"]),
        certifier=certification_backend(d["certify"]["backend"], plugins),
    )


def section_of(data: dict, dotted: str) -> dict:
    node = data
    for part in dotted.split("."):
        node = node[part]
    return node


def build_robot(config: Config | Mapping | str, plugins: PluginManager | None = None) -> Robot:
    """The robot plugin of ``config`` alone (a figure needs its geometry, not a solver)."""
    plugins = plugins or default_manager()
    cfg = load_config(config, plugins=plugins)
    return instantiate(plugins, "robot", "robot", cfg.data["robot"], "name")
