"""sephyr: collision avoidance in optimal control with decoupled separating hyperplanes.

>>> import sephyr
>>> result = sephyr.solve("examples/holonomic.toml")   # doctest: +SKIP
"""

from __future__ import annotations

from .config import Config, load_config
from .errors import (
    ConfigError,
    GeometryError,
    PluginError,
    PluginFailure,
    PluginNotFound,
    ResultError,
    SephyrError,
    SolverError,
)
from .hookspecs import hookimpl
from .manager import PluginManager
from .mpc import MPCResult, RecedingHorizon, run_mpc
from .ocp import InitialGuess
from .planner import Planner, PlannerCache
from .result import Result
from .solve import build, solve

__version__ = "0.1.0"

__all__ = [
    "Config",
    "ConfigError",
    "GeometryError",
    "InitialGuess",
    "MPCResult",
    "Planner",
    "PlannerCache",
    "PluginError",
    "PluginFailure",
    "PluginManager",
    "PluginNotFound",
    "RecedingHorizon",
    "Result",
    "ResultError",
    "SephyrError",
    "SolverError",
    "__version__",
    "build",
    "hookimpl",
    "load_config",
    "run_mpc",
    "solve",
]
