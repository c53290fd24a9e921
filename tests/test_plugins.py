"""The plugin system: entry points, blocking, validation, a third-party package."""

from __future__ import annotations

import inspect
import os
import subprocess
import sys
from pathlib import Path

import pytest
import sephyr
from sephyr import hookspecs
from sephyr.errors import ConfigError, PluginError, PluginNotFound
from sephyr.interfaces import KINDS, HyperplaneBackend, Robot
from sephyr.manager import PluginManager
from sephyr.registry import Registry

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "holonomic.toml"

DEMO_PLUGIN = '''
"""A third-party hyperplane backend: the centroid-to-centroid direction."""
import numpy as np

from sephyr import hookimpl
from sephyr.interfaces import HyperplaneBackend, HyperplaneBatch
from sephyr.options import Option, positive


class Centroid(HyperplaneBackend):
    name = "centroid"
    summary = "normal from the obstacle centroid to the robot centroid"
    allows_penetration = True
    options = {"scale": Option(1.0, "float", "length of the returned normal", positive)}

    def __init__(self, scale=1.0):
        super().__init__(scale=scale)
        self.scale = scale

    def solve(self, robot_vertices, robot_mask, obstacle_vertices, obstacle_mask):
        rm, om = robot_mask[..., None], obstacle_mask[..., None]
        rc = (robot_vertices * rm).sum(1) / rm.sum(1)
        oc = (obstacle_vertices * om).sum(1) / om.sum(1)
        w = self.scale * (rc - oc)
        return HyperplaneBatch(w, np.zeros(len(w)))


@hookimpl
def sephyr_register_hyperplane_backends(register):
    register.add(Centroid)
'''


