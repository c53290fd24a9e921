from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def root() -> Path:
    return ROOT


def scene_config(obstacles, start=(0.5, 0.5), goal=(9.5, 9.5), **sections) -> dict:
    """A small explicit 2D problem; ``sections`` override whole config sections."""
    config = {
        "robot": {"name": "holonomic2d", "radius": 0.2},
        "scenario": {"name": "explicit", "start": list(start), "goal": list(goal), "obstacles": obstacles},
        "transcription": {"name": "multiple_shooting", "N": 30, "horizon": 10.0},
        "solver": {"name": "ipopt", "options": {"max_iter": 300}},
    }
    config.update(sections)
    return config


def manager_with_robots(*robots, name: str = "test-robots"):
    """A plugin manager with the built-ins and ``robots`` (Robot classes) registered at run time, as a third party's."""
    from sephyr import hookimpl
    from sephyr.manager import PluginManager

    class Plugin:
        @hookimpl
        def sephyr_register_robots(self, register):
            for robot in robots:
                register.add(robot)

    manager = PluginManager(blocked=[])
    manager.register(Plugin(), name=name)
    return manager
