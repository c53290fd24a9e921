"""Docs are part of the feature: the reference is current and every page exists."""

from __future__ import annotations

import re

from conftest import ROOT
from sephyr.manager import PluginManager
from sephyr.option_reference import BEGIN, END, config_reference


def test_configuration_reference_is_current():
    text = (ROOT / "docs" / "configuration.md").read_text()
    block = text[text.index(BEGIN) : text.index(END) + len(END)] + "\n"
    assert block == config_reference(PluginManager(blocked=[]), distribution="sephyr"), (
        "run: python docs/generate_reference.py"
    )


def test_every_option_of_every_builtin_is_documented():
    text = (ROOT / "docs" / "configuration.md").read_text()
    manager = PluginManager(blocked=[])
    kinds = (
        "robot",
        "scenario",
        "transcription",
        "formulation",
        "broad_phase",
        "nlp_solver",
        "hyperplane",
        "initial_guess",
    )
    for kind in kinds:
        for name, cls in manager.registry(kind):
            assert f'= "{name}"' in text, name
            for option in cls.options:
                assert re.search(rf"`[a-z_.*]+\.{option}`", text), f"{name}.{option}"


def test_mkdocs_nav_pages_exist():
    nav = re.findall(r":\s*([\w\-/]+\.md)", (ROOT / "mkdocs.yml").read_text())
    assert nav
    for page in nav:
        assert (ROOT / "docs" / page).exists(), page


def test_readme_commands_are_the_ci_commands():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    assert 'pip install -e ".[all]"' in readme and 'pip install -e ".[all]"' in ci
    assert "sephyr solve examples/holonomic.toml" in readme and "sephyr solve examples/holonomic.toml" in ci
    assert "python -m pytest" in readme and "python -m pytest" in ci


def test_api_page_snippets_run(monkeypatch):
    """The Python blocks of docs/api.md are run as written (from the repository root)."""
    monkeypatch.chdir(ROOT)
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "api.md").read_text(), re.S)
    assert len(blocks) >= 2
    for block in blocks:
        exec(compile(block, "docs/api.md", "exec"), {})


def test_plugin_page_examples_run_and_solve():
    """docs/plugins.md's backend, scenario and robot examples, as written, registered at run time, solve the
    example."""
    import types

    import sephyr

    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "plugins.md").read_text(), re.S)
    examples = [b for b in blocks if "@hookimpl" in b and "register.add" in b]
    assert len(examples) == 3
    manager = PluginManager()
    for i, code in enumerate(examples):
        module = types.ModuleType(f"docs_example_{i}")
        exec(compile(code, f"docs/plugins.md example {i}", "exec"), module.__dict__)
        manager.register(module, name=module.__name__)
    base = sephyr.load_config(ROOT / "examples" / "holonomic.toml", plugins=manager).to_dict()
    centroid = {"backend": "centroid", "scale": 2.0}
    with_backend = {**base, "hyperplanes": {**base["hyperplanes"], "in_collision": centroid}}
    solved = sephyr.solve(with_backend, plugins=manager)  # the third-party backend made the initial planes
    assert solved.success and solved.hyperplanes["n_ls_init"] > 0
    assert solved.config["hyperplanes"]["in_collision"] == centroid
    ring = {**base, "scenario": {"name": "ring", "goal": [9.0, 9.0]}}
    result = sephyr.solve(ring, plugins=manager)
    assert result.success and len(result.scene["obstacles"]) == 6
    wedge = sephyr.solve({**base, "robot": {"name": "wedge", "size": 0.5}}, plugins=manager)
    assert wedge.success and wedge.between_samples == "bound", wedge.summary()