@pytest.fixture
def demo_dist(tmp_path, monkeypatch):
    """A throwaway distribution (package + dist-info with an entry point) on sys.path."""
    pkg = tmp_path / "sephyr_demo_plugin"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(DEMO_PLUGIN)
    info = tmp_path / "sephyr_demo_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: sephyr-demo-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[sephyr]\ncentroid = sephyr_demo_plugin\n")
    (info / "top_level.txt").write_text("sephyr_demo_plugin\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    sys.modules.pop("sephyr_demo_plugin", None)


def test_every_kind_has_builtins():
    manager = PluginManager(blocked=[])
    for kind in KINDS:
        assert len(manager.registry(kind)) >= 1, kind
    assert "sephyr" in manager.registry("hyperplane").provider("lssvm")


def test_builtins_come_through_the_entry_point_group():
    from importlib import metadata

    names = {ep.name for ep in metadata.entry_points(group="sephyr")}
    assert {
        "lssvm",
        "qp",
        "analytic",
        "multiple_shooting",
        "decoupled",
        "ipopt",
        "holonomic2d",
        "explicit",
        "random_rectangles",
    } <= names


def test_entry_points_are_loaded_lazily():
    code = (
        "import sys, sephyr; m = sephyr.PluginManager(); print('sephyr.plugins.hyperplanes.qp' in sys.modules); "
        "m.registry('hyperplane'); print('sephyr.plugins.hyperplanes.qp' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "True"]


def test_third_party_backend_solves_from_toml(demo_dist):
    manager = PluginManager(blocked=[])
    assert "centroid" in manager.registry("hyperplane")
    assert manager.registry("hyperplane").provider("centroid") == "sephyr-demo-plugin 0.1"
    raw = sephyr.load_config(EXAMPLE, plugins=manager).to_dict()
    raw["hyperplanes"]["in_collision"] = {"backend": "centroid", "scale": 2.0}
    config = sephyr.load_config(raw, plugins=manager)
    assert config["hyperplanes"]["in_collision"] == {"backend": "centroid", "scale": 2.0}
    result = sephyr.solve(config, plugins=manager)
    assert result.success and result.min_clearance >= -1e-6
    assert result.hyperplanes["n_ls_init"] > 0  # the centroid backend made the initial planes


def test_third_party_plugin_in_cli_listing(demo_dist):
    env = {**os.environ, "PYTHONPATH": f"{demo_dist}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    out = subprocess.run(
        [sys.executable, "-m", "sephyr.cli", "plugins"], capture_output=True, text=True, env=env, check=True
    ).stdout
    line = next(l for l in out.splitlines() if l.strip().startswith("centroid"))
    assert "sephyr-demo-plugin 0.1" in line


def test_blocking_a_plugin_by_name(monkeypatch):
    monkeypatch.setenv("SEPHYR_DISABLE_PLUGINS", "qp, random_rectangles")
    manager = PluginManager()
    assert "qp" not in manager.registry("hyperplane") and "lssvm" in manager.registry("hyperplane")
    with pytest.raises(PluginNotFound) as info:
        sephyr.load_config(EXAMPLE, plugins=manager)
    assert "random_rectangles" in str(info.value) and "scenario.name" in str(info.value)


def test_unknown_plugin_lists_what_is_available():
    with pytest.raises(PluginNotFound) as info:
        sephyr.load_config(EXAMPLE, ['formulation.name="coupledd"'])
    message = str(info.value)
    assert "formulation.name" in message and "'decoupled'" in message and "sephyr plugins" in message


class BadHooks:
    @sephyr.hookimpl
    def sephyr_register_warp_drives(self, register):  # no such hook
        pass


class WrongArgs:
    @sephyr.hookimpl
    def sephyr_register_robots(self, registry):  # wrong argument name
        pass


@pytest.mark.parametrize("plugin", [BadHooks(), WrongArgs()])
def test_invalid_hook_implementations_are_rejected(plugin):
    manager = PluginManager(blocked=[])
    with pytest.raises(PluginError):
        manager.register(plugin, name="bad")
        manager.registry("robot")


def test_registry_rejects_wrong_base_duplicates_and_bad_names():
    registry = Registry("hyperplane", HyperplaneBackend)

    class NotABackend(Robot):
        name = "nope"

    with pytest.raises(PluginError, match="not a subclass"):
        registry.add(NotABackend)

    class BadName(HyperplaneBackend):
        name = "Has Spaces"

        def solve(self, *a):
            raise NotImplementedError

    with pytest.raises(PluginError, match="lower-case"):
        registry.add(BadName)

    from sephyr.plugins.hyperplanes.lssvm import LSSVM

    class Impostor(LSSVM):
        pass

    registry.add(LSSVM)
    with pytest.raises(PluginError, match="registered twice"):
        registry.add(Impostor)


def test_runtime_registered_plugin_is_used():
    from sephyr.plugins.hyperplanes.lssvm import LSSVM

    class StiffLSSVM(LSSVM):
        name = "lssvm-stiff"

    class Plugin:
        @sephyr.hookimpl
        def sephyr_register_hyperplane_backends(self, register):
            register.add(StiffLSSVM)

    manager = PluginManager(blocked=[])
    manager.register(Plugin(), name="stiff")
    assert manager.get("hyperplane", "lssvm-stiff") is StiffLSSVM


def test_in_collision_backend_must_allow_penetration():
    raw = sephyr.load_config(EXAMPLE).to_dict()
    raw["hyperplanes"]["in_collision"] = {"backend": "qp"}
    with pytest.raises(ConfigError, match="cannot separate penetrating"):
        sephyr.load_config(raw)


def test_every_hook_is_documented():
    docs = (ROOT / "docs" / "plugins.md").read_text()
    hooks = [name for name, fn in inspect.getmembers(hookspecs, inspect.isfunction) if name.startswith("sephyr_")]
    assert len(hooks) == len(KINDS)
    for name in hooks:
        assert f"`{name}`" in docs, f"hook {name} is not documented in docs/plugins.md"


def test_every_hook_is_prefixed():
    for name, fn in inspect.getmembers(hookspecs, inspect.isfunction):
        if hasattr(fn, "sephyr_spec"):
            assert name.startswith("sephyr_register_")


def test_the_base_class_binds_validated_options_once():
    """options is the one declaration: defaults filled, values checked from Python too, methods never shadowed."""
    from sephyr.interfaces import Scenario
    from sephyr.options import Option, positive
    from sephyr.plugins.hyperplanes.lssvm import LSSVM

    assert LSSVM().tau == 1000.0 and LSSVM(tau=5.0).config == {"tau": 5.0}
    with pytest.raises(sephyr.ConfigError, match="tau"):
        LSSVM(tau=-1.0)
    with pytest.raises(sephyr.ConfigError, match="did you mean 'tau'"):
        LSSVM(tua=1.0)

    class Named(Scenario):
        name = "named"
        options = {"build": Option(1.0, "float", "shares its name with the method", positive)}

        def build(self, robot):
            return None

    plugin = Named(build=2.0)
    assert callable(plugin.build) and plugin.config["build"] == 2.0
